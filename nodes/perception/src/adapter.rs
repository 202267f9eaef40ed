//! The perception **adapter**: panorama (zero-copy slice) + the scan and odometry of its
//! capture tick ([`CaptureInputs`]) -> [`Observation`], with the clock injected
//! (`now_ns`). Every input is validated; a bad one is rejected, counted and logged, and
//! the node goes on. No IPC: [`crate::process`] puts it behind iceoryx2.

use aifnav_config::RobotProfile;
use aifnav_messages::{
    Belief, MessageError, Mode, Observation, Odom, PanoramaHeader, PixelEncoding, Scan,
};

use crate::core::matcher::{MatcherConfig, ViewId, ViewMemory, shift_for_yaw_tolerance};
use crate::core::panorama::{PanoramaConfig, PanoramaRef, PixelFormat, Preprocessor};
use crate::core::sectors::{LaserScanRef, SectorComputer, SectorConfig};
use crate::store::ViewChange;
use crate::{GrayImage, PerceptionError};

/// Why an input was rejected.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// A message failed its own validation.
    #[error("rejected message: {0}")]
    Message(#[from] MessageError),
    /// The perception library refused the data.
    #[error("rejected panorama or scan: {0}")]
    Perception(#[from] PerceptionError),
}

/// Counters of the node.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NodeStats {
    pub observations: u64,
    pub new_views: u64,
    pub rejected: u64,
}

/// What a goal picture matched ([`PerceptionNode::on_goal_image`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalImageMatch {
    /// The view id to ask inference for.
    pub id: ViewId,
    /// The picture matched no stored view and was stored under `id`, without a
    /// position: the agent has not been there (yet).
    pub is_new: bool,
    /// The best similarity found, if any view was compared.
    pub similarity: Option<f64>,
}

/// Perception state between messages: the view memory and reusable buffers.
pub struct PerceptionNode {
    cfg: PanoramaConfig,
    pre: Option<(usize, Preprocessor)>,
    view: GrayImage,
    memory: ViewMemory,
    sectors: SectorComputer,
    lost: bool,
    stats: NodeStats,
    /// What the matches since the last [`PerceptionNode::take_view_changes`] changed.
    changes: Vec<ViewChange>,
}

impl PerceptionNode {
    pub fn new(profile: &RobotProfile) -> Result<Self, PerceptionError> {
        let p = &profile.perception;
        let (w, h) = (p.panorama_width as usize, p.panorama_height as usize);
        let cfg = PanoramaConfig {
            out_width: w,
            out_height: h,
            ..PanoramaConfig::default()
        };
        let matcher = MatcherConfig {
            match_threshold: p.match_threshold,
            local_radius: p.local_match_radius,
            max_shift: shift_for_yaw_tolerance(p.yaw_tolerance_deg.to_radians(), w),
            ..MatcherConfig::default()
        };
        Ok(Self {
            cfg,
            pre: None,
            view: GrayImage::filled(w, h, 0)?,
            memory: ViewMemory::new(matcher, w, h)?,
            sectors: SectorComputer::new(SectorConfig::from_model(
                &profile.model,
                profile.lidar.mount_yaw,
                profile.base.radius + profile.control.safety_distance,
            ))?,
            lost: false,
            stats: NodeStats::default(),
            changes: Vec::new(),
        })
    }

    /// The view memory.
    pub fn memory(&self) -> &ViewMemory {
        &self.memory
    }

    /// The view memory, to load saved views into ([`crate::store::ViewStore::open`]) or
    /// to journal a [`ViewChange`] ([`crate::store::ViewStore::append`]).
    pub fn memory_mut(&mut self) -> &mut ViewMemory {
        &mut self.memory
    }

    /// What the view memory gained since the last call (views stored, views located), in
    /// order: the process journals them before it publishes the observations.
    pub fn take_view_changes(&mut self) -> Vec<ViewChange> {
        std::mem::take(&mut self.changes)
    }

    pub fn stats(&self) -> NodeStats {
        self.stats
    }

    /// Number of stored views.
    pub fn views(&self) -> usize {
        self.memory.len()
    }

    /// Counts and logs an input rejected before it reached the node's logic.
    pub fn reject(&mut self, why: &str) {
        self.stats.rejected += 1;
        tracing::warn!("rejected {why}");
    }

