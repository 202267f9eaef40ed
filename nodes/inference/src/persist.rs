//! Persistence of the inference node whose cost per step does not grow with the map: a
//! **checkpoint** (the whole node, [`InferenceNode::save_checkpoint`]) now and then, and
//! between checkpoints a **journal** of every change of the model ([`Entry`]: each
//! step's inputs, goals set and cleared), appended and fsynced before the step's goal
//! and belief are published.
//!
//! # Files
//!
//! - `<checkpoint>`: the checkpoint (format 2: it holds the lsn of the last entry it
//!   contains).
//! - `<checkpoint>.journal` ([`journal_path`]): an [`aifnav_runtime::journal`] file
//!   (magic `AIFNAVJ\0`, version 2: 1 had no heading offset) whose header `base` is the lsn of the checkpoint it
//!   was started after; each record's payload is the postcard encoding of
//!   `(lsn: u64, entry: Entry)`.
//!
//! # Compaction
//!
//! Every `snapshot_every` entries, or when the journal exceeds `snapshot_bytes`
//! ([`Persistence::compact_if_due`], called after the step's goal is published), in a
//! child process: the node's loop records its entries and forks
//! ([`aifnav_runtime::forked`]). The child sees the node as it was at the fork
//! (copy-on-write: the kernel copies only the pages the node changes while the child
//! runs), encodes it, checks that it would restore (it decodes it and makes every check a
//! load makes, without building the model: [`InferenceNode::check_checkpoint_bytes`]),
//! and writes it atomically (temporary file, fsync, rename, fsync of the folder) while
//! the node goes on journaling. So the node keeps no copy of its model between
//! compactions, and what the encoding and the check allocate is the child's, given back
//! when it exits. The next call after the child is done restarts the journal after the
//! checkpoint's lsn with the entries journaled meanwhile, atomically
//! ([`Persistence::finish_background`]). A crash before the rename leaves the old
//! checkpoint and the whole journal; a crash between the rename and the restart leaves
//! the new checkpoint and the old journal, whose entries the checkpoint already holds are
//! skipped by lsn. A node killed while its child writes takes the child with it (the
//! child dies with its parent; the temporary file it leaves is replaced by the next
//! write). At shutdown ([`Persistence::compact`]) the checkpoint is written in the node's
//! own process, after waiting for a child still writing.
//!
//! Either way the node continues exactly as a node recovered from that checkpoint
//! would: the checkpoint holds the model's state bit for bit, its transition sums
//! included (snapshot format 5).
//!
//! # Recovery ([`Persistence::open`])
//!
//! The checkpoint is loaded (a damaged one is refused: nothing is loaded), the journal
//! opened (a torn or corrupt tail is cut off and reported with the file and offset), and
//! every entry after the checkpoint's lsn is replayed through [`InferenceNode::apply`]:
//! the model is deterministic given its seed and inputs (the planner's random numbers
//! are seeded from the seed and the step count), so the replay rebuilds the model that
//! published the last goal. A journal that does not continue its checkpoint (an lsn
//! gap) is refused.
//!
//! # One recovery point with perception
//!
//! The entries are synced before the goal of their step is published, so every published
//! goal and belief is in the recovered model (a crash between the sync and the publish
//! recovers one step whose goal nobody saw; the simulator re-captures for the restarted
//! node). The observation ids the model holds all came in observations that perception
//! published **after** syncing the views they name to its own journal
//! (`aifnav_perception::store`), so every id of the recovered model is a view of the
//! recovered perception. Perception may hold more views than the model has seen (views
//! whose observations were lost with a crash); the model takes an id it has not seen
//! before as a new observation whether it is above or below the ids it knows
//! (`ObservationModel::ensure_obs`).

use std::path::{Path, PathBuf};

use aifnav_runtime::journal::{
    self, DroppedTail, Journal, JournalAppendError, JournalOpenError, Kind,
};

pub use crate::adapter::journal_path;
use crate::adapter::{Entry, InferenceNode, NodeError, ReplayError};

/// Magic and version of the step journal.
pub const STEP_JOURNAL: Kind = Kind {
    magic: *b"AIFNAVJ\0",
    version: 2,
};

pub use aifnav_runtime::journal::CompactPolicy;

/// The name (`comm`) of the compaction's child process, as `ps` and `top` show it.
pub const COMPACTION_PROCESS: &str = "aifnav-compact";

/// Inference's compaction: a checkpoint every 1,000 steps or 16 MiB of step journal.
pub const DEFAULT_COMPACTION: CompactPolicy = CompactPolicy {
    every: 1000,
    bytes: 16 << 20,
};

