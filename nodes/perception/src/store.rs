//! Perception's view memory on disk: an append-only journal of what the matcher stored
//! ([`aifnav_runtime::journal`]: length, CRC-32, payload per record), so a restarted
//! perception node keeps its views and the ids the inference model knows them by.
//!
//! This is the process layer's file (like inference's checkpoint); the matcher itself
//! ([`ViewMemory`]) does no I/O: the node reports what a match changed
//! ([`ViewChange`]), this module journals it, and at start the records are handed back to
//! the memory ([`ViewMemory::insert`], [`ViewMemory::locate`]).
//!
//! # Views on disk
//!
//! [`ViewStore::open_on_disk`] also makes the journal the memory's view source
//! ([`JournalViews`]): the matcher keeps only its descriptors and positions in memory,
//! and the full image of a candidate it compares is read back from the view's record
//! (by offset, checksum verified) through a bounded LRU cache of decoded views
//! (`[perception] view_cache` of the profile). A view the matcher has just stored stays
//! in memory until its record is appended ([`ViewStore::append`], which reports the
//! record's offset, [`ViewMemory::persisted`]); then it enters the cache. A record that
//! cannot be read back (missing, short, failing its checksum, or not this view's) is a
//! [`ViewReadError`] naming the file and the offset, and fails the match that needed it.
//! [`ViewStore::open`] keeps the views in memory ([`crate::core::views::InMemoryViews`]).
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

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use aifnav_runtime::journal::{
    Contents, DroppedTail, Journal, JournalAppendError, JournalOpenError, Kind, RECORD_OVERHEAD,
};
use rustc_hash::FxHashMap;