    /// Follows the agent's mode: while it is lost, views are matched against all views.
    pub fn on_belief(&mut self, b: &Belief) {
        if b.validate().is_ok() {
            self.lost = b.mode() == Ok(Mode::Lost);
        }
    }

    /// Preprocesses `pixels` (validated against `header` by the caller) into the working
    /// view, rotated as if captured facing `heading`.
    fn preprocess(
        &mut self,
        header: &PanoramaHeader,
        pixels: &[u8],
        heading: f64,
    ) -> Result<(), NodeError> {
        let format = match header.encoding()? {
            PixelEncoding::Rgb8 => PixelFormat::Rgb8,
            PixelEncoding::Mono8 => PixelFormat::Mono8,
        };
        let (w, h) = (header.width as usize, header.height as usize);
        // Column c's centre looks at heading + 2πc/W: column 0's edge is half a column
        // clockwise of the heading.
        if self.pre.as_ref().is_none_or(|(pw, _)| *pw != w) {
            let cfg = PanoramaConfig {
                column0_offset: -std::f64::consts::PI / w as f64,
                ..self.cfg
            };
            self.pre = Some((w, Preprocessor::new(cfg)?));
        }
        let (_, pre) = self.pre.as_mut().expect("just set");
        pre.process_into(
            PanoramaRef::new(pixels, w, h, format)?,
            heading,
            &mut self.view,
        )?;
        Ok(())
    }

    /// A goal picture (`Topic::GoalImage`): the stored view it shows, or a new view
    /// (stored without a position, journaled like any other) if it shows none yet. The
    /// picture may face any way, so it is tried at headings `2·max_shift + 1` columns
    /// apart all round (the matcher absorbs ± `max_shift` columns at each), every view
    /// considered at each; the best match at or above the threshold wins. A bad picture
    /// is rejected and counted.
    pub fn on_goal_image(
        &mut self,
        header: &PanoramaHeader,
        pixels: &[u8],
    ) -> Result<GoalImageMatch, NodeError> {
        let r = self.match_goal_image(header, pixels);
        self.counted(r)
    }

    /// Counts a rejected input.
    fn counted<T>(&mut self, r: Result<T, NodeError>) -> Result<T, NodeError> {
        if r.is_err() {
            self.stats.rejected += 1;
        }
        r
    }

    fn match_goal_image(
        &mut self,
        header: &PanoramaHeader,
        pixels: &[u8],
    ) -> Result<GoalImageMatch, NodeError> {
        header.validate()?;
        header.validate_payload(pixels.len())?;
        let w = self.view.width();
        let step = 2 * self.memory.config().max_shift + 1;
        let tries = w.div_ceil(step);
        let mut best: Option<(f64, ViewId)> = None;
        for i in 0..tries {
            let heading = (i * step) as f64 * std::f64::consts::TAU / w as f64;
            self.preprocess(header, pixels, heading)?;
            let l = self.memory.lookup(&self.view, None)?;
            if let (Some(id), Some(score)) = (l.id, l.best_similarity)
                && best.is_none_or(|b| score > b.0)
            {
                best = Some((score, id));
            }
        }
        if let Some((score, id)) = best {
            return Ok(GoalImageMatch {
                id,
                is_new: false,
                similarity: Some(score),
            });
        }
        self.preprocess(header, pixels, 0.0)?;
        let m = self.memory.register_goal(&self.view)?;
        if m.is_new {
            self.stats.new_views += 1;
            self.changes.push(ViewChange::Stored {
                id: m.id,
                pose: None,
            });
        }
        Ok(GoalImageMatch {
            id: m.id,
            is_new: m.is_new,
            similarity: m.best_similarity,
        })
    }

    /// One observation from a panorama, the latest scan and the odometry at capture; its
    /// observation hop is stamped at host time `now_ns` (the perception process stamps it
    /// again when it publishes the observation, after its view journal).
    pub fn on_panorama(
        &mut self,
        header: &PanoramaHeader,
        pixels: &[u8],
        scan: &Scan,
        odom: &Odom,
        now_ns: u64,
    ) -> Result<Observation, NodeError> {
        let r = self.observe(header, pixels, scan, odom, now_ns);
        self.counted(r)
    }

