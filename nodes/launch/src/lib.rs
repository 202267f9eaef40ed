//! How an aifnav stack is run.
//!
//! - [`supervisor`]: launches the node processes of one exploration run, watches them,
//!   and writes its summary and images ([`render`]) (`aifnav explore`).
//! - [`decisions`]: the per-decision latency and memory record of a run as processes
//!   (`latency.csv`, `latency.png`).
//! - [`lockstep`]: the in-process lock-step runtime: the simulator, perception, inference
//!   and control adapters wired in one thread on the simulated clock, delivering each
//!   message as the processes' lock-step protocol does (`aifnav explore --in-process`).
//! - [`record`]: every adapter input of such a run, with digests of the outputs, as MCAP.
//! - [`replay`]: re-runs a recording on fresh adapters and checks it bit for bit
//!   (`aifnav replay FILE`).

pub mod decisions;
pub mod lockstep;
pub mod planner;
pub mod record;
pub mod render;
pub mod replay;
pub mod supervisor;