use crate::PerceptionError;
use crate::core::error::ViewSourceError;
use crate::core::gray::GrayImage;
use crate::core::matcher::{ViewId, ViewMemory};
use crate::core::views::{Access, ViewSource};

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
    /// The journal cannot be opened for reading views back ([`JournalViews`]).
    #[error("{0}")]
    Views(#[from] ViewReadError),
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
    /// The memory could not give the view's image, or refused its record's offset.
    #[error("view journal: {0}")]
    View(#[from] PerceptionError),
}

/// Why [`JournalViews`] could not give a view back (wrapped in
/// [`PerceptionError::ViewSource`] when a match needed it).
#[derive(Debug, thiserror::Error)]
pub enum ViewReadError {
    /// The journal cannot be opened for reading.
    #[error("view journal {}: cannot open it to read views back: {source}", path.display())]
    Open {
        /// The journal file.
        path: PathBuf,
        /// The system error.
        source: std::io::Error,
    },
    /// The cache must hold at least one view.
    #[error("view journal {}: a view cache of 0 views (perception.view_cache must be at least 1)", path.display())]
    EmptyCache {
        /// The journal file.
        path: PathBuf,
    },
    /// The view has no record in the journal (it was never appended).
    #[error("view journal {}: view {id} has no record", path.display())]
    NotOnDisk {
        /// The journal file.
        path: PathBuf,
        /// The view.
        id: ViewId,
    },
    /// Reading the record failed (e.g. the file ends before it: a missing record).
    #[error("view journal {}: view {id}'s record at offset {offset}: {source}", path.display())]
    Io {
        /// The journal file.
        path: PathBuf,
        /// The record's offset.
        offset: u64,
        /// The view.
        id: ViewId,
        /// The system error.
        source: std::io::Error,
    },
    /// The record's length is not that of a stored view of the memory's size.
    #[error("view journal {}: view {id}'s record at offset {offset} is {found} bytes long, {expected} expected", path.display())]
    Length {
        /// The journal file.
        path: PathBuf,
        /// The record's offset.
        offset: u64,
        /// The view.
        id: ViewId,
        /// The length field read.
        found: u32,
        /// The length of the record of a stored view.
        expected: usize,
    },
    /// The record's payload fails its CRC-32 (damaged on disk).
    #[error("view journal {}: view {id}'s record at offset {offset}: CRC-32 {computed:#010x}, stored {stored:#010x}", path.display())]
    Checksum {
        /// The journal file.
        path: PathBuf,
        /// The record's offset.
        offset: u64,
        /// The view.
        id: ViewId,
        /// CRC stored in the record.
        stored: u32,
        /// CRC of the payload read.
        computed: u32,
    },
    /// The record passes its checksum but is not the stored view `id` of the memory's
    /// size (or does not decode).
    #[error("view journal {}: record at offset {offset} is not view {id}'s: {reason}", path.display())]
    WrongRecord {
        /// The journal file.
        path: PathBuf,
        /// The record's offset.
        offset: u64,
        /// The view.
        id: ViewId,
        /// What it is instead.
        reason: String,
    },
}

/// Bytes of a stored view's record payload before its pixels.
const STORED_HEAD: usize = 1 + 4 + 1 + 8 + 8 + 4 + 4;

/// Encodes a stored view's payload.
fn encode_stored(id: ViewId, pose: Option<[f64; 2]>, image: &GrayImage, out: &mut Vec<u8>) {
    out.clear();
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

/// Encodes one record's payload.
pub fn encode(record: &ViewRecord, out: &mut Vec<u8>) {
    out.clear();
    match record {
        ViewRecord::Stored { id, pose, image } => encode_stored(*id, *pose, image, out),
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
                memory.persisted(id, offset).map_err(refused)?;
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
        Self::open_with(path, None, memory)
    }

    /// [`ViewStore::open`] with the views on disk: `memory` (empty) reads the full views
    /// back from this journal ([`JournalViews`], a cache of `cache_views` decoded views)
    /// and keeps only their descriptors and positions.
    pub fn open_on_disk(
        path: &Path,
        cache_views: usize,
        memory: &mut ViewMemory,
    ) -> Result<(ViewStore, Option<DroppedTail>), ViewStoreError> {
        Self::open_with(path, Some(cache_views), memory)
    }

    /// [`ViewStore::open`], the views on disk behind a cache of `cache_views` views if
    /// given.
    fn open_with(
        path: &Path,
        cache_views: Option<usize>,
        memory: &mut ViewMemory,
    ) -> Result<(ViewStore, Option<DroppedTail>), ViewStoreError> {
        if !memory.is_empty() {
            return Err(ViewStoreError::NotEmpty(memory.len()));
        }
        let (journal, contents) = Journal::open(path, VIEW_JOURNAL)?;
        if let Some(cache) = cache_views {
            let (w, h) = memory.size();
            let views = JournalViews::open(path, w, h, cache)?;
            memory
                .set_view_source(Box::new(views))
                .map_err(|_| ViewStoreError::NotEmpty(memory.len()))?;
        }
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
        memory: &mut ViewMemory,
    ) -> Result<(), ViewAppendError> {
        self.append_unsynced(change, memory)?;
        self.sync()
    }

    /// Journals `change` without syncing (call [`ViewStore::sync`] before publishing what
    /// names the view), and tells `memory` where a stored view's record is
    /// ([`ViewMemory::persisted`]).
    pub fn append_unsynced(
        &mut self,
        change: &ViewChange,
        memory: &mut ViewMemory,
    ) -> Result<(), ViewAppendError> {
        let offset = self.journal.len_bytes();
        match *change {
            ViewChange::Stored { id, pose } => {
                let image = memory.view(id)?.ok_or(ViewAppendError::MissingView(id))?;
                encode_stored(id, pose, image, &mut self.buf);
                self.journal.append_unsynced(&self.buf)?;
                memory.persisted(id, offset)?;
            }
            ViewChange::Located { id, pose } => {
                encode(&ViewRecord::Located { id, pose }, &mut self.buf);
                self.journal.append_unsynced(&self.buf)?;
            }
        }
        Ok(())
    }

    /// Makes every appended record durable.
    pub fn sync(&mut self) -> Result<(), ViewAppendError> {
        Ok(self.journal.sync()?)
    }

    /// The journal file.
    pub fn path(&self) -> &Path {
        self.journal.path()
    }
}

const NIL: u32 = u32::MAX;
/// `offsets` of a view whose record is not appended yet.
const NOT_ON_DISK: u64 = u64::MAX;

/// One cached view and its neighbours in the recency list.
struct Slot {
    id: ViewId,
    image: GrayImage,
    /// Towards the most / least recently used.
    newer: u32,
    older: u32,
}

/// A bounded least-recently-used cache of decoded views (O(1) look-up, use and
/// eviction: a map and a doubly linked list over the slots).
struct Lru {
    capacity: usize,
    slots: Vec<Slot>,
    at: FxHashMap<ViewId, u32>,
    newest: u32,
    oldest: u32,
}

impl Lru {
    fn new(capacity: usize) -> Self {
        Self {
            capacity,
            slots: Vec::new(),
            at: FxHashMap::default(),
            newest: NIL,
            oldest: NIL,
        }
    }

    fn unlink(&mut self, i: u32) {
        let (newer, older) = (self.slots[i as usize].newer, self.slots[i as usize].older);
        match newer {
            NIL => self.newest = older,
            n => self.slots[n as usize].older = older,
        }
        match older {
            NIL => self.oldest = newer,
            o => self.slots[o as usize].newer = newer,
        }
    }

    fn push_newest(&mut self, i: u32) {
        self.slots[i as usize].newer = NIL;
        self.slots[i as usize].older = self.newest;
        match self.newest {
            NIL => self.oldest = i,
            n => self.slots[n as usize].newer = i,
        }
        self.newest = i;
    }

    /// The cached view `id`; `touch`: count it as just used.
    fn get(&mut self, id: ViewId, touch: bool) -> Option<&GrayImage> {
        let i = *self.at.get(&id)?;
        if touch && self.newest != i {
            self.unlink(i);
            self.push_newest(i);
        }
        Some(&self.slots[i as usize].image)
    }

    /// Caches `image` as view `id` (not cached yet), the newest; evicts the least
    /// recently used view when full.
    fn insert(&mut self, id: ViewId, image: GrayImage) -> &GrayImage {
        let i = if self.slots.len() < self.capacity {
            self.slots.push(Slot {
                id,
                image,
                newer: NIL,
                older: NIL,
            });
            (self.slots.len() - 1) as u32
        } else {
            let i = self.oldest;
            self.unlink(i);
            let slot = &mut self.slots[i as usize];
            self.at.remove(&slot.id);
            slot.id = id;
            slot.image = image;
            i
        };
        self.at.insert(id, i);
        self.push_newest(i);
        &self.slots[i as usize].image
    }

    fn len(&self) -> usize {
        self.slots.len()
    }
}

/// The full views of a [`ViewMemory`] read back from its view journal (the process
/// layer's [`ViewSource`], see the module docs): per view the offset of its record (8
/// bytes), a bounded LRU cache of decoded views, and the views stored but not yet
/// appended.
pub struct JournalViews {
    path: PathBuf,
    file: File,
    width: usize,
    height: usize,
    /// The record of each view, index = id ([`NOT_ON_DISK`] until appended).
    offsets: Vec<u64>,
    /// Views stored by the matcher whose record is not appended yet.
    pending: FxHashMap<ViewId, GrayImage>,
    cache: Lru,
    /// The last view read for an [`Access::Peek`] that missed the cache.
    peeked: Option<GrayImage>,
    buf: Vec<u8>,
    /// Records read from the file.
    reads: u64,
}

impl std::fmt::Debug for JournalViews {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("JournalViews")
            .field("path", &self.path)
            .field("views", &self.offsets.len())
            .field("cached", &self.cache.len())
            .field("capacity", &self.cache.capacity)
            .field("reads", &self.reads)
            .finish_non_exhaustive()
    }
}

impl JournalViews {
    /// Reads `width × height` views back from the view journal at `path` (which must
    /// exist), caching up to `capacity` (≥ 1) decoded views. Views are known to it as
    /// they are put and persisted (see [`ViewStore::open_on_disk`]).
    pub fn open(
        path: &Path,
        width: usize,
        height: usize,
        capacity: usize,
    ) -> Result<Self, ViewReadError> {
        if capacity == 0 {
            return Err(ViewReadError::EmptyCache {
                path: path.to_path_buf(),
            });
        }
        let file = File::open(path).map_err(|source| ViewReadError::Open {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
            width,
            height,
            offsets: Vec::new(),
            pending: FxHashMap::default(),
            cache: Lru::new(capacity),
            peeked: None,
            buf: Vec::new(),
            reads: 0,
        })
    }

    /// Views held decoded in the cache, and its capacity.
    pub fn cached(&self) -> (usize, usize) {
        (self.cache.len(), self.cache.capacity)
    }

    /// Records read from the file so far.
    pub fn reads(&self) -> u64 {
        self.reads
    }

    /// Reads and checks view `id`'s record.
    fn read(&mut self, id: ViewId) -> Result<GrayImage, ViewReadError> {
        let path = || self.path.clone();
        let offset = match self.offsets.get(id as usize) {
            Some(&o) if o != NOT_ON_DISK => o,
            _ => return Err(ViewReadError::NotOnDisk { path: path(), id }),
        };
        let expected = STORED_HEAD + self.width * self.height;
        self.buf.resize(RECORD_OVERHEAD as usize + expected, 0);
        let io = |source| ViewReadError::Io {
            path: self.path.clone(),
            offset,
            id,
            source,
        };
        let mut f = &self.file;
        f.seek(SeekFrom::Start(offset)).map_err(io)?;
        f.read_exact(&mut self.buf).map_err(io)?;
        self.reads += 1;
        let le = |b: &[u8]| u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        let (length, stored) = (le(&self.buf[..4]), le(&self.buf[4..8]));
        if length as usize != expected {
            return Err(ViewReadError::Length {
                path: path(),
                offset,
                id,
                found: length,
                expected,
            });
        }
        let payload = &self.buf[RECORD_OVERHEAD as usize..];
        let computed = crc32fast::hash(payload);
        if computed != stored {
            return Err(ViewReadError::Checksum {
                path: path(),
                offset,
                id,
                stored,
                computed,
            });
        }
        let wrong = |reason| ViewReadError::WrongRecord {
            path: path(),
            offset,
            id,
            reason,
        };
        match decode(payload).map_err(wrong)? {
            ViewRecord::Stored { id: found, .. } if found != id => {
                Err(wrong(format!("it stores view {found}")))
            }
            ViewRecord::Stored { image, .. } => Ok(image),
            ViewRecord::Located { .. } => Err(wrong("it locates a view".to_string())),
        }
    }
}

impl ViewSource for JournalViews {
    fn put(&mut self, id: ViewId, view: &GrayImage) {
        debug_assert_eq!(id as usize, self.offsets.len(), "ids come in order");
        self.offsets.push(NOT_ON_DISK);
        self.pending.insert(id, view.clone());
    }

    fn get(&mut self, id: ViewId, access: Access) -> Result<&GrayImage, ViewSourceError> {
        if self.pending.contains_key(&id) {
            return Ok(&self.pending[&id]);
        }
        let keep = access == Access::Keep;
        if self.cache.at.contains_key(&id) {
            return Ok(self.cache.get(id, keep).expect("cached"));
        }
        let image = self.read(id).map_err(ViewSourceError::new)?;
        Ok(if keep {
            self.cache.insert(id, image)
        } else {
            self.peeked.insert(image)
        })
    }

    fn persisted(&mut self, id: ViewId, location: u64) -> Result<(), ViewSourceError> {
        let Some(o) = self.offsets.get_mut(id as usize) else {
            return Err(ViewSourceError::new(ViewReadError::NotOnDisk {
                path: self.path.clone(),
                id,
            }));
        };
        *o = location;
        // Just stored: likely compared again soon (the next steps near it).
        if let Some(image) = self.pending.remove(&id) {
            self.cache.insert(id, image);
        }
        Ok(())
    }

    fn resident_bytes(&self) -> usize {
        let view = self.width * self.height;
        (self.pending.len() + self.cache.len() + usize::from(self.peeked.is_some())) * view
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
        journaled_with(path, None)
    }

    /// [`journaled`], the views in memory (`cache` `None`) or on disk behind a cache of
    /// `cache` views.
    fn journaled_with(path: &Path, cache: Option<usize>) -> ViewMemory {
        let mut m = memory();
        let (mut store, dropped) = match cache {
            None => ViewStore::open(path, &mut m),
            Some(c) => ViewStore::open_on_disk(path, c, &mut m),
        }
        .unwrap();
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

    fn same(a: &mut ViewMemory, b: &mut ViewMemory) {
        assert_eq!(a.len(), b.len());
        for id in 0..a.len() as ViewId {
            let va = a.view(id).unwrap().cloned();
            assert!(va.is_some());
            assert_eq!(va.as_ref(), b.view(id).unwrap(), "view {id}");
            assert_eq!(a.pose(id), b.pose(id), "pose of view {id}");
        }
    }

    #[test]
    fn views_and_their_positions_come_back_and_ids_continue() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("views.journal");
        let mut live = journaled(&path);
        assert_eq!(live.len(), 4);
        assert_eq!(live.pose(1), Some([3.0, 1.0]));
        let mut back = memory();
        let (_store, dropped) = ViewStore::open(&path, &mut back).unwrap();
        assert!(dropped.is_none());
        same(&mut live, &mut back);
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
        let mut live = journaled(&path);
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
                assert_eq!(m.view(id).unwrap(), live.view(id).unwrap());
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

    /// The views on disk behind a cache of 2 (four views: reads and evictions): a
    /// restart reloads them on disk or in memory alike, and matching goes on with the
    /// same ids and scores as with the views in memory.
    #[test]
    fn views_on_disk_come_back_and_match_as_in_memory() {
        let dir = tempfile::tempdir().unwrap();
        let (disk, mem) = (
            dir.path().join("disk.journal"),
            dir.path().join("mem.journal"),
        );
        let mut live_disk = journaled_with(&disk, Some(2));
        let mut live_mem = journaled(&mem);
        same(&mut live_disk, &mut live_mem);
        assert!(live_disk.source_resident_bytes() <= 3 * W * H);
        assert_eq!(live_mem.source_resident_bytes(), 4 * W * H);
        assert_eq!(std::fs::read(&disk).unwrap(), std::fs::read(&mem).unwrap());
        drop(live_disk);
        let mut back = memory();
        let (mut store, dropped) = ViewStore::open_on_disk(&disk, 2, &mut back).unwrap();
        assert!(dropped.is_none());
        same(&mut back, &mut live_mem);
        for (q, pose, lost) in [
            (noise(3), [6.0, 0.0], false),
            (noise(1), [9.0, 0.0], true),
            (noise(2), [0.0, 0.0], false),
            (noise(9), [12.0, 0.0], false),
            (noise(9), [12.0, 0.0], true),
        ] {
            let a = back.match_view(&q, pose, lost).unwrap();
            let b = live_mem.match_view(&q, pose, lost).unwrap();
            assert_eq!(a, b);
            if a.is_new {
                let c = ViewChange::Stored {
                    id: a.id,
                    pose: back.pose(a.id),
                };
                store.append(&c, &mut back).unwrap();
            }
        }
        assert_eq!(back.len(), 5);
        let mut again = memory();
        ViewStore::read(&disk, &mut again).unwrap();
        same(&mut again, &mut live_mem);
    }

    /// Flips a byte of view `id`'s record in the journal at `path`.
    fn damage(path: &Path, id: ViewId) -> u64 {
        let c = Journal::read(path, VIEW_JOURNAL).unwrap();
        let index = c
            .records
            .iter()
            .position(|r| matches!(decode(r), Ok(ViewRecord::Stored { id: i, .. }) if i == id))
            .unwrap();
        let offset = c.offsets[index];
        let mut bytes = std::fs::read(path).unwrap();
        bytes[offset as usize + 8 + 40] ^= 0x10;
        std::fs::write(path, &bytes).unwrap();
        offset
    }

    /// A record damaged or cut off after it was loaded is a typed error naming the file
    /// and the offset, for the match that needs it, never a panic; the memory is
    /// unchanged by the failed match.
    #[test]
    fn a_damaged_or_missing_record_on_disk_is_a_typed_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("views.journal");
        journaled(&path);
        let mut m = memory();
        // A cache of one view: view 3 (the last loaded) is cached, 0, 1 and 2 are read.
        let (_store, _) = ViewStore::open_on_disk(&path, 1, &mut m).unwrap();
        let c = Journal::read(&path, VIEW_JOURNAL).unwrap();
        let offset = damage(&path, 0);
        let e = m.view(0).unwrap_err();
        let PerceptionError::ViewSource { id: 0, error } = &e else {
            panic!("{e:?}")
        };
        match error.downcast_ref::<ViewReadError>() {
            Some(ViewReadError::Checksum {
                path: p,
                offset: o,
                id: 0,
                ..
            }) => assert_eq!((p.as_path(), *o), (path.as_path(), offset)),
            other => panic!("{other:?}"),
        }
        let msg = e.to_string();
        assert!(
            msg.contains("views.journal") && msg.contains(&format!("offset {offset}")),
            "{msg}"
        );
        // A lost match compares every view through the index: it needs view 0.
        let r = m.match_view(&noise(1), [0.0, 0.0], true);
        assert!(
            matches!(r, Err(PerceptionError::ViewSource { id: 0, .. })),
            "{r:?}"
        );
        assert_eq!(m.len(), 4);
        // The file cut inside view 2's record (record 2): that view is missing.
        let cut = c.offsets[2] + 10;
        let f = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
        f.set_len(cut).unwrap();
        let e = m.view(2).unwrap_err();
        let PerceptionError::ViewSource { id: 2, error } = &e else {
            panic!("{e:?}")
        };
        match error.downcast_ref::<ViewReadError>() {
            Some(ViewReadError::Io { offset, source, .. }) => {
                assert_eq!(*offset, c.offsets[2]);
                assert_eq!(source.kind(), std::io::ErrorKind::UnexpectedEof);
            }
            other => panic!("{other:?}"),
        }
        assert!(e.to_string().contains("views.journal"), "{e}");
        // View 3 is still in the cache.
        assert_eq!(m.view(3).unwrap(), Some(&noise(4)));
        // A cache of no view is refused.
        let e = ViewStore::open_on_disk(&path, 0, &mut memory()).unwrap_err();
        assert!(
            matches!(e, ViewStoreError::Views(ViewReadError::EmptyCache { .. })),
            "{e}"
        );
    }

    /// The least recently used view is the one evicted, and a look-up (peek) changes
    /// neither what is cached nor the order.
    #[test]
    fn the_cache_evicts_the_least_recently_used_view() {
        let mut c = Lru::new(2);
        let img = |v| GrayImage::filled(W, H, v).unwrap();
        c.insert(0, img(0));
        c.insert(1, img(1));
        assert!(c.get(0, true).is_some());
        c.insert(2, img(2));
        assert!(c.get(1, false).is_none(), "1 was the least recently used");
        assert_eq!(c.get(0, false), Some(&img(0)));
        assert!(c.get(2, false).is_some());
        // 0 is now older than 2 (peeks do not count): 0 goes.
        c.insert(3, img(3));
        assert!(c.get(0, false).is_none());
        assert_eq!(c.get(2, true), Some(&img(2)));
        assert_eq!(c.get(3, true), Some(&img(3)));
        assert_eq!(c.len(), 2);
    }
}
