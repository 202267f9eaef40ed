//! Snapshot and restore of the whole model, in a versioned, checksummed binary format:
//!
//! ```text
//! magic  b"AIFNAVM\0"   8 bytes
//! format version        u32 little-endian (currently 7; 6, 5 and 4 are still read)
//! payload length        u64 little-endian
//! CRC-32 of payload     u32 little-endian
//! payload               postcard-encoded model state, then (formats 5 to 7) each
//!                       heading's transition column sums, then (formats 6 and 7) the
//!                       seen floor, then (format 7) the last step's scan
//! ```
//!
//! Format 7 adds the last step's scan (its free distances, the heading offset they were
//! computed with, the lidar's range), which the next step's scan-to-scan check compares
//! with its own (`core/consistency.rs`), whether the current lost episode began with
//! a scan the odometry cannot explain, and the heading its latest view match measured. A format 6 snapshot restores without them: the
//! first step after the restore checks nothing, as a model's first step does.
//!
//! Format 6 adds the seen floor (`core/seen.rs`): the grid's chunks, the integrated raw
//! odometry it is painted in, and every state's seen-floor share; and its parameters
//! (`model.seen_floor`, the last field of the model's parameters). A format 5 or 4 snapshot
//! restores with those parameters at their defaults and an empty seen floor, every share
//! 1: the grid fills again as the robot looks round.
//!
//! Format 5 encodes each heading's transition counts without their layout (each column's
//! entries in column order: two models with the same counts encode alike, whatever free
//! slots they keep) and stores the column sums the model kept step by step, so that a
//! restored model is the model bit for bit (format 4 kept the arrays with their free
//! slots and no sums: a restore recomputed them, and their last bits could differ); each
//! sum is checked against its column's counts. Format 3 had no heading offset.
//!
//! A snapshot of another version, a truncated or corrupt file, or one whose content is
//! inconsistent is refused with a [`SnapshotError`]; nothing is partially restored.

use aifnav_config::ModelParams;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::core::action::{Action, Headings};
use crate::core::belief::Belief;
use crate::core::consistency::LastScan;
use crate::core::error::SnapshotError;
use crate::core::model::{Goal, LostState, Model, ModelStats};
use crate::core::observation_model::{ObsColumn, ObservationModel};
use crate::core::seen::{CHUNK_CELLS, SeenFloor};
use crate::core::spatial::SpatialIndex;
use crate::core::transition_model::{ActionCounts, CountsV4};

const MAGIC: &[u8; 8] = b"AIFNAVM\0";
/// The snapshot format this build writes (it also reads [`SNAPSHOT_VERSION_NO_LAST_SCAN`],
/// [`SNAPSHOT_VERSION_NO_SEEN_FLOOR`] and [`SNAPSHOT_VERSION_SUMS_RECOMPUTED`]).
pub const SNAPSHOT_VERSION: u32 = 7;
/// The previous format, still read: no last scan.
pub const SNAPSHOT_VERSION_NO_LAST_SCAN: u32 = 6;
/// The format before it, still read: no seen floor either.
pub const SNAPSHOT_VERSION_NO_SEEN_FLOOR: u32 = 5;
/// The format before it, still read: no seen floor and no column sums (a restore
/// recomputes them).
pub const SNAPSHOT_VERSION_SUMS_RECOMPUTED: u32 = 4;
/// The fields of the model's parameters in formats 4 and 5 (all but `seen_floor`).
const PARAMS_FIELDS_V5: usize = 33;
const HEADER: usize = 8 + 4 + 8 + 4;
/// Each heading's transition column sums, as format 5 stores them.
type ColumnSums = Vec<Vec<f64>>;

