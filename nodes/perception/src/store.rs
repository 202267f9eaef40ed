//! Perception's view memory on disk: an append-only journal of what the matcher stored
//! ([`aifnav_runtime::journal`]: length, CRC-32, payload per record), so a restarted
//! perception node keeps its views and the ids the inference model knows them by.
//!
//! This is the process layer's file (like inference's checkpoint); the matcher itself
//! ([`ViewMemory`]) does no I/O: the node reports what a match changed
//! ([`ViewChange`]), this module journals it, and at start the records are handed back to
//! the memory ([`ViewMemory::insert`], [`ViewMemory::locate`]).
//!
//! # Records (format version 1, magic `AIFNAVV\0`, header `base` 0)
//!
//! ```text
//! tag u8 = 1  a view stored:  id u32 LE | has_pose u8 (0/1) | x f64 LE | y f64 LE |
//!                             width u32 LE | height u32 LE | width·height gray pixels
//! tag u8 = 2  a view located: id u32 LE | x f64 LE | y f64 LE
//! ```
//!
//! The stored image is the working image the matcher compares (its global descriptor is
//! recomputed from it on load). Ids must come in order, 0, 1, 2, …: an id gap or a
//! duplicate, a record that does not decode, or an image of another size than the
//! profile's is refused ([`ViewStoreError`]) — loading it would give ids other meanings.
//! A torn or corrupt tail (a crash in the middle of an append) is dropped with a message
//! naming the file and offset ([`aifnav_runtime::journal::DroppedTail`]).
//!
//! # Recovery point
//!
//! The node appends and fsyncs a view's record **before** it publishes the observation
//! that names the view. So every id inference has ever received is in the journal, and
//! a recovered journal holds every view the recovered model can refer to (it may hold a
//! few more: views whose observation was never delivered).

use std::path::{Path, PathBuf};

use aifnav_runtime::journal::{
    Contents, DroppedTail, Journal, JournalAppendError, JournalOpenError, Kind,
};

use crate::PerceptionError;
use crate::core::gray::GrayImage;
use crate::core::matcher::{ViewId, ViewMemory};

/// Magic and version of the view journal.
pub const VIEW_JOURNAL: Kind = Kind {
    magic: *b"AIFNAVV\0",
    version: 1,
};

const TAG_STORED: u8 = 1;
const TAG_LOCATED: u8 = 2;

/// What one match changed in the view memory (see [`crate::adapter::PerceptionNode`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ViewChange {
    /// A new view was stored under `id`, at `pose` if known.
    Stored {
        /// Its id.
        id: ViewId,
        /// Where it was stored (none while lost).
        pose: Option<[f64; 2]>,
    },
    /// View `id`, stored without a position, got one.
    Located {
        /// Its id.
        id: ViewId,
        /// The position.
        pose: [f64; 2],
    },
}

/// One decoded record.
#[derive(Debug, Clone, PartialEq)]
pub enum ViewRecord {
    /// A view stored.
    Stored {
        /// Its id.
        id: ViewId,
        /// Where, if known.
        pose: Option<[f64; 2]>,
        /// The working image.
        image: GrayImage,
    },
    /// A view located.
    Located {
        /// Its id.
        id: ViewId,
        /// The position.
        pose: [f64; 2],
    },
}

/// Why the view journal was refused at start (nothing is loaded).
#[derive(Debug, thiserror::Error)]
pub enum ViewStoreError {
    /// The file cannot be read or created, or it is not a view journal of this version.
    #[error("view journal: {0}")]
    Journal(#[from] JournalOpenError),
    /// A record passed its checksum but does not decode.
    #[error("view journal {}: record {index} at offset {offset}: {reason}", path.display())]
    Decode {
        /// The journal file.
        path: PathBuf,
        /// The record's offset.
        offset: u64,
        /// The record's index.
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// A stored view's id is not the next one (a gap or a duplicate).
    #[error(
        "view journal {}: record {index} at offset {offset} stores view id {id}, expected {expected} (an id gap or duplicate)",
        path.display()
    )]
    IdOrder {
        /// The journal file.
        path: PathBuf,
        /// The record's offset.
        offset: u64,
        /// The record's index.
        index: usize,
        /// The id in the record.
        id: ViewId,
        /// The next id.
        expected: ViewId,
    },
    /// The memory refused a record (an image of another size than the profile's, a
    /// location of an unknown or already located view).
    #[error("view journal {}: record {index} at offset {offset}: {source}", path.display())]
    Refused {
        /// The journal file.
        path: PathBuf,
        /// The record's offset.
        offset: u64,
        /// The record's index.
        index: usize,
        /// What the memory said.
        source: PerceptionError,
    },
    /// The memory to load into already holds views.
    #[error("the view memory already holds {0} views: the journal loads into an empty one")]
    NotEmpty(usize),
}

