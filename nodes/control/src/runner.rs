//! The control process entry point (what `main.rs` and `aifnav node control` run).

use crate::{ControlNode, Mode};
use clap::Parser;
use shared_types::RobotProfile;
use shared_types::config::ControlBackend;
use shared_types::services::ServiceNames;

#[derive(Debug, Parser)]
#[command(
    name = "aifnav-control",
    version,
    about = "aifnav control node (built-in local planner)"
)]
pub struct Args {
    /// Service-name prefix of the stack.
    #[arg(long, default_value = ServiceNames::DEFAULT_PREFIX)]
    pub prefix: String,
    /// Robot profile: a built-in name or a .toml file.
    #[arg(long, default_value = "turtlebot3_waffle")]
    pub robot: String,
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
    let profile = RobotProfile::resolve(&args.robot)?;
    let names = ServiceNames::new(&args.prefix)?;
    let mode = if args.realtime {
        Mode::RealTime
    } else {
        Mode::LockStep
    };
    if profile.control.backend == ControlBackend::Nav2 {
        tracing::warn!(
            robot = %profile.name,
            "control.backend is nav2: the gateway drives; this node still answers scans"
        );
    }
    let mut node = ControlNode::new(names, "control", &profile, mode)?;
    tracing::info!(
        pid = std::process::id(),
        prefix = %args.prefix,
        robot = %profile.name,
        ?mode,
        "control node ready"
    );
    let exit = node.run()?;
    let stats = node.core().stats();
    tracing::info!(?exit, ?stats, "control node stopped");
    Ok(())
}