/// What a snapshot holds, copied out of the model (its encoding is
/// [`SnapshotV2::encode`]): the model's state without what a restore rebuilds (the
/// spatial index, the inverted observation index, the planner's successor records). The
/// transition column sums travel in `trans` (encoded beside the struct).
#[derive(Debug, Serialize, Deserialize)]
pub(crate) struct SnapshotV2<T = ActionCounts, P = ModelParams> {
    params: P,
    seed: u64,
    poses: Vec<[f64; 2]>,
    visited: Vec<bool>,
    obs_cols: Vec<ObsColumn>,
    n_obs: u32,
    trans: Vec<T>,
    belief: Belief,
    pose: [f64; 2],
    pose_var: f64,
    heading_offset: f64,
    last_action: Option<Action>,
    lost: Option<LostState>,
    goal: Option<Goal>,
    goal_reached: bool,
    stats: ModelStats,
    /// The seen floor (format 6 encodes it after the column sums; `None` with the seen
    /// floor off, and for an older format's snapshot).
    #[serde(skip)]
    seen: Option<SeenSnapshot>,
    /// The last step's scan (format 7 encodes it after the seen floor; `None` before a
    /// model's first step, and for an older format's snapshot).
    #[serde(skip)]
    last_scan: Option<LastScan>,
    /// Whether the lost episode began with a scan the odometry cannot explain (format 7,
    /// beside the last scan; `false` for an older format's snapshot).
    #[serde(skip)]
    odometry_refuted: bool,
    /// While lost, the heading offset the latest view match measured (format 7).
    #[serde(skip)]
    lost_heading: Option<f64>,
}

/// What format 7 encodes after the seen floor: the last step's scan and whether the
/// odometry was refuted.
#[derive(Debug, Serialize, Deserialize)]
struct StepMemory {
    last_scan: Option<LastScan>,
    odometry_refuted: bool,
    lost_heading: Option<f64>,
}

/// The seen floor as format 6 stores it.
#[derive(Debug, Serialize, Deserialize)]
pub(crate) struct SeenSnapshot {
    /// The integrated raw odometry, the grid's frame.
    odom: [f64; 2],
    /// Every state's seen-floor share.
    gains: Vec<f32>,
    /// The chunks' keys, in the order they were created.
    keys: Vec<(i32, i32)>,
    /// Their cells, chunk after chunk.
    cells: Vec<u8>,
}

/// The model's parameters as formats 4 and 5 encoded them: every field but the last,
/// `seen_floor`, which decodes to its default.
struct LegacyParams(ModelParams);

impl<'de> Deserialize<'de> for LegacyParams {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Fields;
        impl<'de> serde::de::Visitor<'de> for Fields {
            type Value = ModelParams;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(
                    f,
                    "the {PARAMS_FIELDS_V5} fields of format 5's model parameters"
                )
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                seq: A,
            ) -> Result<ModelParams, A::Error> {
                // The fields in order; the parameters' container default fills the ones
                // after them.
                ModelParams::deserialize(serde::de::value::SeqAccessDeserializer::new(seq))
            }
        }
        d.deserialize_tuple(PARAMS_FIELDS_V5, Fields)
            .map(LegacyParams)
    }
}

impl<T, P> SnapshotV2<T, P> {
    /// The same snapshot with each heading's counts converted by `f` and the parameters
    /// by `g`.
    fn convert<U, Q, E>(
        self,
        f: impl FnMut(T) -> Result<U, E>,
        g: impl FnOnce(P) -> Q,
    ) -> Result<SnapshotV2<U, Q>, E> {
        Ok(SnapshotV2 {
            trans: self.trans.into_iter().map(f).collect::<Result<_, E>>()?,
            params: g(self.params),
            seed: self.seed,
            poses: self.poses,
            visited: self.visited,
            obs_cols: self.obs_cols,
            n_obs: self.n_obs,
            belief: self.belief,
            pose: self.pose,
            pose_var: self.pose_var,
            heading_offset: self.heading_offset,
            last_action: self.last_action,
            lost: self.lost,
            goal: self.goal,
            goal_reached: self.goal_reached,
            stats: self.stats,
            seen: self.seen,
            last_scan: self.last_scan,
            odometry_refuted: self.odometry_refuted,
            lost_heading: self.lost_heading,
        })
    }
}

impl SnapshotV2 {
    /// The snapshot's bytes (see the module docs for the format).
    pub(crate) fn encode(&self) -> Vec<u8> {
        let mut out = Vec::new();
        self.encode_into(&mut out);
        out
    }

