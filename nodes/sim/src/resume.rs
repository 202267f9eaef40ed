//! The simulator's **resume point** (`--resume PATH`): what a restarted simulator process
//! needs to continue the same world where it was, made crash-safe with the project's
//! journal ([`aifnav_runtime::journal`]), as inference's checkpoint and journal are.
//!
//! # What it holds
//!
//! The state before the sensing of control tick `ticks` ([`TickState`]): the simulator's
//! [`SimState`] (ground-truth pose and velocities, the odometry's pose, distance and
//! drift, simulated time as the physics step count, the positions of the three ChaCha8
//! random streams, collisions, boxes, faults and scenario events) and the floor seen, plus
//! the process's counters (captures, the odometry error, rejected commands, the last
//! coverage row, the agent's verdict, the last motion result) and where the output files
//! `trajectory.csv` and `coverage.csv` were (bytes and rows). Restored, the simulator
//! senses tick `ticks` again and draws the same random numbers: the run goes on as if it
//! had not stopped (the lidar noise of a tick re-sent to a restarted node aside, which
//! the protocol makes anyway).
//!
//! # Files
//!
//! - `PATH`, the **snapshot**: a journal image of kind [`SNAPSHOT`] with one record,
//!   written whole and atomically (temporary file, fsync, rename, fsync of the folder),
//!   so it is never torn: one that does not parse, fails a checksum or does not decode
//!   is refused ([`ResumeError`]), nothing is loaded. Its payload is the postcard of
//!   `(Identity, epoch, TickState, seen floor as a bitset)`.
//! - `PATH.journal` ([`journal_path`]), a journal of kind [`TICK_JOURNAL`] whose header
//!   `base` is the epoch of the snapshot it follows; one record a control tick, the
//!   postcard of `(TickState, cells newly seen)`, appended after the tick is integrated
//!   and before it is published (written to the OS: a SIGKILL loses nothing), made
//!   durable (`fdatasync`, the CSV files first) before every panorama capture and at
//!   least once a second. A torn or corrupt tail is dropped with a message naming the
//!   file and offset ([`aifnav_runtime::journal::DroppedTail`]), never loaded.
//!
//! # Compaction
//!
//! At start (fresh or resumed) and every [`CompactPolicy::every`] ticks (or
//! [`CompactPolicy::bytes`] of journal), a new snapshot of epoch `e + 1` is written, then
//! the journal replaced by an empty one of base `e + 1`. A crash between the two leaves
//! the new snapshot with the old journal (base `e`), which holds nothing newer: it is
//! ignored. A journal of a later epoch than its snapshot, records that do not follow the
//! snapshot's tick one by one, or a journal without its snapshot are refused.
//!
//! # The output files
//!
//! Each record holds the CSV files' lengths, flushed to the OS before it is appended.
//! On resume the newest record whose lengths the files have is taken (after a power cut
//! the files may be shorter than records the OS wrote back first; a SIGKILL loses no
//! byte), the files are cut there and the run appends: no row is lost or written twice.
//!
//! # Boundary
//!
//! The snapshot names the run it belongs to ([`Identity`]: world, its map, start, robot,
//! physics, seed, clock mode, scenario). A resume point of another run is refused naming
//! the first field that differs.

use std::path::{Path, PathBuf};

use aifnav_runtime::journal::{self, DroppedTail, Journal, JournalAppendError, Kind};
use serde::{Deserialize, Serialize};

use crate::config::NodeConfig;
use crate::core::sim::SimState;
use crate::output::CsvPosition;

/// Magic and version of the snapshot file.
pub const SNAPSHOT: Kind = Kind {
    magic: *b"AIFNAVS\0",
    version: 1,
};

/// Magic and version of the tick journal.
pub const TICK_JOURNAL: Kind = Kind {
    magic: *b"AIFNAVT\0",
    version: 1,
};

/// The journal beside snapshot `path`: `PATH.journal`.
pub fn journal_path(path: &Path) -> PathBuf {
    let mut p = path.as_os_str().to_owned();
    p.push(".journal");
    PathBuf::from(p)
}

/// The run a resume point belongs to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Identity {
    pub world: String,
    /// CRC-32 of the map's cells and its size and resolution.
    pub map_crc: u32,
    /// Start pose `[x, y, yaw]`, map frame.
    pub start: [f64; 3],
    pub robot: String,
    /// CRC-32 of the simulator parameters (JSON).
    pub params_crc: u32,
    pub substeps: u32,
    pub seed: u64,
    /// `lockstep` or `realtime`.
    pub mode: String,
    /// CRC-32 of the scenario's events (JSON).
    pub scenario_crc: u32,
}