/// Why a change could not be journaled (the observation must not be published).
#[derive(Debug, thiserror::Error)]
pub enum ViewAppendError {
    /// Writing or syncing the record failed.
    #[error("view journal: {0}")]
    Journal(#[from] JournalAppendError),
    /// The change names a view the memory does not hold.
    #[error("view journal: the change names view {0}, which the memory does not hold")]
    MissingView(ViewId),
}

/// Encodes one record's payload.
pub fn encode(record: &ViewRecord, out: &mut Vec<u8>) {
    out.clear();
    match record {
        ViewRecord::Stored { id, pose, image } => {
            out.push(TAG_STORED);
            out.extend_from_slice(&id.to_le_bytes());
            out.push(u8::from(pose.is_some()));
            let p = pose.unwrap_or([0.0, 0.0]);
            out.extend_from_slice(&p[0].to_le_bytes());
            out.extend_from_slice(&p[1].to_le_bytes());
            out.extend_from_slice(&(image.width() as u32).to_le_bytes());
            out.extend_from_slice(&(image.height() as u32).to_le_bytes());
            out.extend_from_slice(image.pixels());
        }
        ViewRecord::Located { id, pose } => {
            out.push(TAG_LOCATED);
            out.extend_from_slice(&id.to_le_bytes());
            out.extend_from_slice(&pose[0].to_le_bytes());
            out.extend_from_slice(&pose[1].to_le_bytes());
        }
    }
}

struct Reader<'a>(&'a [u8]);

impl Reader<'_> {
    fn take(&mut self, n: usize, what: &str) -> Result<&[u8], String> {
        if self.0.len() < n {
            return Err(format!("ends inside {what}"));
        }
        let (a, b) = self.0.split_at(n);
        self.0 = b;
        Ok(a)
    }
    fn u8(&mut self, what: &str) -> Result<u8, String> {
        Ok(self.take(1, what)?[0])
    }
    fn u32(&mut self, what: &str) -> Result<u32, String> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn f64(&mut self, what: &str) -> Result<f64, String> {
        let b = self.take(8, what)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(f64::from_le_bytes(a))
    }
}

/// Decodes one record's payload.
pub fn decode(payload: &[u8]) -> Result<ViewRecord, String> {
    let mut r = Reader(payload);
    let record = match r.u8("the tag")? {
        TAG_STORED => {
            let id = r.u32("the id")?;
            let has_pose = r.u8("the pose flag")?;
            let (x, y) = (r.f64("x")?, r.f64("y")?);
            let pose = match has_pose {
                0 => None,
                1 => Some([x, y]),
                v => return Err(format!("pose flag {v} (0 or 1 expected)")),
            };
            let (w, h) = (r.u32("the width")?, r.u32("the height")?);
            let n = (w as usize)
                .checked_mul(h as usize)
                .ok_or_else(|| format!("image size {w}×{h} overflows"))?;
            let pixels = r.take(n, "the pixels")?.to_vec();
            let image =
                GrayImage::new(w as usize, h as usize, pixels).map_err(|e| e.to_string())?;
            ViewRecord::Stored { id, pose, image }
        }
        TAG_LOCATED => {
            let id = r.u32("the id")?;
            ViewRecord::Located {
                id,
                pose: [r.f64("x")?, r.f64("y")?],
            }
        }
        t => return Err(format!("unknown record tag {t}")),
    };
    if !r.0.is_empty() {
        return Err(format!("{} bytes after the record", r.0.len()));
    }
    Ok(record)
}

/// Decodes and checks the records of a journal, and loads them into `memory` (empty).
fn load(path: &Path, c: &Contents, memory: &mut ViewMemory) -> Result<(), ViewStoreError> {
    if !memory.is_empty() {
        return Err(ViewStoreError::NotEmpty(memory.len()));
    }
    for (index, (payload, &offset)) in c.records.iter().zip(&c.offsets).enumerate() {
        let refused = |source| ViewStoreError::Refused {
            path: path.to_path_buf(),
            offset,
            index,
            source,
        };
        let record = decode(payload).map_err(|reason| ViewStoreError::Decode {
            path: path.to_path_buf(),
            offset,
            index,
            reason,
        })?;
        match record {
            ViewRecord::Stored { id, pose, image } => {
                let expected = memory.len() as ViewId;
                if id != expected {
                    return Err(ViewStoreError::IdOrder {
                        path: path.to_path_buf(),
                        offset,
                        index,
                        id,
                        expected,
                    });
                }
                memory.insert(&image, pose).map_err(refused)?;
            }
            ViewRecord::Located { id, pose } => memory.locate(id, pose).map_err(refused)?,
        }
    }
    Ok(())
}

