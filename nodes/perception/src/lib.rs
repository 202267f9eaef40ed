//! aifnav perception: panorama preprocessing, SSIM view matching and lidar sectors
//! (SPEC §9). Pure logic, no IPC, except [`node`]: the process around it, and [`store`]:
//! its view journal.
//!
//! - [`gray`]: [`GrayImage`], the 8-bit grayscale image every stage exchanges.
//! - [`ssim`](mod@ssim): SSIM identical to scikit-image's `structural_similarity` (7×7 uniform
//!   window, K1 0.01, K2 0.03, sample covariance) and the circular column-shift search.
//! - [`panorama`]: RGB8/Mono8 panorama → grayscale working image, rotated to a common
//!   heading.
//! - [`matcher`]: [`ViewMemory`], local-first matching of views to observation ids.
//! - [`index`]: [`GlobalIndex`], shift-invariant view descriptors and the bounded
//!   candidate search of the matcher's global pass.
//! - [`sectors`]: per-heading free distances from a laser scan.
//! - [`store`]: the view journal the process keeps its memory in (the only file I/O,
//!   used by [`node`]).
//!
//! Conventions: angles in radians, counter-clockwise, 0 = +x of the odometry frame;
//! distances in metres; positions `[x, y]` in the odometry frame.

#![forbid(unsafe_code)]

pub mod error;
pub mod gray;
pub mod index;
pub mod matcher;
pub mod node;
pub mod panorama;
pub mod sectors;
pub mod ssim;
pub mod store;

pub use error::{PerceptionError, Result};
pub use gray::GrayImage;
pub use index::{Describer, GlobalIndex};
pub use matcher::{
    GlobalSearch, Lookup, MatchResult, MatchStats, MatcherConfig, ViewId, ViewMemory,
};
pub use panorama::{ColumnDirection, PanoramaConfig, PanoramaRef, PixelFormat, Preprocessor};
pub use sectors::{LaserScanRef, SectorComputer, SectorConfig};
pub use ssim::{PreparedView, ShiftMatch, SsimParams, SsimScratch, best_shift_ssim, ssim};