impl Identity {
    /// The identity of the run `cfg` configures.
    pub fn of(cfg: &NodeConfig) -> Self {
        let g = &cfg.world.grid;
        let mut map = Vec::with_capacity(g.len() + 24);
        map.extend_from_slice(&(g.width() as u64).to_le_bytes());
        map.extend_from_slice(&(g.height() as u64).to_le_bytes());
        map.extend_from_slice(&g.resolution().to_le_bytes());
        map.extend(g.cells().iter().map(|&c| c as u8));
        let s = cfg.world.start;
        Identity {
            world: cfg.world.name.clone(),
            map_crc: crc32fast::hash(&map),
            start: [s.x, s.y, s.yaw],
            robot: cfg.profile.name.clone(),
            params_crc: json_crc(&cfg.params),
            substeps: cfg.substeps,
            seed: cfg.seed,
            mode: cfg.mode.as_str().to_owned(),
            scenario_crc: json_crc(&cfg.scenario),
        }
    }

    /// The first field in which `self` (the file's) differs from `run`'s: its name, the
    /// file's value and the run's.
    fn differs(&self, run: &Identity) -> Option<(&'static str, String, String)> {
        let f = |name, a: String, b: String| (a != b).then_some((name, a, b));
        f("world", self.world.clone(), run.world.clone())
            .or_else(|| {
                f(
                    "map",
                    format!("{:#010x}", self.map_crc),
                    format!("{:#010x}", run.map_crc),
                )
            })
            .or_else(|| {
                f(
                    "start",
                    format!("{:?}", self.start),
                    format!("{:?}", run.start),
                )
            })
            .or_else(|| f("robot", self.robot.clone(), run.robot.clone()))
            .or_else(|| {
                f(
                    "simulator parameters",
                    format!("{:#010x}", self.params_crc),
                    format!("{:#010x}", run.params_crc),
                )
            })
            .or_else(|| {
                f(
                    "substeps",
                    self.substeps.to_string(),
                    run.substeps.to_string(),
                )
            })
            .or_else(|| f("seed", self.seed.to_string(), run.seed.to_string()))
            .or_else(|| f("mode", self.mode.clone(), run.mode.clone()))
            .or_else(|| {
                f(
                    "scenario",
                    format!("{:#010x}", self.scenario_crc),
                    format!("{:#010x}", run.scenario_crc),
                )
            })
    }
}

/// CRC-32 of a value's JSON (a fingerprint).
fn json_crc<T: Serialize>(v: &T) -> u32 {
    crc32fast::hash(
        serde_json::to_string(v)
            .expect("configuration values serialise")
            .as_bytes(),
    )
}

/// The state before the sensing of control tick `ticks` (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TickState {
    pub ticks: u64,
    pub sim: SimState,
    pub captures: u64,
    /// Odometry position error at the last tick and the largest, metres.
    pub odom_error: (f64, f64),
    pub rejected_cmd: u64,
    /// The last coverage row's (distance, covered).
    pub last_coverage: Option<(f64, f64)>,
    pub complete_at_step: Option<u64>,
    /// The sequence number of the last motion result the simulator captured for.
    pub last_motion_seq: Option<u64>,
    pub trajectory: CsvPosition,
    pub coverage: CsvPosition,
}

pub use aifnav_runtime::journal::CompactPolicy;

/// The simulator's compaction: a snapshot every 20,000 ticks or 16 MiB of tick journal.
pub const DEFAULT_COMPACTION: CompactPolicy = CompactPolicy {
    every: 20_000,
    bytes: 16 << 20,
};

/// Why a resume point is refused (the simulator must not start on it) or cannot be
/// kept.
#[derive(Debug, thiserror::Error)]
pub enum ResumeError {
    #[error("resume point {}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The snapshot is not a whole, checksummed snapshot of this version.
    #[error("resume point {}: damaged, not loaded: {reason}", path.display())]
    Damaged { path: PathBuf, reason: String },
    /// The snapshot is of another run.
    #[error(
        "resume point {} belongs to another run: its {field} is {found}, this run's is {expected}",
        path.display()
    )]
    Mismatch {
        path: PathBuf,
        field: &'static str,
        found: String,
        expected: String,
    },
    /// A journal without a snapshot.
    #[error(
        "resume journal {} exists but its snapshot {} does not: refusing to guess the world it follows",
        journal.display(),
        path.display()
    )]
    Orphan { path: PathBuf, journal: PathBuf },
    /// The journal does not continue the snapshot.
    #[error("resume journal {}: {reason}", journal.display())]
    Journal { journal: PathBuf, reason: String },
    /// The output files are shorter than the snapshot says (another run's files).
    #[error("resume point {}: {reason}", path.display())]
    Outputs { path: PathBuf, reason: String },
    #[error("resume journal: {0}")]
    Append(#[from] JournalAppendError),
}

