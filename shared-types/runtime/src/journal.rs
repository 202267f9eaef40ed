//! An append-only journal file of checksummed records: what the nodes persist step by
//! step (perception's views, inference's step inputs), each record made durable
//! (`fdatasync`) before anything derived from it is published.
//!
//! # Format
//!
//! ```text
//! header (24 bytes, written once, atomically: a temporary file, synced, renamed)
//!   magic            8 bytes   what the journal holds (chosen by the caller)
//!   format version   u32 LE    (chosen by the caller)
//!   base             u64 LE    caller-defined: the sequence number the first record follows
//!   CRC-32           u32 LE    of the 20 bytes above
//! records, each
//!   payload length   u32 LE    (at most MAX_RECORD)
//!   CRC-32           u32 LE    of the payload
//!   payload          `length` bytes (the caller's encoding)
//! ```
//!
//! A crash in the middle of an append leaves a **torn tail**: a partial length, CRC or
//! payload. [`Journal::open`] reads records until the first one that is incomplete or
//! whose checksum disagrees, reports what it dropped ([`DroppedTail`]: the file, the
//! offset, the reason), truncates the file there and appends after the last good record.
//! Nothing after a bad record is ever returned. A file whose header is damaged, or of
//! another magic or version, is refused ([`JournalOpenError`]): it is not this journal, or
//! not one this build can read, and guessing would mix up ids.
//!
//! [`Journal::read`] does the same without modifying the file (for inspection while a
//! node appends to it).

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// When a journaling node writes a new snapshot (its checkpoint) and starts its journal
/// afresh: whichever comes first. Each node has its own default (inference:
/// `aifnav_inference::persist::DEFAULT_COMPACTION`, the simulator:
/// `aifnav_sim::resume::DEFAULT_COMPACTION`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CompactPolicy {
    /// After this many journal records (≥ 1): inference's steps, the simulator's ticks.
    pub every: u64,
    /// When the journal file reaches this many bytes.
    pub bytes: u64,
}

/// Bytes of the journal header.
pub const HEADER_LEN: u64 = 24;
/// Bytes before each record's payload (length and CRC).
pub const RECORD_OVERHEAD: u64 = 8;
/// Largest payload accepted (64 MiB): a larger length field is damage, not a record.
pub const MAX_RECORD: u32 = 64 << 20;

/// What a journal file is: its magic and format version.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Kind {
    /// The first 8 bytes of the file.
    pub magic: [u8; 8],
    /// The format version this build writes and reads.
    pub version: u32,
}

/// Why the end of a journal was dropped.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TailError {
    /// The file ends inside a record's length and CRC.
    #[error("{bytes} byte(s) left, less than a record header")]
    TornHeader {
        /// Bytes after the last good record.
        bytes: u64,
    },
    /// The record's length field exceeds [`MAX_RECORD`] (damage).
    #[error("record length {length} exceeds the maximum {MAX_RECORD}")]
    BadLength {
        /// The length field read.
        length: u32,
    },
    /// The file ends inside the record's payload.
    #[error("record of {length} bytes, only {available} present")]
    TornPayload {
        /// The length field read.
        length: u32,
        /// Payload bytes present.
        available: u64,
    },
    /// The payload's CRC-32 differs from the stored one.
    #[error("record CRC-32 {computed:#010x}, stored {stored:#010x}")]
    Checksum {
        /// CRC stored in the record.
        stored: u32,
        /// CRC of the payload read.
        computed: u32,
    },
}

/// The end of a journal that was not loaded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}: dropped {bytes} byte(s) from offset {offset} (record {index}): {reason}", path.display())]
pub struct DroppedTail {
    /// The journal file.
    pub path: PathBuf,
    /// Byte offset of the first record not loaded (the file is cut there).
    pub offset: u64,
    /// Index of that record (records before it were loaded).
    pub index: u64,
    /// Bytes dropped.
    pub bytes: u64,
    /// Why.
    pub reason: TailError,
}

/// What [`Journal::open`] / [`Journal::read`] found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Contents {
    /// The header's `base`.
    pub base: u64,
    /// Every good record's payload, in order.
    pub records: Vec<Vec<u8>>,
    /// The byte offset of each record in `records` (for error messages).
    pub offsets: Vec<u64>,
    /// The damaged end that was not loaded, if any.
    pub dropped: Option<DroppedTail>,
}

