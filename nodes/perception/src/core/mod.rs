//! The pure core of perception: no I/O, clock, threads or IPC.
//!
//! - [`gray`]: [`GrayImage`], the 8-bit grayscale image every stage exchanges.
//! - [`ssim`](mod@ssim): SSIM identical to scikit-image's `structural_similarity` (7×7
//!   uniform window, K1 0.01, K2 0.03, sample covariance) and the circular column-shift
//!   search.
//! - [`panorama`]: RGB8/Mono8 panorama → grayscale working image, rotated to a common
//!   heading.
//! - [`matcher`]: [`ViewMemory`], local-first matching of views to observation ids.
//! - [`views`]: [`ViewSource`], where the matcher gets the full stored views it compares
//!   ([`InMemoryViews`] here; on disk in [`crate::store`]).
//! - [`index`]: [`GlobalIndex`], shift-invariant view descriptors and the bounded
//!   candidate search of the matcher's global pass.
//! - [`rotation`]: coarse headings between two panoramas, the shifts the matcher searches
//!   round while the agent is lost (its heading may have changed by any angle).
//! - [`sectors`]: per-heading free distances from a laser scan.
//! - [`error`](mod@error): the error type, [`PerceptionError`].

pub mod error;
pub mod gray;
pub mod index;
pub mod matcher;
pub mod panorama;
pub mod rotation;
pub mod sectors;
pub mod ssim;
pub mod views;

pub use error::{PerceptionError, Result, ViewSourceError};
pub use gray::GrayImage;
pub use index::{Describer, GlobalIndex};
pub use matcher::{
    GlobalSearch, Lookup, MatchResult, MatchStats, MatcherConfig, ViewId, ViewMemory,
};
pub use panorama::{ColumnDirection, PanoramaConfig, PanoramaRef, PixelFormat, Preprocessor};
pub use sectors::{LaserScanRef, SectorComputer, SectorConfig};
pub use ssim::{PreparedView, ShiftMatch, SsimParams, SsimScratch, best_shift_ssim, ssim};
pub use views::{Access, InMemoryViews, ViewSource};