    fn observe(
        &mut self,
        header: &PanoramaHeader,
        pixels: &[u8],
        scan: &Scan,
        odom: &Odom,
        now_ns: u64,
    ) -> Result<Observation, NodeError> {
        header.validate()?;
        header.validate_payload(pixels.len())?;
        scan.validate()?;
        odom.validate()?;
        self.preprocess(header, pixels, header.heading)?;
        let m = self
            .memory
            .match_view(&self.view, [odom.x, odom.y], self.lost)?;
        let free = self.sectors.compute(
            &LaserScanRef {
                ranges: scan.ranges(),
                angle_min: scan.angle_min,
                angle_increment: scan.angle_increment,
                range_min: scan.range_min,
                range_max: scan.range_max,
            },
            odom.yaw,
        )?;
        let free: Vec<f32> = free.iter().map(|&d| d as f32).collect();
        let obs = Observation::new(
            header.stamps.observed(now_ns),
            m.id,
            m.is_new,
            m.best_similarity.map_or(-1.0, |s| s as f32),
            &free,
            (odom.x, odom.y, odom.yaw),
            f64::from(scan.range_max),
        )?;
        self.stats.observations += 1;
        if m.is_new {
            self.stats.new_views += 1;
            self.changes.push(ViewChange::Stored {
                id: m.id,
                pose: self.memory.pose(m.id),
            });
        } else if m.located
            && let Some(pose) = self.memory.pose(m.id)
        {
            self.changes.push(ViewChange::Located { id: m.id, pose });
        }
        Ok(obs)
    }
}

/// The last few valid scans and odometry messages, to pair a panorama with the scan and
/// odometry of its capture tick.
///
/// A panorama carries the stamp (`sensor_ns`) of the tick it was captured at; the
/// simulator publishes that tick's scan and odometry before the capture, and in lock-step
/// may publish the next tick right after it. Pairing by stamp makes the observation the
/// same whichever has arrived when the panorama is handled; without a match (real time,
/// a gateway) the newest are used.
#[derive(Debug, Clone, Default)]
pub struct CaptureInputs {
    scans: std::collections::VecDeque<Scan>,
    odoms: std::collections::VecDeque<Odom>,
}

impl CaptureInputs {
    /// Messages of each kind kept.
    pub const DEPTH: usize = 4;

    /// Keeps a scan (validated by the caller).
    pub fn push_scan(&mut self, s: Scan) {
        if self.scans.len() == Self::DEPTH {
            self.scans.pop_front();
        }
        self.scans.push_back(s);
    }

    /// Keeps an odometry message (validated by the caller).
    pub fn push_odom(&mut self, o: Odom) {
        if self.odoms.len() == Self::DEPTH {
            self.odoms.pop_front();
        }
        self.odoms.push_back(o);
    }

