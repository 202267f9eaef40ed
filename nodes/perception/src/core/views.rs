//! Where the matcher gets the full stored views it compares: the [`ViewSource`] trait.
//!
//! [`ViewMemory`](crate::core::matcher::ViewMemory) keeps in memory only what it needs to
//! pick candidates (per view: the global descriptor, the position, mean and standard
//! deviation); the full working images are asked of its view source, one candidate at a
//! time, right before each SSIM comparison. The core does no I/O: a source is supplied
//! by the caller. [`InMemoryViews`] (the default, tests and the pure use) keeps every
//! image; the process layer's [`JournalViews`](crate::store::JournalViews) reads them
//! back from the view journal on disk through a bounded cache.

use crate::core::error::ViewSourceError;
use crate::core::gray::GrayImage;

/// A discrete visual observation id: the id of a stored view.
pub type ViewId = u32;

/// How the matcher wants a view ([`ViewSource::get`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// A match ([`ViewMemory::match_view`](crate::core::matcher::ViewMemory::match_view)):
    /// a cache may keep the view and count it as used.
    Keep,
    /// A look-up without effects
    /// ([`ViewMemory::lookup`](crate::core::matcher::ViewMemory::lookup)): a cache must
    /// neither add the view nor change what it counts as recently used.
    Peek,
}

/// The full stored views of a [`ViewMemory`](crate::core::matcher::ViewMemory), by id.
pub trait ViewSource: Send {
    /// Keeps `view` as view `id`. The matcher calls it when it stores a new view; ids
    /// come in order 0, 1, 2, …
    fn put(&mut self, id: ViewId, view: &GrayImage);
    /// The view put under `id`. An error (e.g. its record on disk is damaged or missing)
    /// fails the match that needed it.
    fn get(&mut self, id: ViewId, access: Access) -> Result<&GrayImage, ViewSourceError>;
    /// The process layer reports where it keeps view `id` durably (an opaque location:
    /// for [`JournalViews`](crate::store::JournalViews) the byte offset of its record in
    /// the view journal). A source that keeps its views in memory ignores it.
    fn persisted(&mut self, id: ViewId, location: u64) -> Result<(), ViewSourceError> {
        let _ = (id, location);
        Ok(())
    }
    /// Bytes of images this source holds in memory.
    fn resident_bytes(&self) -> usize;
}

/// Every view in memory (the matcher's default source).
#[derive(Debug, Clone, Default)]
pub struct InMemoryViews {
    views: Vec<GrayImage>,
}

impl ViewSource for InMemoryViews {
    fn put(&mut self, id: ViewId, view: &GrayImage) {
        debug_assert_eq!(id as usize, self.views.len(), "ids come in order");
        self.views.push(view.clone());
    }

    fn get(&mut self, id: ViewId, _access: Access) -> Result<&GrayImage, ViewSourceError> {
        self.views
            .get(id as usize)
            .ok_or_else(|| ViewSourceError::new(NoSuchView(id)))
    }

    fn resident_bytes(&self) -> usize {
        self.views.iter().map(|v| v.pixels().len()).sum()
    }
}

/// [`InMemoryViews`] has no view of this id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("no view {0} was put in memory")]
pub struct NoSuchView(pub ViewId);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn in_memory_views_give_back_what_was_put_and_refuse_unknown_ids() {
        let mut v = InMemoryViews::default();
        let a = GrayImage::filled(8, 8, 3).unwrap();
        v.put(0, &a);
        assert_eq!(v.get(0, Access::Keep).unwrap(), &a);
        assert_eq!(v.resident_bytes(), 64);
        let e = v.get(1, Access::Peek).unwrap_err();
        assert_eq!(e.downcast_ref::<NoSuchView>(), Some(&NoSuchView(1)));
        assert_eq!(e.to_string(), "no view 1 was put in memory");
    }
}
