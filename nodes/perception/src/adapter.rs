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
    /// [`aifnav_config::PerceptionParams::heading_match_radius`].
    heading_radius: f64,
    /// The heading correction is on (`model.heading_gain > 0`): observations are computed
    /// in the agent's frame. Off, they are in the odometry's, as they were before it.
    agent_frame: bool,
    pre: Option<(usize, Preprocessor)>,
    view: GrayImage,
    memory: ViewMemory,
    sectors: SectorComputer,
    lost: bool,
    /// The agent's last valid belief, which gives its frame (`None` until the first).
    frame: Option<Belief>,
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
            local_candidates: p.local_match_candidates as usize,
            max_shift: shift_for_yaw_tolerance(p.yaw_tolerance_deg.to_radians(), w),
            ..MatcherConfig::default()
        };
        Ok(Self {
            cfg,
            heading_radius: p.heading_match_radius,
            agent_frame: profile.model.heading_gain > 0.0,
            pre: None,
            view: GrayImage::filled(w, h, 0)?,
            memory: ViewMemory::new(matcher, w, h)?,
            sectors: SectorComputer::new(SectorConfig::from_model(
                &profile.model,
                profile.lidar.mount_yaw,
                profile.base.radius + profile.control.safety_distance,
            ))?,
            lost: false,
            frame: None,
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

    /// Follows the agent's mode (while it is lost, views are matched against all views)
    /// and its frame: the next observations are computed in the agent's frame (the
    /// panorama and the free distances turned by its heading offset, the views placed and
    /// searched at the believed position). An invalid belief is ignored.
    pub fn on_belief(&mut self, b: &Belief) {
        if b.validate().is_ok() {
            self.lost = b.mode() == Ok(Mode::Lost);
            self.frame = Some(*b);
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
        // The agent's frame (with the heading correction on): before the first belief it
        // is the odometry's, and a node restarted beside a running agent (views stored, no
        // belief yet) matches as if lost (every view, none placed) rather than at an
        // odometry position that may be far from the believed one. With the correction
        // off, the odometry's frame: views placed and looked up at the odometry position.
        let (offset, position, lost) = match self.frame {
            _ if !self.agent_frame => (0.0, [odom.x, odom.y], self.lost),
            Some(b) => (
                b.heading_offset,
                b.agent_position([odom.x, odom.y]),
                self.lost,
            ),
            None => (0.0, [odom.x, odom.y], self.lost || !self.memory.is_empty()),
        };
        self.preprocess(header, pixels, header.heading - offset)?;
        let m = self.memory.match_view(&self.view, position, lost)?;
        // A match measures the heading error accumulated since the matched view was
        // stored: the stored view rolled by `shift` columns aligns with this one. Only a
        // view stored near here (seen from farther, the shift is mostly parallax) whose
        // shift is inside the tolerance, not at its edge (the best may lie beyond it),
        // and not one placed by this very match (a goal picture's view has the
        // picture's own heading).
        let stored_near = |at: Option<[f64; 2]>| {
            at.is_some_and(|q| {
                (q[0] - position[0]).hypot(q[1] - position[1]) <= self.heading_radius
            })
        };
        // The agent lost, the view was searched at any heading: its shift measures how
        // far the robot was turned without the odometry knowing, whatever its size (the
        // agent weighs the lidar turned by it, and turns its frame by it once it has
        // relocalised on that place, if it corrects its heading). Not for a node that
        // matches as if lost only because it has had no belief yet.
        let tracked = !lost
            && m.shift.unsigned_abs() < self.memory.config().max_shift as u32
            && stored_near(self.memory.pose(m.id));
        // (Half a turn is kept just inside ±π, which the message checks after rounding
        // to f32.)
        let heading_error = (!m.is_new && !m.located && (self.lost || tracked)).then(|| {
            let half = std::f64::consts::PI - 1e-6;
            (f64::from(m.shift) * std::f64::consts::TAU / self.view.width() as f64)
                .clamp(-half, half)
        });
        let free = self.sectors.compute(
            &LaserScanRef {
                ranges: scan.ranges(),
                angle_min: scan.angle_min,
                angle_increment: scan.angle_increment,
                range_min: scan.range_min,
                range_max: scan.range_max,
            },
            odom.yaw - offset,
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
        )?
        .with_heading(offset, heading_error)?;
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

    /// A lost agent's robot may have been turned by any angle: its views are searched at
    /// any heading, and the match measures the turn however large; tracking, the same
    /// view turned beyond the search's ±8 columns is a new one and measures nothing.
    #[test]
    fn a_lost_agent_s_view_is_matched_at_any_heading_and_measures_the_turn() {
        let p = profile();
        let odom = |yaw| Odom::new(StampChain::ingest(1, 1_000), 0.0, 0.0, yaw, 0.0, 0.0);
        let s = scan(360, 3.0);
        // Blocks of seeded noise: no period, so a turned view matches only at its turn.
        let (h, _) = pano(512, 128, 11);
        let px: Vec<u8> = (0..512 * 128 * 3)
            .map(|i: u32| {
                let (x, y) = (i / 3 % 512 / 8, i / 3 / 512 / 8);
                let v = (x.wrapping_mul(2_654_435_761) ^ y.wrapping_mul(40_503)).rotate_right(13);
                (v & 0xff) as u8
            })
            .collect();
        let turn = 1.1;
        let mut turned = h;
        turned.heading = turn;
        let column = std::f64::consts::TAU / f64::from(p.perception.panorama_width);
        for lost in [false, true] {
            let mut node = PerceptionNode::new(&p).unwrap();
            node.on_belief(&Belief::default());
            let first = node.on_panorama(&h, &px, &s, &odom(0.0), 2_000).unwrap();
            assert!(first.is_new());
            // The same picture, but the odometry's yaw is 1.1 rad off what it was.
            let mut b = Belief::default();
            if lost {
                b.set_mode(Mode::Lost);
            }
            node.on_belief(&b);
            let again = node
                .on_panorama(&turned, &px, &s, &odom(turn), 2_000)
                .unwrap();
            if lost {
                assert_eq!(again.observation_id, first.observation_id);
                let e = again.heading_measurement().expect("a lost match measures");
                assert!((e - turn).abs() <= column, "measured {e}, turn {turn}");
            } else {
                assert!(
                    again.is_new(),
                    "a 1.1 rad turn is beyond the tracking search"
                );
                assert_eq!(again.heading_measurement(), None);
            }
        }
    }

    /// A match measures the heading error the odometry's yaw gathered since the view was
    /// stored (the column shift between them); a belief carrying that heading offset
    /// turns the next views and free distances back into the agent's frame, and places the
    /// views at the believed position.
    #[test]
    fn a_match_measures_the_heading_error_and_the_belief_turns_it_back() {
        let mut p = profile();
        p.model.heading_gain = 0.5;
        let mut node = PerceptionNode::new(&p).unwrap();
        let odom = |x, yaw| Odom::new(StampChain::ingest(1, 1_000), x, 0.0, yaw, 0.0, 0.0);
        let s = scan(360, 3.0);
        let (h, px) = pano(512, 128, 3);
        let first = node
            .on_panorama(&h, &px, &s, &odom(0.0, 0.0), 2_000)
            .unwrap();
        assert_eq!(
            first.heading_measurement(),
            None,
            "a new view measures nothing"
        );
        assert_eq!(first.heading_offset, 0.0);
        // The agent's first belief: at the origin of the odometry's frame.
        node.on_belief(&Belief::default());
        // The same place again, the odometry's yaw drifted by +0.1 rad: the camera's
        // column 0 is taken to look 0.1 rad further counter-clockwise than it does.
        let drift = 0.1;
        let mut turned = h;
        turned.heading = drift;
        let again = node
            .on_panorama(&turned, &px, &s, &odom(0.0, drift), 2_000)
            .unwrap();
        assert_eq!(again.observation_id, first.observation_id);
        let column = std::f64::consts::TAU / f64::from(p.perception.panorama_width);
        let e = again.heading_measurement().expect("a match measures");
        assert!((e - drift).abs() <= column, "measured {e}, drift {drift}");
        // The agent takes the offset: the same capture now measures no error.
        let belief = Belief {
            heading_offset: e,
            ..Belief::default()
        };
        node.on_belief(&belief);
        let corrected = node
            .on_panorama(&turned, &px, &s, &odom(0.0, drift), 2_000)
            .unwrap();
        assert_eq!(corrected.heading_offset, e);
        let e2 = corrected.heading_measurement().expect("a match measures");
        assert!(e2.abs() <= column, "after the correction {e2}");

        // Free distances: a wall 0.6 m away towards +y of the world. The robot faces +x,
        // but its odometry's yaw has drifted to 0.3 rad: with the offset 0.3 the agent's
        // frame is the world's again, so the free distances are those of an odometry
        // without drift, and without the offset they are turned.
        let n = 360;
        let wall = |yaw: f64| {
            let ranges: Vec<f32> = (0..n)
                .map(|i| {
                    let bearing = i as f64 * std::f64::consts::TAU / n as f64 + yaw;
                    if bearing.sin() > 0.5 {
                        (0.6 / bearing.sin()) as f32
                    } else {
                        3.0
                    }
                })
                .collect();
            Scan::full_circle(StampChain::ingest(1, 1_000), 0.1, 12.0, &ranges).unwrap()
        };
        let mut plain = PerceptionNode::new(&p).unwrap();
        let straight = plain
            .on_panorama(&h, &px, &wall(0.0), &odom(0.0, 0.0), 2_000)
            .unwrap();
        let mut off = PerceptionNode::new(&p).unwrap();
        off.on_belief(&Belief {
            heading_offset: 0.3,
            ..Belief::default()
        });
        let mut h3 = h;
        h3.heading = 0.3;
        let physical = wall(0.0);
        let through_offset = off
            .on_panorama(&h3, &px, &physical, &odom(0.0, 0.3), 2_000)
            .unwrap();
        let unturned = plain
            .on_panorama(&h3, &px, &physical, &odom(0.0, 0.3), 2_000)
            .unwrap();
        for (k, (a, b)) in straight
            .free_distances()
            .iter()
            .zip(through_offset.free_distances())
            .enumerate()
        {
            assert!((a - b).abs() < 0.05, "bearing {k}: {a} against {b}");
        }
        assert_ne!(straight.free_distances(), unturned.free_distances());

        // Positions: the belief puts odometry (0, 0) at (5, 5) with a quarter turn, so
        // odometry (1, 0) is (5, 4) in the agent's frame; a new view is stored there.
        let mut placed = PerceptionNode::new(&p).unwrap();
        placed.on_belief(&Belief {
            x: 5.0,
            y: 5.0,
            heading_offset: std::f64::consts::FRAC_PI_2,
            ..Belief::default()
        });
        let o = placed
            .on_panorama(&h, &px, &s, &odom(1.0, 0.0), 2_000)
            .unwrap();
        assert!(o.is_new());
        let at = placed.memory().pose(o.observation_id).unwrap();
        assert!(
            (at[0] - 5.0).abs() < 1e-9 && (at[1] - 4.0).abs() < 1e-9,
            "{at:?}"
        );

        // A node that holds views but has had no belief yet (restarted beside a running
        // agent) matches as if lost: the view is recognised, nothing is measured, and a
        // new view is stored without a position.
        let mut restarted = PerceptionNode::new(&p).unwrap();
        restarted
            .on_panorama(&h, &px, &s, &odom(0.0, 0.0), 2_000)
            .unwrap();
        let seen = restarted
            .on_panorama(&turned, &px, &s, &odom(0.0, drift), 2_000)
            .unwrap();
        assert!(!seen.is_new());
        assert_eq!(seen.heading_measurement(), None);
        let (h4, px4) = pano(512, 128, 97);
        let unseen = restarted
            .on_panorama(&h4, &px4, &s, &odom(3.0, 0.0), 2_000)
            .unwrap();
        assert!(unseen.is_new());
        assert_eq!(restarted.memory().pose(unseen.observation_id), None);

        // With the correction off (the default) the odometry's frame: the same belief
        // places a new view at the odometry position, and the scan is not turned.
        let mut plain_profile = p.clone();
        plain_profile.model.heading_gain = 0.0;
        let mut odometry_frame = PerceptionNode::new(&plain_profile).unwrap();
        odometry_frame.on_belief(&Belief {
            x: 5.0,
            y: 5.0,
            heading_offset: std::f64::consts::FRAC_PI_2,
            ..Belief::default()
        });
        let o = odometry_frame
            .on_panorama(&h, &px, &s, &odom(1.0, 0.0), 2_000)
            .unwrap();
        assert_eq!(o.heading_offset, 0.0);
        assert_eq!(
            odometry_frame.memory().pose(o.observation_id),
            Some([1.0, 0.0])
        );
    }
}