/// A resume point read back ([`load`]).
#[derive(Debug, Clone)]
pub struct Loaded {
    /// The snapshot's epoch.
    pub epoch: u64,
    /// The snapshot's state and seen floor.
    pub snapshot: (TickState, Vec<u32>),
    /// The journal's records after it, in order: each tick's state and newly seen cells.
    pub records: Vec<(TickState, Vec<u32>)>,
    /// The journal's damaged end, dropped.
    pub dropped: Option<DroppedTail>,
    /// The journal was of an older epoch (a crash inside a compaction) and ignored.
    pub stale_journal: bool,
}

impl Loaded {
    /// The newest state whose output files `fits` (their lengths are at least its
    /// positions), and the floor seen then; with the number of newer records left out.
    /// `None` if not even the snapshot fits.
    pub fn newest(
        &self,
        fits: impl Fn(&TickState) -> bool,
    ) -> Option<(TickState, Vec<u32>, usize)> {
        if !fits(&self.snapshot.0) {
            return None;
        }
        let n = self.records.iter().take_while(|r| fits(&r.0)).count();
        let mut seen = self.snapshot.1.clone();
        for r in &self.records[..n] {
            seen.extend_from_slice(&r.1);
        }
        let state = self.records[..n]
            .last()
            .map_or(&self.snapshot.0, |r| &r.0)
            .clone();
        Some((state, seen, self.records.len() - n))
    }
}

type SnapshotPayload = (Identity, u64, TickState, Vec<u8>);

fn bitset(cells: &[u32], len: usize) -> Vec<u8> {
    let mut b = vec![0u8; len.div_ceil(8)];
    for &c in cells {
        b[c as usize / 8] |= 1 << (c % 8);
    }
    b
}

fn from_bitset(b: &[u8]) -> Vec<u32> {
    let mut out = Vec::new();
    for (i, byte) in b.iter().enumerate() {
        for k in 0..8 {
            if byte & (1 << k) != 0 {
                out.push((i * 8 + k) as u32);
            }
        }
    }
    out
}