    /// Appends the snapshot's bytes to `out`: the header, then the payload encoded in
    /// place, into room reserved for its exact size (no second buffer, and none twice the
    /// size by doubling: a compaction's thread holds the copy and one encoding).
    pub(crate) fn encode_into(&self, out: &mut Vec<u8>) {
        let sums: Vec<&[f64]> = self.trans.iter().map(ActionCounts::col_sums).collect();
        let memory = StepMemory {
            last_scan: self.last_scan.clone(),
            odometry_refuted: self.odometry_refuted,
            lost_heading: self.lost_heading,
        };
        let value = (self, sums, &self.seen, &memory);
        let size =
            postcard::experimental::serialized_size(&value).expect("model state always encodes");
        out.reserve_exact(HEADER + size);
        let at = out.len();
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&SNAPSHOT_VERSION.to_le_bytes());
        out.extend_from_slice(&[0; 12]);
        let mut bytes =
            postcard::to_extend(&value, std::mem::take(out)).expect("model state always encodes");
        let payload = at + HEADER;
        let (len, crc) = (
            (bytes.len() - payload) as u64,
            crc32fast::hash(&bytes[payload..]),
        );
        bytes[at + 12..at + 20].copy_from_slice(&len.to_le_bytes());
        bytes[at + 20..at + 24].copy_from_slice(&crc.to_le_bytes());
        *out = bytes;
    }

    /// The snapshot as format 4 wrote it (the arrays with one free slot after each
    /// column, no sums), to test that such files still restore.
    #[cfg(test)]
    pub(crate) fn encode_v4(self) -> Vec<u8> {
        let params = self.params.clone();
        let v4 = self
            .convert(|t| Ok::<_, ()>(CountsV4::of(&t, 1)), |p| p)
            .unwrap();
        framed(
            SNAPSHOT_VERSION_SUMS_RECOMPUTED,
            &without_seen_params(postcard::to_stdvec(&v4).unwrap(), &params),
        )
    }

    /// The snapshot as format 6 wrote it (format 7 without the last scan), to test that
    /// such files still restore.
    #[cfg(test)]
    pub(crate) fn encode_v6(&self) -> Vec<u8> {
        let sums: Vec<&[f64]> = self.trans.iter().map(ActionCounts::col_sums).collect();
        framed(
            SNAPSHOT_VERSION_NO_LAST_SCAN,
            &postcard::to_stdvec(&(self, sums, &self.seen)).unwrap(),
        )
    }

    /// The snapshot as format 5 wrote it (format 6 without the seen floor and its
    /// parameters), to test that such files still restore.
    #[cfg(test)]
    pub(crate) fn encode_v5(&self) -> Vec<u8> {
        let sums: Vec<&[f64]> = self.trans.iter().map(ActionCounts::col_sums).collect();
        framed(
            SNAPSHOT_VERSION_NO_SEEN_FLOOR,
            &without_seen_params(postcard::to_stdvec(&(self, sums)).unwrap(), &self.params),
        )
    }
}

/// A payload that starts with `params` as formats 6 and 7 encode them, with the encoding of
/// their last field (`seen_floor`) cut out: the parameters as formats 4 and 5 encoded them.
#[cfg(test)]
fn without_seen_params(mut payload: Vec<u8>, params: &ModelParams) -> Vec<u8> {
    let end = postcard::to_stdvec(params).unwrap().len();
    let seen = postcard::to_stdvec(&params.seen_floor).unwrap().len();
    payload.drain(end - seen..end);
    payload
}