/// What recovery found.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Recovery {
    /// A checkpoint was loaded (otherwise the node is new).
    pub checkpoint: bool,
    /// The checkpoint's lsn.
    pub checkpoint_lsn: u64,
    /// Entries replayed from the journal.
    pub replayed: u64,
    /// Entries skipped (already in the checkpoint).
    pub skipped: u64,
    /// The damaged end of the journal that was not loaded.
    pub dropped: Option<DroppedTail>,
}

/// Why the node's persistent state cannot be loaded (the node must not start on it).
#[derive(Debug, thiserror::Error)]
pub enum RecoverError {
    /// The checkpoint is unreadable or invalid.
    #[error("{0}")]
    Checkpoint(#[from] NodeError),
    /// The journal cannot be opened (or is not a step journal of this version).
    #[error("step journal: {0}")]
    Journal(#[from] JournalOpenError),
    /// A journal exists but no checkpoint: the journal cannot be replayed on anything.
    #[error(
        "step journal {} exists but its checkpoint {} does not: refusing to guess the model it follows",
        journal.display(),
        checkpoint.display()
    )]
    Orphan {
        /// The journal.
        journal: PathBuf,
        /// The missing checkpoint.
        checkpoint: PathBuf,
    },
    /// The journal starts after the checkpoint: entries are missing.
    #[error(
        "step journal {} follows lsn {base}, but checkpoint {} holds lsn {held}: entries {} to {base} are missing",
        journal.display(),
        checkpoint.display(),
        held + 1
    )]
    Gap {
        /// The journal.
        journal: PathBuf,
        /// The checkpoint.
        checkpoint: PathBuf,
        /// The journal's base.
        base: u64,
        /// The checkpoint's lsn.
        held: u64,
    },
    /// A record passed its checksum but does not decode.
    #[error("step journal {}: record {index} at offset {offset}: {source}", path.display())]
    Decode {
        /// The journal.
        path: PathBuf,
        /// The record's index.
        index: usize,
        /// The record's offset.
        offset: u64,
        /// What is wrong.
        #[source]
        source: postcard::Error,
    },
    /// An entry does not replay.
    #[error("step journal {}: record {index} at offset {offset}: {source}", path.display())]
    Replay {
        /// The journal.
        path: PathBuf,
        /// The record's index.
        index: usize,
        /// The record's offset.
        offset: u64,
        /// Why.
        source: ReplayError,
    },
}

