//! The `aifnav` command's logic: experiments, benchmarks, and (later) launching and
//! supervising the pipeline. `main.rs` is a thin CLI over this library.

#![forbid(unsafe_code)]

pub mod cli;
pub mod goal;
pub mod latency;
pub mod units;
