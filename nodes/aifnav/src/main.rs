use clap::Parser;

fn main() -> anyhow::Result<()> {
    shared_types::node_args::init_logging();
    aifnav::cli::run(aifnav::cli::Cli::parse())
}
