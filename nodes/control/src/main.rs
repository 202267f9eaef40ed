//! `aifnav-control`: the built-in local planner behind iceoryx2. Subscribes goal, scan,
//! odom (and motion_result, to skip goals already reported); publishes cmd_vel and
//! motion_result. See `aifnav_control::node` for the protocol.

use std::io::IsTerminal;

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .init();
    aifnav_control::runner::main_with_args(std::env::args_os())
}