/// The open view journal of a running node.
#[derive(Debug)]
pub struct ViewStore {
    journal: Journal,
    buf: Vec<u8>,
}

impl ViewStore {
    /// Opens (or creates) the journal at `path` and loads its views into `memory`, which
    /// must be empty. Returns the store and the damaged tail that was dropped, if any
    /// (the caller logs it). On an error nothing is usable: the node must not start.
    pub fn open(
        path: &Path,
        memory: &mut ViewMemory,
    ) -> Result<(ViewStore, Option<DroppedTail>), ViewStoreError> {
        let (journal, contents) = Journal::open(path, VIEW_JOURNAL)?;
        load(path, &contents, memory)?;
        Ok((
            ViewStore {
                journal,
                buf: Vec::new(),
            },
            contents.dropped,
        ))
    }

    /// Loads the journal at `path` into `memory` without modifying the file (for
    /// inspection and tests, also while a node appends to it).
    pub fn read(
        path: &Path,
        memory: &mut ViewMemory,
    ) -> Result<Option<DroppedTail>, ViewStoreError> {
        let contents = Journal::read(path, VIEW_JOURNAL)?;
        load(path, &contents, memory)?;
        Ok(contents.dropped)
    }

    /// Journals `change` (the image read from `memory`) and syncs it to disk.
    pub fn append(
        &mut self,
        change: &ViewChange,
        memory: &ViewMemory,
    ) -> Result<(), ViewAppendError> {
        let record = match *change {
            ViewChange::Stored { id, pose } => ViewRecord::Stored {
                id,
                pose,
                image: memory
                    .view(id)
                    .ok_or(ViewAppendError::MissingView(id))?
                    .clone(),
            },
            ViewChange::Located { id, pose } => ViewRecord::Located { id, pose },
        };
        encode(&record, &mut self.buf);
        self.journal.append(&self.buf)?;
        Ok(())
    }

    /// The journal file.
    pub fn path(&self) -> &Path {
        self.journal.path()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::matcher::MatcherConfig;
    use aifnav_runtime::journal::TailError;

    use crate::core::matcher::tests::{H, W, noise};

    fn memory() -> ViewMemory {
        ViewMemory::new(MatcherConfig::default(), W, H).unwrap()
    }

    /// A journal of four views (one stored while lost and located later).
    fn journaled(path: &Path) -> ViewMemory {
        let mut m = memory();
        let (mut store, dropped) = ViewStore::open(path, &mut m).unwrap();
        assert!(dropped.is_none());
        let mut record = |m: &mut ViewMemory, img: &GrayImage, pose, lost| {
            let r = m.match_view(img, pose, lost).unwrap();
            let change = if r.is_new {
                ViewChange::Stored {
                    id: r.id,
                    pose: m.pose(r.id),
                }
            } else {
                assert!(r.located);
                ViewChange::Located { id: r.id, pose }
            };
            store.append(&change, m).unwrap();
        };
        record(&mut m, &noise(1), [0.0, 0.0], false);
        record(&mut m, &noise(2), [3.0, 0.0], true);
        record(&mut m, &noise(3), [6.0, 0.0], false);
        record(&mut m, &noise(2), [3.0, 1.0], false);
        record(&mut m, &noise(4), [9.0, 0.0], false);
        m
    }

    fn same(a: &ViewMemory, b: &ViewMemory) {
        assert_eq!(a.len(), b.len());
        for id in 0..a.len() as ViewId {
            assert_eq!(a.view(id), b.view(id), "view {id}");
            assert_eq!(a.pose(id), b.pose(id), "pose of view {id}");
        }
    }

    #[test]
    fn views_and_their_positions_come_back_and_ids_continue() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("views.journal");
        let live = journaled(&path);
        assert_eq!(live.len(), 4);
        assert_eq!(live.pose(1), Some([3.0, 1.0]));
        let mut back = memory();
        let (_store, dropped) = ViewStore::open(&path, &mut back).unwrap();
        assert!(dropped.is_none());
        same(&live, &back);
        // Matching goes on with the same ids: a known view is recognised, a new one
        // gets the next id.
        let r = back.match_view(&noise(3), [6.0, 0.0], false).unwrap();
        assert_eq!((r.id, r.is_new), (2, false));
        let r = back.match_view(&noise(9), [12.0, 0.0], false).unwrap();
        assert_eq!((r.id, r.is_new), (4, true));
    }