/// Reads the resume point at `path` without modifying it, for the run `run` whose map
/// has `cells` cells. `None`: there is none (a fresh start).
pub fn load(path: &Path, run: &Identity, cells: usize) -> Result<Option<Loaded>, ResumeError> {
    let jpath = journal_path(path);
    if !path.exists() {
        if jpath.exists() {
            return Err(ResumeError::Orphan {
                path: path.to_path_buf(),
                journal: jpath,
            });
        }
        return Ok(None);
    }
    let damaged = |reason: String| ResumeError::Damaged {
        path: path.to_path_buf(),
        reason,
    };
    let bytes = std::fs::read(path).map_err(|source| ResumeError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let c = journal::parse(path, SNAPSHOT, &bytes).map_err(|e| damaged(e.to_string()))?;
    if let Some(d) = &c.dropped {
        return Err(damaged(d.to_string()));
    }
    if c.records.len() != 1 {
        return Err(damaged(format!(
            "{} records, a snapshot has one",
            c.records.len()
        )));
    }
    let (identity, epoch, state, seen): SnapshotPayload = postcard::from_bytes(&c.records[0])
        .map_err(|e| damaged(format!("does not decode: {e}")))?;
    if let Some((field, found, expected)) = identity.differs(run) {
        return Err(ResumeError::Mismatch {
            path: path.to_path_buf(),
            field,
            found,
            expected,
        });
    }
    if seen.len() != cells.div_ceil(8) {
        return Err(damaged(format!(
            "a coverage of {} bytes, the map's is {}",
            seen.len(),
            cells.div_ceil(8)
        )));
    }
    let mut loaded = Loaded {
        epoch,
        snapshot: (state, from_bitset(&seen)),
        records: Vec::new(),
        dropped: None,
        stale_journal: false,
    };
    if !jpath.exists() {
        return Ok(Some(loaded));
    }
    let jerr = |reason: String| ResumeError::Journal {
        journal: jpath.clone(),
        reason,
    };
    let c = Journal::read(&jpath, TICK_JOURNAL).map_err(|e| jerr(e.to_string()))?;
    if c.base < epoch {
        loaded.stale_journal = true;
        return Ok(Some(loaded));
    }
    if c.base > epoch {
        return Err(jerr(format!(
            "follows snapshot epoch {}, but the snapshot is of epoch {epoch}",
            c.base
        )));
    }
    let first = loaded.snapshot.0.ticks + 1;
    for (next, (index, (payload, offset))) in
        (first..).zip(c.records.iter().zip(&c.offsets).enumerate())
    {
        let (s, new): (TickState, Vec<u32>) = postcard::from_bytes(payload).map_err(|e| {
            jerr(format!(
                "record {index} at offset {offset} does not decode: {e}"
            ))
        })?;
        if s.ticks != next {
            return Err(jerr(format!(
                "record {index} at offset {offset} is of tick {}, expected {next}",
                s.ticks
            )));
        }
        if let Some(&bad) = new.iter().find(|&&i| i as usize >= cells) {
            return Err(jerr(format!(
                "record {index} at offset {offset}: coverage cell {bad} outside the map's {cells}"
            )));
        }
        loaded.records.push((s, new));
    }
    loaded.dropped = c.dropped;
    Ok(Some(loaded))
}

/// The resume point of a running simulator.
#[derive(Debug)]
pub struct ResumePoint {
    path: PathBuf,
    identity: Identity,
    cells: usize,
    epoch: u64,
    journal: Journal,
    /// The tick of the snapshot.
    base_tick: u64,
    policy: CompactPolicy,
}

impl ResumePoint {
    /// Writes a snapshot of `state` (epoch `epoch + 1`) and starts an empty journal after
    /// it: the resume point of a fresh run (`epoch` 0) or of one just resumed.
    pub fn start(
        path: &Path,
        identity: Identity,
        cells: usize,
        epoch: u64,
        state: &TickState,
        seen: &[u32],
        policy: CompactPolicy,
    ) -> Result<Self, ResumeError> {
        let epoch = epoch + 1;
        write_snapshot(path, &identity, cells, epoch, state, seen)?;
        let jpath = journal_path(path);
        let journal =
            Journal::create(&jpath, TICK_JOURNAL, epoch).map_err(|e| ResumeError::Journal {
                journal: jpath,
                reason: e.to_string(),
            })?;
        Ok(Self {
            path: path.to_path_buf(),
            identity,
            cells,
            epoch,
            journal,
            base_tick: state.ticks,
            policy,
        })
    }

    /// Appends tick `state.ticks` (the next after the last) with the cells newly seen
    /// since the last record; written to the OS, not synced.
    pub fn append(&mut self, state: &TickState, new_cells: &[u32]) -> Result<(), ResumeError> {
        let payload = postcard::to_stdvec(&(state, new_cells)).expect("tick records encode");
        self.journal.append_unsynced(&payload)?;
        Ok(())
    }

    /// Makes every appended record durable.
    pub fn sync(&mut self) -> Result<(), ResumeError> {
        Ok(self.journal.sync()?)
    }

    /// Whether the policy asks for a new snapshot at tick `ticks`.
    pub fn due(&self, ticks: u64) -> bool {
        ticks.saturating_sub(self.base_tick) >= self.policy.every
            || self.journal.len_bytes() >= self.policy.bytes
    }

    /// A new snapshot of `state` and `seen`, then an empty journal after it (see the
    /// module docs).
    pub fn compact(&mut self, state: &TickState, seen: &[u32]) -> Result<(), ResumeError> {
        let next = Self::start(
            &self.path,
            self.identity.clone(),
            self.cells,
            self.epoch,
            state,
            seen,
            self.policy,
        )?;
        *self = next;
        Ok(())
    }

    /// The snapshot's epoch.
    pub fn epoch(&self) -> u64 {
        self.epoch
    }
    /// The journal.
    pub fn journal(&self) -> &Journal {
        &self.journal
    }
}

fn write_snapshot(
    path: &Path,
    identity: &Identity,
    cells: usize,
    epoch: u64,
    state: &TickState,
    seen: &[u32],
) -> Result<(), ResumeError> {
    let payload: SnapshotPayload = (identity.clone(), epoch, state.clone(), bitset(seen, cells));
    let bytes = postcard::to_stdvec(&payload).expect("snapshots encode");
    journal::write_atomic(path, &journal::image(SNAPSHOT, 0, &[&bytes])).map_err(|source| {
        ResumeError::Io {
            path: path.to_path_buf(),
            source,
        }
    })
}