/// Why journaling or compacting failed (what depends on it must not be published).
#[derive(Debug, thiserror::Error)]
pub enum PersistError {
    /// Appending or syncing an entry failed.
    #[error("step journal: {0}")]
    Append(#[from] JournalAppendError),
    /// Writing the checkpoint failed.
    #[error("{0}")]
    Checkpoint(#[from] NodeError),
    /// Starting the new journal failed.
    #[error("step journal: {0}")]
    Journal(#[from] JournalOpenError),
    /// The compaction's child process could not be started or waited for, or failed
    /// (the old checkpoint and the whole journal are kept).
    #[error("compaction of {}: {source}", path.display())]
    Compaction {
        /// The checkpoint.
        path: PathBuf,
        /// Why.
        source: aifnav_runtime::forked::ForkedError,
    },
    /// The checkpoint just written does not restore (a bug: the old state is kept).
    #[error("checkpoint {} does not restore: {source}", path.display())]
    Restore {
        /// The checkpoint.
        path: PathBuf,
        /// Why.
        source: NodeError,
    },
}

/// The journal record payload of entry `lsn`: postcard of `(lsn, entry)`.
pub fn encode_entry(lsn: u64, entry: &Entry) -> Vec<u8> {
    postcard::to_stdvec(&(lsn, entry)).expect("journal entries always encode")
}

/// Loads the node from `checkpoint` and its journal without modifying either (for
/// inspection and tests, also while a node writes them). `None` if there is no
/// checkpoint.
pub fn read(checkpoint: &Path) -> Result<Option<(InferenceNode, Recovery)>, RecoverError> {
    if !checkpoint.exists() {
        return Ok(None);
    }
    let mut node = InferenceNode::load_checkpoint(checkpoint)?;
    let jpath = journal_path(checkpoint);
    let mut rec = Recovery {
        checkpoint: true,
        checkpoint_lsn: node.lsn(),
        ..Recovery::default()
    };
    if jpath.exists() {
        let contents = Journal::read(&jpath, STEP_JOURNAL)?;
        replay(checkpoint, &jpath, &contents, &mut node, &mut rec)?;
    }
    Ok(Some((node, rec)))
}

fn replay(
    checkpoint: &Path,
    jpath: &Path,
    contents: &journal::Contents,
    node: &mut InferenceNode,
    rec: &mut Recovery,
) -> Result<(), RecoverError> {
    if contents.base > node.lsn() {
        return Err(RecoverError::Gap {
            journal: jpath.to_path_buf(),
            checkpoint: checkpoint.to_path_buf(),
            base: contents.base,
            held: node.lsn(),
        });
    }
    for (index, (payload, &offset)) in contents.records.iter().zip(&contents.offsets).enumerate() {
        let (lsn, entry): (u64, Entry) =
            postcard::from_bytes(payload).map_err(|e| RecoverError::Decode {
                path: jpath.to_path_buf(),
                index,
                offset,
                source: e,
            })?;
        if lsn <= node.lsn() {
            rec.skipped += 1;
            continue;
        }
        node.apply(lsn, &entry)
            .map_err(|source| RecoverError::Replay {
                path: jpath.to_path_buf(),
                index,
                offset,
                source,
            })?;
        rec.replayed += 1;
    }
    rec.dropped = contents.dropped.clone();
    Ok(())
}

/// The checkpoint and journal of a running node.
#[derive(Debug)]
pub struct Persistence {
    checkpoint: PathBuf,
    journal: Journal,
    policy: CompactPolicy,
    compactions: u64,
    /// The compaction writing its checkpoint in a child process, if one is.
    background: Option<Background>,
}

/// A compaction whose checkpoint a child process encodes and writes.
#[derive(Debug)]
struct Background {
    /// The lsn of the last entry the checkpoint holds.
    lsn: u64,
    /// The records journaled since (the new journal's records once the checkpoint is
    /// durable).
    since: Vec<Vec<u8>>,
    /// The child: encodes the node as it was at the fork, checks that it restores,
    /// writes it atomically.
    child: aifnav_runtime::forked::Forked,
}

/// What a compaction in a child process cost ([`Persistence::finish_background`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BackgroundCompaction {
    /// The lsn of the last entry its checkpoint holds.
    pub lsn: u64,
    /// The child's time: encoding, the restore check and the atomic write.
    pub child: std::time::Duration,
    /// What the child allocated at its peak beyond the node's pages it shares (the
    /// encoding and the check's decoded copy), if `/proc` says.
    pub child_peak_growth: Option<u64>,
    /// Entries that followed it in the old journal and start the new one.
    pub carried: usize,
}

impl Persistence {
    /// Recovers the node from `checkpoint` and its journal, or starts `fresh()` (and
    /// writes its first checkpoint) if there is no checkpoint. The node comes back with
    /// journaling on.
    pub fn open(
        checkpoint: &Path,
        policy: CompactPolicy,
        fresh: impl FnOnce() -> InferenceNode,
    ) -> Result<(Persistence, InferenceNode, Recovery), RecoverError> {
        let jpath = journal_path(checkpoint);
        let (mut node, mut rec) = if checkpoint.exists() {
            let node = InferenceNode::load_checkpoint(checkpoint)?;
            let rec = Recovery {
                checkpoint: true,
                checkpoint_lsn: node.lsn(),
                ..Recovery::default()
            };
            (node, rec)
        } else if jpath.exists() {
            return Err(RecoverError::Orphan {
                journal: jpath,
                checkpoint: checkpoint.to_path_buf(),
            });
        } else {
            // The journal always follows a checkpoint (it holds the parameters and seed
            // the entries are replayed with).
            let mut node = fresh();
            node.save_checkpoint(checkpoint)?;
            let node = InferenceNode::load_checkpoint(checkpoint)?;
            (node, Recovery::default())
        };
        let journal = if jpath.exists() {
            let (j, contents) = Journal::open(&jpath, STEP_JOURNAL)?;
            replay(checkpoint, &jpath, &contents, &mut node, &mut rec)?;
            j
        } else {
            Journal::create(&jpath, STEP_JOURNAL, node.lsn())?
        };
        node.set_journaling(true);
        let persist = Persistence {
            checkpoint: checkpoint.to_path_buf(),
            journal,
            policy,
            compactions: 0,
            background: None,
        };
        Ok((persist, node, rec))
    }

    /// Appends the node's new entries and syncs them: call before publishing what they
    /// produced.
    pub fn record(&mut self, node: &mut InferenceNode) -> Result<(), PersistError> {
        let entries = node.take_entries();
        if entries.is_empty() {
            return Ok(());
        }
        for (lsn, e) in &entries {
            let record = encode_entry(*lsn, e);
            self.journal.append_unsynced(&record)?;
            if let Some(b) = &mut self.background {
                b.since.push(record);
            }
        }
        self.journal.sync()?;
        Ok(())
    }

    /// Whether the policy asks for a compaction now.
    pub fn due(&self, node: &InferenceNode) -> bool {
        node.lsn().saturating_sub(self.journal.base()) >= self.policy.every
            || self.journal.len_bytes() >= self.policy.bytes
    }

    /// Call after publishing a step's goal (off the decision's path). Finishes a
    /// compaction whose child is done ([`Self::finish_background`]), then, if
    /// [`Self::due`] and none is running, starts one ([`Self::start_background`]).
    /// Returns whether one was started.
    pub fn compact_if_due(&mut self, node: &mut InferenceNode) -> Result<bool, PersistError> {
        if self.background.is_some() && !self.background_running()? {
            self.finish_background()?;
        }
        if self.background.is_some() || !self.due(node) {
            return Ok(false);
        }
        self.start_background(node)?;
        Ok(true)
    }

    /// Starts a compaction whose checkpoint a child process encodes, checks and writes
    /// while the node goes on: the node's entries are recorded, then the process forks
    /// ([`aifnav_runtime::forked`]): the child sees the node as it is now, copy-on-write,
    /// and the node's loop pays only the fork (the kernel copies the process's page
    /// tables; no copy of the model is kept between compactions). Until the child is done
    /// the journal keeps growing (and recovery uses the old checkpoint and this journal);
    /// once the checkpoint is written, [`Self::finish_background`] restarts the journal
    /// after it with the entries journaled meanwhile. A crash in between leaves the new
    /// checkpoint and the old journal, whose entries up to the checkpoint's lsn are
    /// skipped (see the module docs). Waits for a compaction still running first.
    pub fn start_background(&mut self, node: &mut InferenceNode) -> Result<(), PersistError> {
        if self.background.is_some() {
            self.finish_background()?;
        }
        self.record(node)?;
        let path = &self.checkpoint;
        let child = aifnav_runtime::forked::spawn(COMPACTION_PROCESS, || {
            write_checkpoint(path, &node.checkpoint_bytes()).map_err(|e| e.to_string())
        })
        .map_err(|source| PersistError::Compaction {
            path: path.clone(),
            source,
        })?;
        self.background = Some(Background {
            lsn: node.lsn(),
            since: Vec::new(),
            child,
        });
        Ok(())
    }

    /// Whether a compaction's child is still encoding or writing its checkpoint.
    pub fn background_running(&mut self) -> Result<bool, PersistError> {
        let Some(b) = &mut self.background else {
            return Ok(false);
        };
        b.child
            .is_running()
            .map_err(|source| PersistError::Compaction {
                path: self.checkpoint.clone(),
                source,
            })
    }

    /// Waits for the compaction's child, if one is running, then restarts the journal
    /// after its checkpoint with the entries journaled since (one atomic write). On an
    /// error the old checkpoint and the whole journal stay as they were.
    pub fn finish_background(&mut self) -> Result<Option<BackgroundCompaction>, PersistError> {
        let Some(b) = self.background.take() else {
            return Ok(None);
        };
        let done = b.child.wait().map_err(|source| PersistError::Compaction {
            path: self.checkpoint.clone(),
            source,
        })?;
        let records: Vec<&[u8]> = b.since.iter().map(Vec::as_slice).collect();
        self.journal = Journal::create_with(self.journal.path(), STEP_JOURNAL, b.lsn, &records)?;
        self.compactions += 1;
        Ok(Some(BackgroundCompaction {
            lsn: b.lsn,
            child: done.elapsed,
            child_peak_growth: done.peak_growth,
            carried: records.len(),
        }))
    }

    /// Writes the checkpoint and restarts the journal after it (see the module docs),
    /// in this process (at shutdown: after waiting for a compaction still running in a
    /// child). Record the node's entries first.
    pub fn compact(&mut self, node: &mut InferenceNode) -> Result<(), PersistError> {
        self.finish_background()?;
        self.record(node)?;
        write_checkpoint(&self.checkpoint, &node.checkpoint_bytes())?;
        self.journal = Journal::create(self.journal.path(), STEP_JOURNAL, node.lsn())?;
        self.compactions += 1;
        Ok(())
    }

    /// The journal.
    pub fn journal(&self) -> &Journal {
        &self.journal
    }
    /// Compactions done by this process.
    pub fn compactions(&self) -> u64 {
        self.compactions
    }
}

/// Writes checkpoint `bytes` to `path` atomically, once they are known to restore (a
/// checkpoint that does not restore is never written).
fn write_checkpoint(path: &Path, bytes: &[u8]) -> Result<(), PersistError> {
    InferenceNode::check_checkpoint_bytes(path, bytes).map_err(|source| PersistError::Restore {
        path: path.to_path_buf(),
        source,
    })?;
    journal::write_atomic(path, bytes).map_err(|source| NodeError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(())
}

impl Drop for Persistence {
    /// Waits for a compaction still writing its checkpoint (the journal is left as it
    /// is: with the old checkpoint or the new one, it recovers the same node).
    fn drop(&mut self) {
        if let Some(b) = self.background.take() {
            let _ = b.child.wait();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aifnav_config::RobotProfile;
    use aifnav_messages::{MotionOutcome as Out, MotionResult, Observation, StampChain};

    fn profile() -> RobotProfile {
        RobotProfile::builtin("turtlebot3_waffle").unwrap()
    }

    /// A robot in a small made-up world: it drives to every goal (reaching it), sees a
    /// view id that depends on where it is, and open space that depends on it too.
    struct World {
        x: f64,
        y: f64,
        n: usize,
        t: u64,
    }

    impl World {
        fn new(n: usize) -> Self {
            Self {
                x: 0.0,
                y: 0.0,
                n,
                t: 1,
            }
        }
        fn observation(&mut self) -> Observation {
            self.t += 1;
            let cell = ((self.x / 0.5).round() as i64, (self.y / 0.5).round() as i64);
            let id = (cell.0.rem_euclid(5) * 3 + cell.1.rem_euclid(3)) as u32;
            let free: Vec<f32> = (0..self.n)
                .map(|k| 0.6 + ((k as i64 + cell.0 * 3 + cell.1 * 7).rem_euclid(5)) as f32 * 0.6)
                .collect();
            Observation::new(
                StampChain::ingest(self.t, 1_000),
                id,
                false,
                0.9,
                &free,
                (self.x, self.y, 0.0),
                3.5,
            )
            .unwrap()
        }
        /// One step of `node`: observe, decide, drive to the goal and report.
        fn step(&mut self, node: &mut InferenceNode) -> aifnav_messages::Goal {
            let (goal, _) = node.on_observation(&self.observation(), 3_000).unwrap();
            let d = ((goal.x - self.x).powi(2) + (goal.y - self.y).powi(2)).sqrt();
            self.x = goal.x;
            self.y = goal.y;
            node.on_motion_result(&MotionResult::for_goal(
                &goal,
                Out::Reached,
                (goal.x, goal.y, 0.0),
                d,
                4_000,
            ))
            .unwrap();
            goal
        }
    }

    fn policy(every: u64) -> CompactPolicy {
        CompactPolicy {
            every,
            bytes: u64::MAX,
        }
    }

    fn open(ckpt: &Path, every: u64) -> (Persistence, InferenceNode, Recovery) {
        let p = profile();
        Persistence::open(ckpt, policy(every), || InferenceNode::new(&p, 5).unwrap()).unwrap()
    }

    /// Runs `steps` journaled steps (a goal set at step 7, cleared at step 15), compacting
    /// by `every`; returns the node's checkpoint bytes after each step (index = steps
    /// done) and the goals published.
    fn run(
        ckpt: &Path,
        every: u64,
        steps: usize,
    ) -> (InferenceNode, Vec<Vec<u8>>, Vec<aifnav_messages::Goal>) {
        let (mut persist, mut node, rec) = open(ckpt, every);
        assert!(!rec.checkpoint);
        let mut world = World::new(node.model().params().n_headings as usize);
        let mut states = vec![node.checkpoint_bytes()];
        let mut goals = Vec::new();
        for i in 0..steps {
            if i == 7 {
                node.set_goal(crate::Goal::pose(1.0, 1.0, 0.5)).unwrap();
            }
            if i == 15 {
                node.clear_goal();
            }
            goals.push(world.step(&mut node));
            persist.record(&mut node).unwrap();
            persist.compact_if_due(&mut node).unwrap();
            states.push(node.checkpoint_bytes());
        }
        (node, states, goals)
    }

    /// A checkpoint round trip changes nothing the model goes on with: the same run with
    /// a compaction after every step, after every fourth, and never, publishes the same
    /// goals and ends in the same state (what lets a compaction run beside the live node).
    #[test]
    fn compactions_do_not_change_the_run() {
        let dir = tempfile::tempdir().unwrap();
        let runs: Vec<_> = [1, 4, 1000]
            .into_iter()
            .map(|every| run(&dir.path().join(format!("c{every}.ckpt")), every, 40))
            .collect();
        for (node, states, goals) in &runs[1..] {
            assert_eq!(goals, &runs[0].2);
            assert_eq!(states, &runs[0].1);
            assert_eq!(node.lsn(), runs[0].0.lsn());
        }
    }

    /// Recovery (checkpoint + replay of the journal) is the live node bit for bit, at
    /// every step and with compactions in between; and the recovered node goes on
    /// exactly as the live one.
    #[test]
    fn recovery_is_the_live_node_at_every_step() {
        let dir = tempfile::tempdir().unwrap();
        for every in [1, 4, 1000] {
            for stop in [1, 2, 9, 16, 23] {
                let ckpt = dir.path().join(format!("m{every}_{stop}.ckpt"));
                let (mut live, states, _) = run(&ckpt, every, stop);
                // "Crash": nothing more is written. Read-only first, then as a node.
                let (ro, rec) = read(&ckpt).unwrap().unwrap();
                assert_eq!(
                    ro.checkpoint_bytes(),
                    states[stop],
                    "every {every} stop {stop}"
                );
                assert_eq!(rec.dropped, None);
                let (_p, mut back, rec) = open(&ckpt, every);
                assert!(rec.checkpoint);
                assert_eq!(rec.checkpoint_lsn + rec.replayed, back.lsn());
                if every == 1000 {
                    assert_eq!(rec.checkpoint_lsn, 0);
                    assert!(rec.replayed as usize >= stop);
                }
                assert_eq!(
                    back.checkpoint_bytes(),
                    states[stop],
                    "every {every} stop {stop}"
                );
                assert_eq!(back.goal_seq(), stop as u64);
                // The same next decision.
                let mut w = World::new(live.model().params().n_headings as usize);
                w.x = 0.3;
                let o = w.observation();
                let a = live.on_observation(&o, 3_000).unwrap();
                let b = back.on_observation(&o, 3_000).unwrap();
                assert_eq!(a.0, b.0);
                assert_eq!(a.1.state_count, b.1.state_count);
            }
        }
    }

    /// A crash inside the append of the last step, at every byte offset of its record:
    /// that step is dropped with a message naming the journal and the offset, and the
    /// node recovers as it was one step earlier.
    #[test]
    fn a_torn_last_step_is_dropped_at_every_offset() {
        let dir = tempfile::tempdir().unwrap();
        let ckpt = dir.path().join("model.ckpt");
        let (_live, states, _) = run(&ckpt, 1000, 12);
        let jpath = journal_path(&ckpt);
        let full = std::fs::read(&jpath).unwrap();
        let c = Journal::read(&jpath, STEP_JOURNAL).unwrap();
        let last = *c.offsets.last().unwrap();
        let ckpt_bytes = std::fs::read(&ckpt).unwrap();
        for cut in last + 1..full.len() as u64 {
            let d = dir.path().join(format!("cut{cut}"));
            std::fs::create_dir(&d).unwrap();
            let ck = d.join("model.ckpt");
            std::fs::write(&ck, &ckpt_bytes).unwrap();
            std::fs::write(journal_path(&ck), &full[..cut as usize]).unwrap();
            let (_p, back, rec) = open(&ck, 1000);
            let dropped = rec.dropped.expect("torn tail reported");
            assert_eq!(dropped.offset, last);
            let msg = dropped.to_string();
            assert!(
                msg.contains("model.ckpt.journal") && msg.contains(&format!("offset {last}")),
                "{msg}"
            );
            assert_eq!(back.checkpoint_bytes(), states[11], "cut at {cut}");
        }
    }

    #[test]
    fn a_corrupt_step_and_everything_after_it_is_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let ckpt = dir.path().join("model.ckpt");
        let (_live, states, _) = run(&ckpt, 1000, 10);
        let jpath = journal_path(&ckpt);
        let c = Journal::read(&jpath, STEP_JOURNAL).unwrap();
        let mut bytes = std::fs::read(&jpath).unwrap();
        // Record 6 holds the 6th step (no goal entries before step 7).
        bytes[c.offsets[6] as usize + 12] ^= 0x40;
        std::fs::write(&jpath, &bytes).unwrap();
        let (_p, back, rec) = open(&ckpt, 1000);
        assert_eq!(rec.dropped.unwrap().offset, c.offsets[6]);
        assert_eq!(back.checkpoint_bytes(), states[6]);
    }

    fn refused<T>(r: Result<T, RecoverError>) -> RecoverError {
        match r {
            Ok(_) => panic!("recovery should have been refused"),
            Err(e) => e,
        }
    }

    #[test]
    fn a_journal_that_does_not_follow_its_checkpoint_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = profile();
        let fresh = || InferenceNode::new(&p, 5).unwrap();
        // Another version.
        let ckpt = dir.path().join("v.ckpt");
        run(&ckpt, 1000, 3);
        Journal::create(
            &journal_path(&ckpt),
            Kind {
                version: 9,
                ..STEP_JOURNAL
            },
            0,
        )
        .unwrap();
        let e = refused(Persistence::open(&ckpt, policy(1000), fresh));
        assert!(
            matches!(
                e,
                RecoverError::Journal(JournalOpenError::UnsupportedVersion { found: 9, .. })
            ),
            "{e}"
        );
        // A journal starting after the checkpoint: entries are missing.
        let ckpt = dir.path().join("gap.ckpt");
        let (_n, _, _) = run(&ckpt, 1000, 3);
        Journal::create(&journal_path(&ckpt), STEP_JOURNAL, 7).unwrap();
        let e = refused(Persistence::open(&ckpt, policy(1000), fresh));
        assert!(
            matches!(
                e,
                RecoverError::Gap {
                    base: 7,
                    held: 0,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("gap.ckpt.journal"), "{e}");
        // A journal without its checkpoint.
        let ckpt = dir.path().join("orphan.ckpt");
        run(&ckpt, 1000, 3);
        std::fs::remove_file(&ckpt).unwrap();
        let e = refused(Persistence::open(&ckpt, policy(1000), fresh));
        assert!(matches!(e, RecoverError::Orphan { .. }), "{e}");
        // A damaged checkpoint is refused, not loaded.
        let ckpt = dir.path().join("bad.ckpt");
        run(&ckpt, 2, 5);
        let mut b = std::fs::read(&ckpt).unwrap();
        b[20] ^= 1;
        std::fs::write(&ckpt, &b).unwrap();
        let e = refused(Persistence::open(&ckpt, policy(1000), fresh));
        assert!(
            e.to_string().contains("bad.ckpt") && e.to_string().contains("CRC"),
            "{e}"
        );
    }

    /// A crash after the checkpoint of a compaction was written but before the journal
    /// was restarted: the old journal's entries are all in the checkpoint and skipped.
    #[test]
    fn a_crash_inside_a_compaction_loses_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let ckpt = dir.path().join("model.ckpt");
        let (mut live, states, _) = run(&ckpt, 1000, 9);
        let old_journal = std::fs::read(journal_path(&ckpt)).unwrap();
        let mut persist = open(&ckpt, 1000).0;
        persist.compact(&mut live).unwrap();
        std::fs::write(journal_path(&ckpt), &old_journal).unwrap();
        let (_p, back, rec) = open(&ckpt, 1000);
        assert_eq!(rec.replayed, 0);
        assert!(rec.skipped >= 9);
        assert_eq!(back.checkpoint_bytes(), states[9]);
    }

    /// A compaction beside the node: the node's recovery (checkpoint + journal) is the
    /// live node bit for bit while the child writes, once the checkpoint is written
    /// but the journal not yet restarted, and after; the journal restarts after the
    /// checkpoint with the entries journaled meanwhile, and the next decision is the same.
    #[test]
    fn a_compaction_beside_the_node_loses_nothing_at_any_moment() {
        let dir = tempfile::tempdir().unwrap();
        let p = profile();
        for finish_after in [0usize, 1, 3] {
            let ckpt = dir.path().join(format!("bg{finish_after}.ckpt"));
            let (mut persist, mut node, _) = open(&ckpt, 1000);
            let mut world = World::new(p.model.n_headings as usize);
            for _ in 0..6 {
                world.step(&mut node);
                persist.record(&mut node).unwrap();
            }
            persist.start_background(&mut node).unwrap();
            let at = node.lsn();
            for _ in 0..finish_after {
                world.step(&mut node);
                persist.record(&mut node).unwrap();
            }
            // Whether or not the child is done, the files recover the live node.
            let (ro, _) = read(&ckpt).unwrap().unwrap();
            assert_eq!(ro.checkpoint_bytes(), node.checkpoint_bytes());
            while persist.background_running().unwrap() {
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            // Checkpoint written, journal not restarted: its first entries are skipped.
            let (ro, rec) = read(&ckpt).unwrap().unwrap();
            assert_eq!(rec.checkpoint_lsn, at);
            assert_eq!(rec.replayed as usize, finish_after);
            assert_eq!(ro.checkpoint_bytes(), node.checkpoint_bytes());
            let done = persist.finish_background().unwrap().unwrap();
            assert_eq!((done.lsn, done.carried), (at, finish_after));
            assert_eq!(persist.journal().base(), at);
            assert_eq!(persist.journal().records() as usize, finish_after);
            assert_eq!(persist.compactions(), 1);
            assert_eq!(persist.finish_background().unwrap(), None);
            // Then appends go on in the new journal.
            world.step(&mut node);
            persist.record(&mut node).unwrap();
            drop(persist);
            let (_p, mut back, rec) = open(&ckpt, 1000);
            assert_eq!((rec.checkpoint_lsn, rec.skipped), (at, 0));
            assert_eq!(rec.replayed as usize, finish_after + 1);
            assert_eq!(back.checkpoint_bytes(), node.checkpoint_bytes());
            let o = world.observation();
            assert_eq!(
                node.on_observation(&o, 3_000).unwrap().0,
                back.on_observation(&o, 3_000).unwrap().0
            );
        }
    }

    /// A restored snapshot is the live model bit for bit, its transition sums as the
    /// model kept them step by step (format 5): the node that goes on after a
    /// compaction is the node recovery would rebuild. Formats 6 (no last scan) and 5 (no
    /// seen floor either) still restore, and so does format 4 (each column with free
    /// slots after it, no sums): the same columns, the sums recomputed from the counts.
    #[test]
    fn a_restored_snapshot_is_the_model_and_formats_6_5_and_4_still_restore() {
        let mut p = profile();
        p.model.seen_floor.enabled = true;
        let mut node = InferenceNode::new(&p, 5).unwrap();
        let mut world = World::new(p.model.n_headings as usize);
        for _ in 0..60 {
            world.step(&mut node);
        }
        let live = node.model();
        let bits = |t: &crate::core::transition_model::ActionCounts| -> Vec<u64> {
            t.col_sums().iter().map(|v| v.to_bits()).collect()
        };
        let back = crate::Model::restore(&live.snapshot()).unwrap();
        assert_eq!(live.trans.len(), back.trans.len());
        for (a, b) in live.trans.iter().zip(&back.trans) {
            assert_eq!(bits(a), bits(b));
        }
        assert_eq!(live.snapshot(), back.snapshot());
        // The seen floor travels whole: its chunks, the odometry and every share.
        let grid = |m: &crate::Model| -> Vec<((i32, i32), Vec<u8>)> {
            m.seen.chunks().map(|(k, c)| (k, c.to_vec())).collect()
        };
        assert!(!grid(live).is_empty(), "the walk painted no floor");
        assert!(
            live.seen_gain.iter().any(|&g| g < 1.0),
            "no share was measured"
        );
        assert_eq!(grid(live), grid(&back));
        assert_eq!(live.seen_gain, back.seen_gain);
        assert_eq!(live.odom, back.odom);
        // And the last step's scan, which the next step's check compares with its own.
        assert!(live.last_scan.is_some());
        assert_eq!(live.last_scan, back.last_scan);

        // Format 6: the same model without the last scan.
        let v6 = crate::Model::restore(&live.snapshot_copy().encode_v6()).unwrap();
        assert_eq!(v6.last_scan, None);
        assert_eq!(v6.params(), live.params());
        assert_eq!(grid(&v6), grid(live));
        assert_eq!(v6.n_states(), live.n_states());
        for (a, b) in live.trans.iter().zip(&v6.trans) {
            assert_eq!(bits(a), bits(b));
        }

        // Format 5: the same model without the seen floor, whose parameters decode to
        // their defaults (off) and whose grid starts empty.
        let v5 = crate::Model::restore(&live.snapshot_copy().encode_v5()).unwrap();
        let defaults = aifnav_config::ModelParams {
            seen_floor: Default::default(),
            ..live.params().clone()
        };
        assert_eq!(v5.params(), &defaults);
        assert!(grid(&v5).is_empty());
        assert!(v5.seen_gain.iter().all(|&g| g == 1.0));
        assert_eq!(v5.n_states(), live.n_states());
        for (a, b) in live.trans.iter().zip(&v5.trans) {
            assert_eq!(bits(a), bits(b));
        }

        let old = crate::Model::restore(&live.snapshot_copy().encode_v4()).unwrap();
        for (a, b) in live.trans.iter().zip(&old.trans) {
            assert_eq!(
                postcard::to_stdvec(a).unwrap(),
                postcard::to_stdvec(b).unwrap()
            );
            for (x, y) in a.col_sums().iter().zip(b.col_sums()) {
                assert!((x - y).abs() <= 1e-12 * (1.0 + x.abs()), "{x} vs {y}");
            }
        }
        assert_eq!(old.n_states(), live.n_states());
    }

    /// A recovered perception may know views the model never saw: an id the model has
    /// not seen, above or below those it knows, is a new observation.
    #[test]
    fn observation_ids_the_model_has_not_seen_are_taken_in_either_order() {
        let p = profile();
        let mut node = InferenceNode::new(&p, 5).unwrap();
        let mut w = World::new(p.model.n_headings as usize);
        for _ in 0..5 {
            w.step(&mut node);
        }
        let known = node.model().n_observations();
        for id in [known + 6, known + 2] {
            let mut o = w.observation();
            o.observation_id = id;
            node.on_observation(&o, 3_000).unwrap();
            assert_eq!(node.model().n_observations(), known + 7);
        }
        assert!(
            (0..node.model().n_states() as u32)
                .any(|s| node.model().state_observation(s) == Some(known + 2))
        );
    }
}