/// Why a journal could not be opened or created.
#[derive(Debug, thiserror::Error)]
pub enum JournalOpenError {
    /// Reading, writing or syncing the file (or its folder) failed.
    #[error("journal {}: {source}", path.display())]
    Io {
        /// The journal file.
        path: PathBuf,
        /// The system error.
        source: std::io::Error,
    },
    /// The file is shorter than the header.
    #[error("journal {}: {len} bytes, shorter than the {HEADER_LEN}-byte header", path.display())]
    ShortHeader {
        /// The journal file.
        path: PathBuf,
        /// Its length.
        len: u64,
    },
    /// The file starts with another magic (another kind of file).
    #[error("journal {}: magic {found:?}, expected {expected:?}", path.display())]
    BadMagic {
        /// The journal file.
        path: PathBuf,
        /// The first 8 bytes found.
        found: [u8; 8],
        /// The magic of the expected kind.
        expected: [u8; 8],
    },
    /// The file is of another format version.
    #[error("journal {}: format version {found}, this build reads version {supported}", path.display())]
    UnsupportedVersion {
        /// The journal file.
        path: PathBuf,
        /// The version in the header.
        found: u32,
        /// The version this build reads.
        supported: u32,
    },
    /// The header's checksum differs (the header is damaged).
    #[error("journal {}: header CRC-32 {computed:#010x}, stored {stored:#010x}", path.display())]
    HeaderChecksum {
        /// The journal file.
        path: PathBuf,
        /// CRC stored in the header.
        stored: u32,
        /// CRC of the header read.
        computed: u32,
    },
}

/// Why an append failed (the record may be partly written: the journal is unusable and
/// the caller must not publish what depends on the record).
#[derive(Debug, thiserror::Error)]
pub enum JournalAppendError {
    /// The payload is larger than [`MAX_RECORD`].
    #[error("journal {}: record of {len} bytes exceeds the maximum {MAX_RECORD}", path.display())]
    TooLarge {
        /// The journal file.
        path: PathBuf,
        /// The payload's length.
        len: usize,
    },
    /// Writing or syncing failed.
    #[error("journal {}: {source}", path.display())]
    Io {
        /// The journal file.
        path: PathBuf,
        /// The system error.
        source: std::io::Error,
    },
}

/// An open journal, positioned after its last good record.
#[derive(Debug)]
pub struct Journal {
    path: PathBuf,
    file: File,
    base: u64,
    len: u64,
    records: u64,
    buf: Vec<u8>,
}

fn header_bytes(kind: Kind, base: u64) -> [u8; HEADER_LEN as usize] {
    let mut h = [0u8; HEADER_LEN as usize];
    h[..8].copy_from_slice(&kind.magic);
    h[8..12].copy_from_slice(&kind.version.to_le_bytes());
    h[12..20].copy_from_slice(&base.to_le_bytes());
    let crc = crc32fast::hash(&h[..20]);
    h[20..24].copy_from_slice(&crc.to_le_bytes());
    h
}

fn le_u32(b: &[u8]) -> u32 {
    u32::from_le_bytes([b[0], b[1], b[2], b[3]])
}

/// Parses a whole journal image (`bytes` = the file) of `kind`.
pub fn parse(path: &Path, kind: Kind, bytes: &[u8]) -> Result<Contents, JournalOpenError> {
    let p = || path.to_path_buf();
    if (bytes.len() as u64) < HEADER_LEN {
        return Err(JournalOpenError::ShortHeader {
            path: p(),
            len: bytes.len() as u64,
        });
    }
    let mut magic = [0u8; 8];
    magic.copy_from_slice(&bytes[..8]);
    if magic != kind.magic {
        return Err(JournalOpenError::BadMagic {
            path: p(),
            found: magic,
            expected: kind.magic,
        });
    }
    let stored = le_u32(&bytes[20..24]);
    let computed = crc32fast::hash(&bytes[..20]);
    if stored != computed {
        return Err(JournalOpenError::HeaderChecksum {
            path: p(),
            stored,
            computed,
        });
    }
    let version = le_u32(&bytes[8..12]);
    if version != kind.version {
        return Err(JournalOpenError::UnsupportedVersion {
            path: p(),
            found: version,
            supported: kind.version,
        });
    }
    let mut base8 = [0u8; 8];
    base8.copy_from_slice(&bytes[12..20]);
    let base = u64::from_le_bytes(base8);
    let mut records = Vec::new();
    let mut offsets = Vec::new();
    let mut at = HEADER_LEN as usize;
    let mut dropped = None;
    while at < bytes.len() {
        let rest = &bytes[at..];
        let reason = if (rest.len() as u64) < RECORD_OVERHEAD {
            Some(TailError::TornHeader {
                bytes: rest.len() as u64,
            })
        } else {
            let length = le_u32(&rest[..4]);
            let stored = le_u32(&rest[4..8]);
            let available = rest.len() as u64 - RECORD_OVERHEAD;
            if length > MAX_RECORD {
                Some(TailError::BadLength { length })
            } else if u64::from(length) > available {
                Some(TailError::TornPayload { length, available })
            } else {
                let payload = &rest[8..8 + length as usize];
                let computed = crc32fast::hash(payload);
                if computed == stored {
                    records.push(payload.to_vec());
                    offsets.push(at as u64);
                    at += 8 + length as usize;
                    None
                } else {
                    Some(TailError::Checksum { stored, computed })
                }
            }
        };
        if let Some(reason) = reason {
            dropped = Some(DroppedTail {
                path: p(),
                offset: at as u64,
                index: records.len() as u64,
                bytes: (bytes.len() - at) as u64,
                reason,
            });
            break;
        }
    }
    Ok(Contents {
        base,
        records,
        offsets,
        dropped,
    })
}

