//! Environments and fixtures over the inference core, shared by the `aifnav` command, the
//! benchmarks and the integration tests: the rooms / Tolman environment of the paper's
//! experiments ([`rooms`], [`tolman`]), reproducible from a seed, the exploration
//! benchmark over the whole stack ([`exploration`], `aifnav bench explore`), and the
//! synthetic warehouse map whose step the benchmarks time ([`step`]), and the end-to-end
//! scale benchmark on it (perception + inference + persistence, [`scale`], `aifnav bench
//! scale`).

#![forbid(unsafe_code)]

pub mod dds;
pub mod exploration;
pub mod rooms;
pub mod scale;
pub mod step;
pub mod tolman;
