//! The control process entry point (what `main.rs` and `aifnav node control` run).

use crate::{ControlNode, Mode};
use aifnav_config::ControlBackend;
use clap::Parser;

#[derive(Debug, Parser)]
#[command(
    name = "aifnav-control",
    version,
    about = "aifnav control node (built-in local planner)"
)]
pub struct Args {
    #[command(flatten)]
    pub stack: aifnav_runtime::StackArgs,
    /// Answer every scan at once (zero velocity when idle) instead of lock-step.
    #[arg(long)]
    pub realtime: bool,
}

/// Parses `argv` (program name first) and runs the node until SIGINT/SIGTERM.
pub fn main_with_args<I, T>(argv: I) -> anyhow::Result<()>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    run(Args::parse_from(argv))
}

/// Runs the node until SIGINT/SIGTERM.
pub fn run(args: Args) -> anyhow::Result<()> {
    let (names, profile) = args.stack.resolve()?;
    let mode = if args.realtime {
        Mode::RealTime
    } else {
        Mode::LockStep
    };
    if profile.control.backend == ControlBackend::Nav2 {
        tracing::warn!(
            robot = %profile.name,
            "control.backend is nav2: the gateway hands the goals to Nav2; this node drives none and still answers scans"
        );
    }
    let mut node = ControlNode::new(names, "control", &profile, mode)?;
    tracing::info!(
        pid = std::process::id(),
        prefix = %args.stack.prefix,
        robot = %profile.name,
        ?mode,
        "control node ready"
    );
    let exit = node.run()?;
    let stats = node.core().stats();
    tracing::info!(?exit, ?stats, "control node stopped");
    Ok(())
}
