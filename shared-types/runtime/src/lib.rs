//! What every node process shares: the stack arguments (service prefix, robot profile)
//! that the `aifnav` supervisor passes to each node, the logging set-up, and the host
//! clock that processes hand to their adapters, and the line to a service manager
//! ([`readiness`]: systemd readiness and watchdog), and the append-only [`journal`] files
//! the nodes persist their memory in, and [`forked`] work (a checkpoint written by a child
//! process on a copy-on-write image of the node).

#![deny(unsafe_code)]

#[allow(unsafe_code)]
pub mod forked;
pub mod journal;
pub mod readiness;

use std::time::{SystemTime, UNIX_EPOCH};

use aifnav_config::{ProfileError, RobotProfile};
use aifnav_messages::{PrefixError, ServiceNames};

/// Nanoseconds since the UNIX epoch on the host's system clock (`CLOCK_REALTIME`, the clock
/// ROS 2 stamps messages with), the clock of every hop stamp. Never 0 on a sane host.
pub fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(1, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// `--prefix` and `--robot`, flattened into each node's command line.
#[derive(Debug, Clone, PartialEq, Eq, clap::Args)]
pub struct StackArgs {
    /// Service-name prefix of the stack.
    #[arg(long, default_value = ServiceNames::DEFAULT_PREFIX)]
    pub prefix: String,
    /// Robot profile: a built-in name or a .toml file.
    #[arg(long, default_value = "turtlebot3_waffle")]
    pub robot: String,
}

/// Why the stack arguments are unusable.
#[derive(Debug, thiserror::Error)]
pub enum StackArgsError {
    /// `--prefix` cannot name services.
    #[error("--prefix: {0}")]
    Prefix(#[from] PrefixError),
    /// `--robot` names no profile, or the profile is invalid.
    #[error("--robot: {0}")]
    Profile(#[from] ProfileError),
}

impl StackArgs {
    /// The service names and the robot profile, validated.
    pub fn resolve(&self) -> Result<(ServiceNames, RobotProfile), StackArgsError> {
        Ok((
            ServiceNames::new(&self.prefix)?,
            RobotProfile::resolve(&self.robot)?,
        ))
    }
}

/// Logs to stderr (`RUST_LOG` filters, default `info`; colours only on a terminal).
pub fn init_logging() {
    init_logging_with("info");
}

/// Logs to stderr (`RUST_LOG` filters, default `default_filter`; colours only on a
/// terminal).
pub fn init_logging_with(default_filter: &str) {
    use std::io::IsTerminal;
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_filter)),
        )
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .try_init();
}