/// The header (see the module docs) and `payload`.
#[cfg(test)]
fn framed(version: u32, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER + payload.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

impl SnapshotV2 {}

impl Model {
    /// The whole model as bytes (see the module docs for the format).
    pub fn snapshot(&self) -> Vec<u8> {
        self.snapshot_copy().encode()
    }

    /// What [`Self::snapshot`] encodes, copied (to encode elsewhere).
    pub(crate) fn snapshot_copy(&self) -> SnapshotV2 {
        SnapshotV2 {
            params: self.params.clone(),
            seed: self.seed,
            poses: self.poses.iter().map(|p| [p.x, p.y]).collect(),
            visited: self.visited.clone(),
            obs_cols: self.obs.cols.clone(),
            n_obs: self.obs.n_obs(),
            trans: self.trans.clone(),
            belief: self.belief.clone(),
            pose: [self.pose.x, self.pose.y],
            pose_var: self.pose_var,
            heading_offset: self.heading_offset,
            last_action: self.last_action,
            lost: self.lost,
            goal: self.goal,
            goal_reached: self.goal_reached,
            stats: self.stats,
            seen: self.params.seen_floor.enabled.then(|| SeenSnapshot {
                odom: [self.odom.x, self.odom.y],
                gains: self.seen_gain.clone(),
                keys: self.seen.chunks().map(|(k, _)| k).collect(),
                cells: self
                    .seen
                    .chunks()
                    .flat_map(|(_, c)| c.iter().copied())
                    .collect(),
            }),
            last_scan: self.last_scan.clone(),
            odometry_refuted: self.odometry_refuted,
            lost_heading: self.lost_heading,
        }
    }

    /// Restores a model from [`Model::snapshot`] bytes.
    pub fn restore(bytes: &[u8]) -> Result<Model, SnapshotError> {
        let (snap, sums) = Self::decode(bytes)?;
        Self::build(Self::validated(snap, sums)?)
    }

    /// Whether [`Self::restore`] of `bytes` would give a model: the same decoding and
    /// every check, without building the model (its spatial index, observation index and
    /// the planner's successor records), so that a compaction can check what it is about
    /// to write for the memory of one decoded copy.
    pub fn check_snapshot(bytes: &[u8]) -> Result<(), SnapshotError> {
        let (snap, sums) = Self::decode(bytes)?;
        Self::validated(snap, sums).map(drop)
    }

    /// The snapshot in `bytes` (header, checksum and payload checked) and, format 5,
    /// its column sums.
    fn decode(bytes: &[u8]) -> Result<(SnapshotV2, Option<ColumnSums>), SnapshotError> {
        if bytes.len() < 8 || &bytes[..8] != MAGIC {
            return Err(SnapshotError::BadMagic);
        }
        if bytes.len() < HEADER {
            return Err(SnapshotError::Truncated("header"));
        }
        let version = u32::from_le_bytes(bytes[8..12].try_into().unwrap());
        if ![
            SNAPSHOT_VERSION,
            SNAPSHOT_VERSION_NO_LAST_SCAN,
            SNAPSHOT_VERSION_NO_SEEN_FLOOR,
            SNAPSHOT_VERSION_SUMS_RECOMPUTED,
        ]
        .contains(&version)
        {
            return Err(SnapshotError::UnsupportedVersion {
                found: version,
                supported: SNAPSHOT_VERSION,
            });
        }
        let len = u64::from_le_bytes(bytes[12..20].try_into().unwrap());
        let stored = u32::from_le_bytes(bytes[20..24].try_into().unwrap());
        let payload = &bytes[HEADER..];
        if (payload.len() as u64) < len {
            return Err(SnapshotError::Truncated("payload"));
        }
        let payload = &payload[..len as usize];
        let computed = crc32fast::hash(payload);
        if computed != stored {
            return Err(SnapshotError::Checksum { stored, computed });
        }
        let legacy = |p: LegacyParams| p.0;
        let (snap, sums) = match version {
            SNAPSHOT_VERSION => {
                type V7 = (SnapshotV2, ColumnSums, Option<SeenSnapshot>, StepMemory);
                let (mut snap, sums, seen, memory): V7 =
                    postcard::from_bytes(payload).map_err(SnapshotError::Decode)?;
                snap.seen = seen;
                snap.last_scan = memory.last_scan;
                snap.odometry_refuted = memory.odometry_refuted;
                snap.lost_heading = memory.lost_heading;
                (snap, Some(sums))
            }
            SNAPSHOT_VERSION_NO_LAST_SCAN => {
                let (mut snap, sums, seen): (SnapshotV2, ColumnSums, Option<SeenSnapshot>) =
                    postcard::from_bytes(payload).map_err(SnapshotError::Decode)?;
                snap.seen = seen;
                (snap, Some(sums))
            }
            SNAPSHOT_VERSION_NO_SEEN_FLOOR => {
                let (snap, sums): (SnapshotV2<ActionCounts, LegacyParams>, ColumnSums) =
                    postcard::from_bytes(payload).map_err(SnapshotError::Decode)?;
                let snap = snap
                    .convert(Ok::<_, std::convert::Infallible>, legacy)
                    .unwrap_or_else(|e| match e {});
                (snap, Some(sums))
            }
            _ => {
                let snap: SnapshotV2<CountsV4, LegacyParams> =
                    postcard::from_bytes(payload).map_err(SnapshotError::Decode)?;
                let snap = snap
                    .convert(ActionCounts::try_from, legacy)
                    .map_err(|e| SnapshotError::Inconsistent(format!("transitions: {e}")))?;
                (snap, None)
            }
        };
        Ok((snap, sums))
    }

    /// A decoded snapshot, every field checked against the others, its transition
    /// columns given their sums; `sums`: the sums it stored (format 5), else they are
    /// recomputed. What passes builds a model ([`Self::build`]).
    fn validated(mut s: SnapshotV2, sums: Option<ColumnSums>) -> Result<SnapshotV2, SnapshotError> {
        let bad = |m: String| Err(SnapshotError::Inconsistent(m));
        s.params.validate()?;
        let n = s.poses.len();
        let nh = s.params.n_headings as usize;
        if s.n_obs > crate::core::model::MAX_OBSERVATION_ID + 1 {
            return bad(format!(
                "{} observation ids (at most {})",
                s.n_obs,
                crate::core::model::MAX_OBSERVATION_ID + 1
            ));
        }
        if s.visited.len() != n || s.obs_cols.len() != n {
            return bad(format!(
                "{} poses, {} visited flags, {} observation columns",
                n,
                s.visited.len(),
                s.obs_cols.len()
            ));
        }
        if s.trans.len() != nh {
            return bad(format!(
                "{} transition matrices for {nh} headings",
                s.trans.len()
            ));
        }
        if s.poses.iter().flatten().any(|v| !v.is_finite())
            || s.pose.iter().any(|v| !v.is_finite())
            || !(s.pose_var.is_finite() && s.pose_var >= 0.0)
            || !s.heading_offset.is_finite()
        {
            return bad("a pose is not finite".into());
        }
        for (j, c) in s.obs_cols.iter().enumerate() {
            let sum: f64 = c.entries.iter().map(|e| e.1 as f64).sum();
            if c.entries
                .iter()
                .any(|e| e.0 >= s.n_obs || !e.1.is_finite() || e.1 < 0.0)
                || c.entries.windows(2).any(|w| w[0].0 >= w[1].0)
                || !c.total.is_finite()
                || (sum - c.total).abs() > 1e-3 * (1.0 + c.total)
            {
                return bad(format!("observation column {j} is invalid"));
            }
        }
        if let Some(sums) = &sums
            && sums.len() != nh
        {
            return bad(format!(
                "{} headings of column sums for {nh} headings",
                sums.len()
            ));
        }
        let mut sums = sums.map(Vec::into_iter);
        for (k, t) in s.trans.iter_mut().enumerate() {
            let inconsistent =
                |e: String| SnapshotError::Inconsistent(format!("transitions of heading {k}: {e}"));
            t.check(n, s.params.b_min).map_err(inconsistent)?;
            match sums.as_mut().and_then(Iterator::next) {
                Some(stored) => t.set_sums(stored).map_err(inconsistent)?,
                None => t.recompute_sums(),
            }
        }
        let b = s.belief.entries();
        if b.iter()
            .any(|&(st, p)| st as usize >= n || !p.is_finite() || p < 0.0)
            || b.windows(2).any(|w| w[0].0 >= w[1].0)
            || (!b.is_empty() && (s.belief.total() - 1.0).abs() > 1e-6)
        {
            return bad("belief is not a distribution over the states".into());
        }
        if let Some(Action::Heading(k)) = s.last_action
            && k as usize >= nh
        {
            return bad(format!("last action heading {k} out of range"));
        }
        if let Some(l) = s.lost
            && l.last_argmax.is_some_and(|a| a as usize >= n)
        {
            return bad("relocalisation state refers to a missing state".into());
        }
        if let Some(seen) = &s.seen {
            if !s.params.seen_floor.enabled {
                return bad("a seen floor stored for a model with the seen floor off".into());
            }
            if seen.gains.len() != n {
                return bad(format!(
                    "{} seen-floor shares for {n} states",
                    seen.gains.len()
                ));
            }
            if let Some(j) = seen
                .gains
                .iter()
                .position(|g| !(g.is_finite() && (0.0..=1.0).contains(g)))
            {
                return bad(format!(
                    "seen-floor share {} of state {j} is not within [0, 1]",
                    seen.gains[j]
                ));
            }
            if seen.odom.iter().any(|v| !v.is_finite()) {
                return bad("the seen floor's odometry position is not finite".into());
            }
            if seen.cells.len() != seen.keys.len() * CHUNK_CELLS {
                return bad(format!(
                    "{} seen-floor cells for {} chunks of {CHUNK_CELLS}",
                    seen.cells.len(),
                    seen.keys.len()
                ));
            }
            let mut keys = seen.keys.clone();
            keys.sort_unstable();
            if let Some(w) = keys.windows(2).find(|w| w[0] == w[1]) {
                return bad(format!("seen-floor chunk {:?} is listed twice", w[0]));
            }
        }
        if s.odometry_refuted && s.lost.is_none() {
            return bad("the odometry is marked refuted, but the model is not lost".into());
        }
        if let Some(h) = s.lost_heading {
            if s.lost.is_none() {
                return bad("a heading measured while lost, but the model is not lost".into());
            }
            if !(h.is_finite() && h.abs() <= std::f64::consts::PI) {
                return bad(format!(
                    "the heading measured while lost, {h}, is not within [-pi, pi]"
                ));
            }
        }
        if let Some(scan) = &s.last_scan {
            // As a step's input: an odd number of bearings per heading.
            let len = scan.free.len();
            if len == 0 || !len.is_multiple_of(nh) || (len / nh).is_multiple_of(2) {
                return bad(format!(
                    "the last scan has {len} free distances for {nh} headings (an odd \
                     number per heading)"
                ));
            }
            if let Some(j) = scan.free.iter().position(|d| d.is_nan() || *d < 0.0) {
                return bad(format!(
                    "free distance {} of bearing {j} of the last scan is NaN or negative",
                    scan.free[j]
                ));
            }
            if !(scan.offset.is_finite() && scan.range.is_finite() && scan.range > 0.0) {
                return bad(format!(
                    "the last scan's heading offset {} or range {} is not finite (range > 0)",
                    scan.offset, scan.range
                ));
            }
        }
        // What `build` starts from (an empty model: the parameters' own checks) and the
        // goal it sets, so that what passes here builds.
        let mut empty = Model::new(s.params.clone(), s.seed)?;
        if let Some(g) = s.goal {
            empty.set_goal(g).map_err(SnapshotError::Goal)?;
        }
        Ok(s)
    }

    /// The model of a snapshot that passed [`Self::validated`].
    fn build(s: SnapshotV2) -> Result<Model, SnapshotError> {
        let nh = s.params.n_headings as usize;
        let n = s.poses.len();
        let mut model = Model::new(s.params.clone(), s.seed)?;
        if let Some(g) = s.goal {
            model.set_goal(g).map_err(SnapshotError::Goal)?;
        }
        let mut index = SpatialIndex::new(s.params.influence_radius);
        let poses: Vec<Vector2<f64>> = s.poses.iter().map(|p| Vector2::new(p[0], p[1])).collect();
        for (i, p) in poses.iter().enumerate() {
            index.insert(i as u32, *p);
        }
        model.headings = Headings::new(nh);
        model.visited_ids = (0..n as u32).filter(|&i| s.visited[i as usize]).collect();
        model.poses = poses;
        model.visited = s.visited;
        match s.seen {
            Some(seen) => {
                let chunks = seen
                    .keys
                    .into_iter()
                    .zip(seen.cells.chunks_exact(CHUNK_CELLS))
                    .map(|(k, c)| (k, c.try_into().expect("chunks_exact gives whole chunks")))
                    .collect();
                model.seen = SeenFloor::from_chunks(s.params.seen_floor.cell, chunks);
                model.seen_gain = seen.gains;
                model.odom = Vector2::new(seen.odom[0], seen.odom[1]);
            }
            None if s.params.seen_floor.enabled => model.seen_gain = vec![1.0; n],
            None => {}
        }
        model.index = index;
        model.obs = ObservationModel::from_columns(s.params.alpha0, s.obs_cols, s.n_obs);
        model.trans = s.trans;
        model.belief = s.belief;
        model.pose = Vector2::new(s.pose[0], s.pose[1]);
        model.pose_var = s.pose_var;
        model.heading_offset = s.heading_offset;
        model.last_action = s.last_action;
        model.lost = s.lost;
        model.goal_reached = s.goal_reached;
        model.stats = s.stats;
        model.last_scan = s.last_scan;
        model.odometry_refuted = s.odometry_refuted;
        model.lost_heading = s.lost_heading;
        Ok(model)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::model::{MotionOutcome, StepInput};

    /// A model with the seen floor on after a few steps down a corridor.
    fn walked() -> Model {
        let params = ModelParams {
            seen_floor: aifnav_config::SeenFloorParams {
                enabled: true,
                ..Default::default()
            },
            ..ModelParams::default()
        };
        let n = params.n_bearings();
        let mut m = Model::new(params, 3).unwrap();
        let free: Vec<f64> = (0..n).map(|i| if i % 30 < 3 { 3.0 } else { 0.6 }).collect();
        for o in 0..6 {
            m.update(&StepInput {
                observation: o,
                free_distance: &free,
                sensor_range: 3.5,
                odometry_delta: if o == 0 { [0.0, 0.0] } else { [0.8, 0.0] },
                motion: MotionOutcome::Reached,
                heading_offset: 0.0,
                heading_error: None,
            })
            .unwrap();
        }
        m
    }

    /// The refusal a snapshot gets once `tamper` has changed its seen floor.
    fn refused(tamper: impl FnOnce(&mut SnapshotV2)) -> String {
        let mut s = walked().snapshot_copy();
        tamper(&mut s);
        match Model::restore(&s.encode()) {
            Err(SnapshotError::Inconsistent(m)) => m,
            other => panic!("not refused as inconsistent: {other:?}"),
        }
    }

    /// The last step's scan, the refuted odometry and the heading measured while lost
    /// (format 7) are checked too: a scan of the wrong shape or with a NaN, and a lost
    /// episode's marks on a model that is not lost, are refused with what is wrong.
    #[test]
    fn an_inconsistent_step_memory_is_refused() {
        let s = walked().snapshot_copy();
        assert!(s.last_scan.is_some() && s.lost.is_none());
        let m = refused(|s| {
            s.last_scan.as_mut().unwrap().free.pop();
        });
        assert!(m.contains("free distances for"), "{m}");
        let m = refused(|s| s.last_scan.as_mut().unwrap().free[3] = f64::NAN);
        assert!(m.contains("NaN or negative"), "{m}");
        let m = refused(|s| s.last_scan.as_mut().unwrap().range = 0.0);
        assert!(m.contains("range"), "{m}");
        let m = refused(|s| s.odometry_refuted = true);
        assert!(m.contains("refuted"), "{m}");
        let m = refused(|s| s.lost_heading = Some(0.3));
        assert!(m.contains("not lost"), "{m}");
        // A free distance of +inf (no return) is a scan, not an error.
        let mut s = walked().snapshot_copy();
        s.last_scan.as_mut().unwrap().free[0] = f64::INFINITY;
        Model::restore(&s.encode()).unwrap();
    }

    /// A seen floor that does not fit the model is refused with what is wrong, never
    /// restored.
    #[test]
    fn an_inconsistent_seen_floor_is_refused() {
        let s = walked().snapshot_copy();
        let seen = s.seen.as_ref().expect("the seen floor is on");
        assert!(seen.keys.len() > 1, "the walk painted one chunk");
        assert!(seen.gains.iter().any(|&g| g < 1.0), "no share was measured");

        let m = refused(|s| {
            s.seen.as_mut().unwrap().gains.pop();
        });
        assert!(m.contains("seen-floor shares for"), "{m}");
        let m = refused(|s| s.seen.as_mut().unwrap().gains[0] = 1.5);
        assert!(m.contains("is not within [0, 1]"), "{m}");
        let m = refused(|s| s.seen.as_mut().unwrap().odom[1] = f64::NAN);
        assert!(m.contains("odometry position is not finite"), "{m}");
        let m = refused(|s| {
            s.seen.as_mut().unwrap().cells.pop();
        });
        assert!(m.contains("seen-floor cells for"), "{m}");
        let m = refused(|s| {
            let seen = s.seen.as_mut().unwrap();
            seen.keys[1] = seen.keys[0];
        });
        assert!(m.contains("is listed twice"), "{m}");
        let m = refused(|s| s.params.seen_floor.enabled = false);
        assert!(m.contains("seen floor off"), "{m}");
    }
}
