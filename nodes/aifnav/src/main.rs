#![forbid(unsafe_code)]
use clap::Parser;

fn main() -> anyhow::Result<()> {
    let cli = aifnav::cli::Cli::parse();
    // A benchmark's many runs would bury its progress bar under the supervisors' logs.
    let quiet = matches!(
        cli.command,
        aifnav::cli::Command::Bench(aifnav::cli::Bench::Explore(_))
    );
    aifnav_runtime::init_logging_with(if quiet { "warn" } else { "info" });
    aifnav::cli::run(cli)
}
