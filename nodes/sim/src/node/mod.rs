//! The simulator **process** (`aifnav-sim`): the [`Simulator`](crate::Simulator) behind
//! iceoryx2, following the step protocol of [`aifnav_transport`]. `main.rs` only parses
//! the command line ([`Args`]) and calls [`main_with_args`]; tests drive [`run`] in a
//! thread, or [`SimCore`] without any IPC.
//!
//! # Topics
//! - publishes, every control tick (`control.rate_hz` of simulated time, each tick a whole
//!   number of physics steps): `odom` (drifting odometry, odometry frame), then `scan`
//!   (360°, the profile's beams, sensor frame), then `sim_status` (ground truth, distance,
//!   coverage, collisions, captures). The three share one [`StampChain`]
//!   (`sensor_ns` = simulated time, `ingest_ns` = host time).
//! - publishes `panorama` (RGB8, rendered in place in shared memory, `heading` = odometry
//!   yaw + camera mount yaw, stamped with the current tick) once at start and whenever a
//!   `motion_result` with a new sequence number arrives: the agent's next step.
//! - subscribes `cmd_vel` and `motion_result`.
//!
//! # Lock-step (default)
//! Publish tick n; block in a WaitSet until the `CmdVel` whose `stamps.sensor_ns` equals
//! tick n's arrives (others are stale and dropped), capturing panoramas on motion results
//! meanwhile; integrate one tick with it; repeat. Simulated time never advances without
//! the answer; after `wait_timeout` of wall clock without one it logs and keeps waiting.
//! With `--await-subscribers` nothing is published before the expected subscribers are
//! connected, and a tick is re-sent (re-captured) only when a new subscriber connects, so
//! no wall-clock timeout decides anything; `--max-steps`, `--max-distance` and
//! `--stop-coverage` end the run at a tick fixed by the protocol ([`StopRules`]).
//!
//! # Real time (`--realtime`)
//! A WaitSet interval ticks on the wall clock; each tick integrates the latest valid
//! command, or a stop if none arrived in the last 0.5 s.
//!
//! # Bad input
//! A `CmdVel` failing `validate()` (NaN, ±inf) is rejected, counted, logged at most every
//! few seconds and treated as a stop (in lock-step it still answers its tick). A bad
//! `MotionResult` is dropped and counted. Nothing an input carries makes the node panic.
//!
//! # Shutdown
//! SIGINT / SIGTERM wake the WaitSet (`TerminationRequest` / `Interrupt`); the node flushes
//! its output files, writes `sim_summary.json` and returns `Ok` (exit code 0).
//!
//! [`StampChain`]: aifnav_messages::StampChain

mod config;
mod core;
mod output;
mod run;

pub use config::{
    Args, AwaitSubscribers, MIN_TRAJECTORY_HZ, Mode, NodeConfig, check_teleports,
    has_camera_section, load_scenario, parse_await, parse_pose, parse_scenario, sim_params,
};
pub use core::{SimCore, StopRules, Throttle, TickMessages};
pub use output::{
    COVERAGE_FILE, COVERAGE_HEADER, OutputFiles, SUMMARY_FILE, Summary, TRAJECTORY_FILE,
    TRAJECTORY_HEADER,
};
pub use run::{RunSummary, StopHandle, StopReason, run};

/// Parses `argv` (program name first) and runs the node until SIGINT/SIGTERM or
/// `--max-sim-time`.
pub fn main_with_args<I, T>(argv: I) -> anyhow::Result<()>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    use clap::Parser;
    let args = Args::parse_from(argv);
    let cfg = NodeConfig::from_args(&args)?;
    run(&cfg, None)?;
    Ok(())
}
