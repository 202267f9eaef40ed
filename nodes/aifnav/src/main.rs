#![forbid(unsafe_code)]
use clap::Parser;

fn main() -> anyhow::Result<()> {
    aifnav_runtime::init_logging();
    aifnav::cli::run(aifnav::cli::Cli::parse())
}
