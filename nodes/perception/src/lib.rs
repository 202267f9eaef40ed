//! aifnav perception: panorama preprocessing, SSIM view matching and lidar sectors
//! (SPEC §9), from the simulator's panorama, scan and odometry to an `Observation`.
//!
//! - [`core`]: the pure perception (no I/O, clock or IPC; the matcher compares its
//!   candidates on scoped threads of its own, [`MatcherConfig::compare_threads`]): [`GrayImage`], SSIM,
//!   panorama preprocessing, the [`ViewMemory`] matcher, the [`GlobalIndex`], the
//!   [`ViewSource`] the matcher reads full views from, and lidar sectors.
//! - [`adapter`]: [`PerceptionNode`], panorama + scan + odometry in, observation out.
//! - [`store`]: the view journal the process keeps its memory in, and
//!   [`store::JournalViews`], the view source that reads full views back from it through
//!   a bounded cache (the only file I/O).
//! - [`process`]: the iceoryx2 process loop; `src/main.rs` only calls it.
//!
//! Conventions: angles in radians, counter-clockwise, 0 = +x of the odometry frame;
//! distances in metres; positions `[x, y]` in the odometry frame.

// Three `unsafe` blocks only, each the call of a loop's AVX2 build once the CPU has
// reported AVX2: the SSIM kernel (`SsimScratch::eval_shift`), the global index's scan
// (`GlobalIndex::nearest`) and the panorama's resampling (`Preprocessor::process_into`).
#![deny(unsafe_code)]

pub mod adapter;
pub mod core;
pub mod process;
pub mod store;

pub use crate::adapter::{CaptureInputs, NodeError, NodeStats, PerceptionNode};
pub use crate::core::{Access, InMemoryViews, ViewSource, ViewSourceError};
pub use crate::core::{
    ColumnDirection, Describer, GlobalIndex, GlobalSearch, GrayImage, LaserScanRef, Lookup,
    MatchResult, MatchStats, MatcherConfig, PanoramaConfig, PanoramaRef, PerceptionError,
    PixelFormat, PreparedView, Preprocessor, Result, SectorComputer, SectorConfig, ShiftMatch,
    SsimParams, SsimScratch, ViewId, ViewMemory, best_shift_ssim, ssim,
};