    /// A crash inside the last append: at every byte offset of the last record, the
    /// views before it load, the torn one is dropped with a message naming the file and
    /// offset, never loaded.
    #[test]
    fn a_torn_last_view_is_dropped_at_every_offset() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("views.journal");
        let live = journaled(&path);
        let full = std::fs::read(&path).unwrap();
        let c = Journal::read(&path, VIEW_JOURNAL).unwrap();
        let last = *c.offsets.last().unwrap();
        // The last record stores view 3.
        assert!(matches!(
            decode(c.records.last().unwrap()).unwrap(),
            ViewRecord::Stored { id: 3, .. }
        ));
        for cut in last + 1..full.len() as u64 {
            let p = dir.path().join("cut.journal");
            std::fs::write(&p, &full[..cut as usize]).unwrap();
            let mut m = memory();
            let (_s, dropped) = ViewStore::open(&p, &mut m).unwrap();
            let d = dropped.expect("torn tail reported");
            assert_eq!(d.offset, last);
            assert!(d.to_string().contains("cut.journal"), "{d}");
            assert!(d.to_string().contains(&format!("offset {last}")), "{d}");
            assert_eq!(m.len(), 3, "cut at {cut}");
            for id in 0..3 {
                assert_eq!(m.view(id), live.view(id));
            }
        }
    }

    #[test]
    fn a_corrupted_pixel_drops_that_view() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("views.journal");
        journaled(&path);
        let c = Journal::read(&path, VIEW_JOURNAL).unwrap();
        let mut bytes = std::fs::read(&path).unwrap();
        // A pixel of view 2's record (record index 2).
        let at = c.offsets[2] as usize + 8 + 40;
        bytes[at] ^= 0x10;
        std::fs::write(&path, &bytes).unwrap();
        let mut m = memory();
        let (_s, dropped) = ViewStore::open(&path, &mut m).unwrap();
        let d = dropped.unwrap();
        assert!(matches!(d.reason, TailError::Checksum { .. }), "{d}");
        assert_eq!(d.offset, c.offsets[2]);
        assert_eq!(m.len(), 2);
    }

    fn journal_of(path: &Path, records: &[ViewRecord]) {
        let mut j = Journal::create(path, VIEW_JOURNAL, 0).unwrap();
        let mut buf = Vec::new();
        for r in records {
            encode(r, &mut buf);
            j.append(&buf).unwrap();
        }
    }

    #[test]
    fn id_gaps_duplicates_bad_records_and_other_versions_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("views.journal");
        let stored = |id, seed| ViewRecord::Stored {
            id,
            pose: Some([id as f64, 0.0]),
            image: noise(seed),
        };
        let refused = |records: &[ViewRecord]| {
            journal_of(&path, records);
            ViewStore::open(&path, &mut memory()).unwrap_err()
        };
        let e = refused(&[stored(0, 1), stored(2, 2)]);
        assert!(
            matches!(
                e,
                ViewStoreError::IdOrder {
                    id: 2,
                    expected: 1,
                    index: 1,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("views.journal"), "{e}");
        let e = refused(&[stored(0, 1), stored(1, 2), stored(1, 3)]);
        assert!(
            matches!(
                e,
                ViewStoreError::IdOrder {
                    id: 1,
                    expected: 2,
                    ..
                }
            ),
            "{e}"
        );
        let e = refused(&[
            stored(0, 1),
            ViewRecord::Located {
                id: 5,
                pose: [0.0, 0.0],
            },
        ]);
        assert!(matches!(e, ViewStoreError::Refused { index: 1, .. }), "{e}");
        let other_size = ViewRecord::Stored {
            id: 0,
            pose: None,
            image: GrayImage::filled(W + 1, H, 0).unwrap(),
        };
        let e = refused(&[other_size]);
        assert!(matches!(e, ViewStoreError::Refused { index: 0, .. }), "{e}");
        // A record with a good checksum but a bad body.
        let mut j = Journal::create(&path, VIEW_JOURNAL, 0).unwrap();
        j.append(&[TAG_LOCATED, 1, 0]).unwrap();
        j.append(&[9]).unwrap();
        let e = ViewStore::open(&path, &mut memory()).unwrap_err();
        assert!(matches!(e, ViewStoreError::Decode { index: 0, .. }), "{e}");
        // Another format version.
        Journal::create(
            &path,
            Kind {
                version: 2,
                ..VIEW_JOURNAL
            },
            0,
        )
        .unwrap();
        let e = ViewStore::open(&path, &mut memory()).unwrap_err();
        assert!(
            matches!(
                e,
                ViewStoreError::Journal(JournalOpenError::UnsupportedVersion { found: 2, .. })
            ),
            "{e}"
        );
        assert_eq!(decode(&[TAG_STORED, 0]).unwrap_err(), "ends inside the id");
    }
}