/// The bytes of a whole journal of `kind` following `base` with `records` (the file
/// [`Journal::create`] and [`Journal::append`] would leave), for a file written at once
/// with [`write_atomic`]: a snapshot whose every record is checksummed. Panics on a
/// record larger than [`MAX_RECORD`].
pub fn image(kind: Kind, base: u64, records: &[&[u8]]) -> Vec<u8> {
    let total: usize = records
        .iter()
        .map(|r| r.len() + RECORD_OVERHEAD as usize)
        .sum();
    let mut out = Vec::with_capacity(HEADER_LEN as usize + total);
    out.extend_from_slice(&header_bytes(kind, base));
    for r in records {
        let len = u32::try_from(r.len())
            .ok()
            .filter(|&l| l <= MAX_RECORD)
            .expect("a journal record of at most MAX_RECORD bytes");
        out.extend_from_slice(&len.to_le_bytes());
        out.extend_from_slice(&crc32fast::hash(r).to_le_bytes());
        out.extend_from_slice(r);
    }
    out
}

/// Syncs the folder holding `path` (so a rename or a new file in it is durable).
pub fn sync_parent(path: &Path) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    File::open(dir)?.sync_all()
}

/// Writes `bytes` to `path` atomically and durably: a temporary file beside it (same
/// name + `.tmp`), synced, renamed over `path`, the folder synced.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    sync_parent(path)
}

impl Journal {
    /// Creates (or atomically replaces) `path` with an empty journal of `kind` whose
    /// records follow `base`.
    pub fn create(path: &Path, kind: Kind, base: u64) -> Result<Journal, JournalOpenError> {
        Self::create_with(path, kind, base, &[])
    }

    /// Creates (or atomically replaces) `path` with a journal of `kind` whose records
    /// follow `base` and start with `records` (written at once with [`write_atomic`]:
    /// the old file or the new one, never a mix). Panics on a record larger than
    /// [`MAX_RECORD`].
    pub fn create_with(
        path: &Path,
        kind: Kind,
        base: u64,
        records: &[&[u8]],
    ) -> Result<Journal, JournalOpenError> {
        let io = |source| JournalOpenError::Io {
            path: path.to_path_buf(),
            source,
        };
        let bytes = image(kind, base, records);
        write_atomic(path, &bytes).map_err(io)?;
        let file = OpenOptions::new().append(true).open(path).map_err(io)?;
        Ok(Journal {
            path: path.to_path_buf(),
            file,
            base,
            len: bytes.len() as u64,
            records: records.len() as u64,
            buf: Vec::new(),
        })
    }