    /// The scan and odometry stamped `sensor_ns` (each the newest if none matches), or
    /// `None` before any of either.
    pub fn at(&self, sensor_ns: u64) -> Option<(&Scan, &Odom)> {
        let scan = self
            .scans
            .iter()
            .rev()
            .find(|s| s.stamps.sensor_ns == sensor_ns)
            .or(self.scans.back())?;
        let odom = self
            .odoms
            .iter()
            .rev()
            .find(|o| o.stamps.sensor_ns == sensor_ns)
            .or(self.odoms.back())?;
        Some((scan, odom))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aifnav_messages::StampChain;

    fn profile() -> RobotProfile {
        RobotProfile::builtin("turtlebot3_waffle").unwrap()
    }

    fn scan(n: usize, r: f32) -> Scan {
        Scan::full_circle(StampChain::ingest(1, 1_000), 0.1, 12.0, &vec![r; n]).unwrap()
    }

    fn pano(w: u32, h: u32, seed: u8) -> (PanoramaHeader, Vec<u8>) {
        let hd = PanoramaHeader::new(StampChain::ingest(5, 1_000), 0.0, w, h, PixelEncoding::Rgb8)
            .unwrap();
        let px = (0..(w * h * 3) as usize)
            .map(|i| {
                ((i / 3 % w as usize) as u8)
                    .wrapping_mul(seed)
                    .wrapping_add((i / (3 * w as usize)) as u8)
            })
            .collect();
        (hd, px)
    }

    #[test]
    fn same_view_same_id_other_view_new_id() {
        let p = profile();
        let mut node = PerceptionNode::new(&p).unwrap();
        let odom = Odom::new(StampChain::ingest(1, 1_000), 0.0, 0.0, 0.0, 0.0, 0.0);
        let s = scan(360, 3.0);
        let (h, px) = pano(512, 128, 3);
        let a = node.on_panorama(&h, &px, &s, &odom, 2_000).unwrap();
        let b = node.on_panorama(&h, &px, &s, &odom, 2_000).unwrap();
        assert!(a.is_new() && !b.is_new());
        assert_eq!(a.observation_id, b.observation_id);
        assert!(b.best_similarity > 0.99);
        assert_eq!(a.n_headings as usize, p.model.n_bearings());
        assert!(a.free_distances().iter().all(|&d| (d - 3.0).abs() < 1e-3));
        assert!(a.stamps.observation_ns >= a.stamps.ingest_ns);
        let (h2, px2) = pano(512, 128, 97);
        let c = node.on_panorama(&h2, &px2, &s, &odom, 2_000).unwrap();
        assert!(c.is_new());
        assert_ne!(c.observation_id, a.observation_id);
    }

    #[test]
    fn a_panorama_whose_size_disagrees_with_its_header_is_rejected() {
        let p = profile();
        let mut node = PerceptionNode::new(&p).unwrap();
        let odom = Odom::new(StampChain::ingest(1, 1_000), 0.0, 0.0, 0.0, 0.0, 0.0);
        let (h, px) = pano(512, 128, 3);
        let e = node
            .on_panorama(&h, &px[..px.len() - 7], &scan(360, 3.0), &odom, 2_000)
            .unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("PanoramaHeader") || msg.contains("payload"),
            "{msg}"
        );
        assert_eq!(node.stats().rejected, 1);
        assert_eq!(node.views(), 0);
        // And the node goes on.
        assert!(
            node.on_panorama(&h, &px, &scan(360, 3.0), &odom, 2_000)
                .is_ok()
        );
    }

    /// A goal picture facing another way than the stored view is matched to it; a
    /// picture of nothing stored becomes a new view without a position (journaled like
    /// any other); a bad picture is rejected and counted.
    #[test]
    fn a_goal_picture_matches_its_view_whatever_way_it_faces() {
        let p = profile();
        let mut node = PerceptionNode::new(&p).unwrap();
        let odom = Odom::new(StampChain::ingest(1, 1_000), 0.0, 0.0, 0.0, 0.0, 0.0);
        let (h, px) = pano(512, 128, 3);
        let stored = node
            .on_panorama(&h, &px, &scan(360, 3.0), &odom, 2_000)
            .unwrap();
        node.take_view_changes();
        // The same place, facing 100 columns (70°) away.
        let w = 512usize;
        let rolled: Vec<u8> = (0..px.len())
            .map(|i| {
                let (row, col, ch) = (i / (3 * w), i / 3 % w, i % 3);
                px[3 * (row * w + (col + 100) % w) + ch]
            })
            .collect();
        let m = node.on_goal_image(&h, &rolled).unwrap();
        assert_eq!(m.id, stored.observation_id);
        assert!(!m.is_new);
        assert!(m.similarity.unwrap() >= p.perception.match_threshold);
        assert!(node.take_view_changes().is_empty());
        // A place never seen: a new view, stored without a position.
        let (h2, px2) = pano(512, 128, 97);
        let n = node.on_goal_image(&h2, &px2).unwrap();
        assert!(n.is_new);
        assert_ne!(n.id, stored.observation_id);
        assert_eq!(
            node.take_view_changes(),
            vec![ViewChange::Stored {
                id: n.id,
                pose: None
            }]
        );
        assert_eq!(node.memory().pose(n.id), None);
        // A picture shorter than its header says: rejected, counted, nothing stored.
        let views = node.views();
        assert!(node.on_goal_image(&h, &px[..px.len() - 3]).is_err());
        assert_eq!(node.stats().rejected, 1);
        assert_eq!(node.views(), views);
    }
}