    /// Opens `path` for appending, creating an empty journal (`base` 0) if there is no
    /// file. A damaged tail is cut off (see the module docs) and returned in
    /// [`Contents::dropped`] for the caller to log.
    pub fn open(path: &Path, kind: Kind) -> Result<(Journal, Contents), JournalOpenError> {
        let io = |source| JournalOpenError::Io {
            path: path.to_path_buf(),
            source,
        };
        if !path.exists() {
            let j = Self::create(path, kind, 0)?;
            let c = Contents {
                base: 0,
                records: Vec::new(),
                offsets: Vec::new(),
                dropped: None,
            };
            return Ok((j, c));
        }
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .open(path)
            .map_err(io)?;
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes).map_err(io)?;
        let contents = parse(path, kind, &bytes)?;
        let good = contents
            .dropped
            .as_ref()
            .map_or(bytes.len() as u64, |d| d.offset);
        if good < bytes.len() as u64 {
            file.set_len(good).map_err(io)?;
            file.sync_all().map_err(io)?;
        }
        file.seek(SeekFrom::Start(good)).map_err(io)?;
        Ok((
            Journal {
                path: path.to_path_buf(),
                file,
                base: contents.base,
                len: good,
                records: contents.records.len() as u64,
                buf: Vec::new(),
            },
            contents,
        ))
    }

    /// Reads `path` without modifying it (a damaged tail is reported, not cut).
    pub fn read(path: &Path, kind: Kind) -> Result<Contents, JournalOpenError> {
        let bytes = std::fs::read(path).map_err(|source| JournalOpenError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        parse(path, kind, &bytes)
    }

    /// Appends one record and makes it durable (`fdatasync`) before returning.
    pub fn append(&mut self, payload: &[u8]) -> Result<(), JournalAppendError> {
        self.append_unsynced(payload)?;
        self.sync()
    }

    /// Appends one record without syncing (call [`Journal::sync`] before publishing
    /// anything that depends on it).
    pub fn append_unsynced(&mut self, payload: &[u8]) -> Result<(), JournalAppendError> {
        let len = u32::try_from(payload.len())
            .ok()
            .filter(|&l| l <= MAX_RECORD)
            .ok_or_else(|| JournalAppendError::TooLarge {
                path: self.path.clone(),
                len: payload.len(),
            })?;
        self.buf.clear();
        self.buf.extend_from_slice(&len.to_le_bytes());
        self.buf
            .extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
        self.buf.extend_from_slice(payload);
        self.file
            .write_all(&self.buf)
            .map_err(|source| JournalAppendError::Io {
                path: self.path.clone(),
                source,
            })?;
        self.len += self.buf.len() as u64;
        self.records += 1;
        Ok(())
    }

    /// Makes every appended record durable.
    pub fn sync(&mut self) -> Result<(), JournalAppendError> {
        self.file
            .sync_data()
            .map_err(|source| JournalAppendError::Io {
                path: self.path.clone(),
                source,
            })
    }

    /// The journal file.
    pub fn path(&self) -> &Path {
        &self.path
    }
    /// The header's `base`.
    pub fn base(&self) -> u64 {
        self.base
    }
    /// Bytes in the file (header included).
    pub fn len_bytes(&self) -> u64 {
        self.len
    }
    /// Records in the file.
    pub fn records(&self) -> u64 {
        self.records
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_image_reads_back_as_the_journal_appends_would_have_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("j");
        let mut j = Journal::create(&path, KIND, 9).unwrap();
        j.append(b"one").unwrap();
        j.append(b"").unwrap();
        j.append(b"three").unwrap();
        let img = image(KIND, 9, &[b"one", b"", b"three"]);
        assert_eq!(std::fs::read(&path).unwrap(), img);
        let c = parse(&path, KIND, &img).unwrap();
        assert_eq!(c.records, vec![b"one".to_vec(), vec![], b"three".to_vec()]);
        assert!(c.dropped.is_none());
    }

    const KIND: Kind = Kind {
        magic: *b"AIFTEST\0",
        version: 3,
    };

    fn payload(i: usize) -> Vec<u8> {
        (0..(i * 7 + 3)).map(|k| (k * 31 + i) as u8).collect()
    }

    fn written(dir: &Path, n: usize) -> (PathBuf, Vec<u64>) {
        let path = dir.join("j.journal");
        let mut j = Journal::create(&path, KIND, 42).unwrap();
        let mut ends = vec![j.len_bytes()];
        for i in 0..n {
            j.append(&payload(i)).unwrap();
            ends.push(j.len_bytes());
        }
        assert_eq!(std::fs::metadata(&path).unwrap().len(), j.len_bytes());
        (path, ends)
    }

    #[test]
    fn records_round_trip_and_appends_continue_after_reopen() {
        let dir = tempfile::tempdir().unwrap();
        let (path, _) = written(dir.path(), 5);
        let (mut j, c) = Journal::open(&path, KIND).unwrap();
        assert_eq!(c.base, 42);
        assert_eq!(c.dropped, None);
        assert_eq!(c.records, (0..5).map(payload).collect::<Vec<_>>());
        j.append(&payload(5)).unwrap();
        drop(j);
        let c = Journal::read(&path, KIND).unwrap();
        assert_eq!(c.records, (0..6).map(payload).collect::<Vec<_>>());
        // A missing file is created empty.
        let (j, c) = Journal::open(&dir.path().join("sub/new.journal"), KIND).unwrap();
        assert_eq!((c.base, c.records.len(), j.len_bytes()), (0, 0, HEADER_LEN));
    }

    /// The file cut at every byte offset inside the last record: the records before it
    /// are loaded, the torn one is reported at its offset and cut off, and a new append
    /// goes after the last good record.
    #[test]
    fn a_torn_tail_is_dropped_at_every_offset() {
        let dir = tempfile::tempdir().unwrap();
        let (path, ends) = written(dir.path(), 4);
        let full = std::fs::read(&path).unwrap();
        let (start, end) = (ends[3], ends[4]);
        for cut in start..end {
            let p = dir.path().join(format!("cut{cut}.journal"));
            std::fs::write(&p, &full[..cut as usize]).unwrap();
            let (mut j, c) = Journal::open(&p, KIND).unwrap();
            assert_eq!(c.records, (0..3).map(payload).collect::<Vec<_>>(), "{cut}");
            if cut == start {
                assert_eq!(c.dropped, None, "nothing torn at a record boundary");
            } else {
                let d = c.dropped.expect("torn tail reported");
                assert_eq!((d.offset, d.index, d.bytes), (start, 3, cut - start));
                let msg = d.to_string();
                assert!(msg.contains(&format!("cut{cut}.journal")), "{msg}");
                assert!(msg.contains(&format!("offset {start}")), "{msg}");
            }
            assert_eq!(std::fs::metadata(&p).unwrap().len(), start);
            j.append(b"after").unwrap();
            drop(j);
            let c = Journal::read(&p, KIND).unwrap();
            assert_eq!(c.records.len(), 4);
            assert_eq!(c.records[3], b"after");
            assert_eq!(c.dropped, None);
        }
    }

    #[test]
    fn a_corrupted_byte_drops_that_record_and_everything_after() {
        let dir = tempfile::tempdir().unwrap();
        let (path, ends) = written(dir.path(), 4);
        let full = std::fs::read(&path).unwrap();
        // Every byte of record 1 (length, CRC, payload), flipped in turn.
        for at in ends[1]..ends[2] {
            let mut bad = full.clone();
            bad[at as usize] ^= 0x5a;
            let c = parse(Path::new("x.journal"), KIND, &bad).unwrap();
            assert_eq!(c.records, vec![payload(0)], "byte {at}");
            let d = c.dropped.expect("damage reported");
            assert_eq!(d.offset, ends[1], "byte {at}");
            assert!(
                matches!(
                    d.reason,
                    TailError::Checksum { .. }
                        | TailError::TornPayload { .. }
                        | TailError::BadLength { .. }
                ),
                "byte {at}: {:?}",
                d.reason
            );
        }
    }

    #[test]
    fn another_version_magic_or_a_damaged_header_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let (path, _) = written(dir.path(), 2);
        let other = Kind { version: 4, ..KIND };
        let e = Journal::open(&path, other).unwrap_err();
        assert!(
            matches!(
                e,
                JournalOpenError::UnsupportedVersion {
                    found: 3,
                    supported: 4,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("j.journal"), "{e}");
        let e = Journal::open(
            &path,
            Kind {
                magic: *b"OTHERKND",
                ..KIND
            },
        )
        .unwrap_err();
        assert!(matches!(e, JournalOpenError::BadMagic { .. }), "{e}");
        let mut bytes = std::fs::read(&path).unwrap();
        bytes[14] ^= 1; // the base
        std::fs::write(&path, &bytes).unwrap();
        let e = Journal::open(&path, KIND).unwrap_err();
        assert!(matches!(e, JournalOpenError::HeaderChecksum { .. }), "{e}");
        std::fs::write(&path, &bytes[..10]).unwrap();
        let e = Journal::open(&path, KIND).unwrap_err();
        assert!(
            matches!(e, JournalOpenError::ShortHeader { len: 10, .. }),
            "{e}"
        );
        // Refused files are left as they were.
        assert_eq!(std::fs::read(&path).unwrap(), &bytes[..10]);
    }
}
