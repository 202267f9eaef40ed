//! The perception **process**: panorama (zero-copy slice) + the scan and odometry of its
//! capture tick ([`CaptureInputs`]) ->
//! [`Observation`]. Blocks on panorama and belief wake-ups; the scan and odometry are
//! read when a panorama arrives. Every input is validated; a bad one is rejected,
//! counted and logged, and the node goes on.

use aifnav_config::RobotProfile;
use aifnav_messages::Topic;
use aifnav_messages::{
    Belief, MessageError, Mode, Observation, Odom, PanoramaHeader, PixelEncoding, Scan,
};
use aifnav_transport::{Bus, Flow, run_loop, waitset};
use clap::Parser;

use crate::core::matcher::{MatcherConfig, ViewMemory, shift_for_yaw_tolerance};
use crate::core::panorama::{PanoramaConfig, PanoramaRef, PixelFormat, Preprocessor};
use crate::core::sectors::{LaserScanRef, SectorComputer, SectorConfig};
use crate::store::{ViewChange, ViewStore};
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
            ))?,
            lost: false,
            stats: NodeStats::default(),
            changes: Vec::new(),
        })
    }

    /// The view memory (e.g. to journal a [`ViewChange`]).
    pub fn memory(&self) -> &ViewMemory {
        &self.memory
    }

    /// The view memory, to load saved views into ([`crate::store::ViewStore::open`]).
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

    /// One observation from a panorama, the latest scan and the odometry at capture; its
    /// observation hop is stamped at host time `now_ns`.
    pub fn on_panorama(
        &mut self,
        header: &PanoramaHeader,
        pixels: &[u8],
        scan: &Scan,
        odom: &Odom,
        now_ns: u64,
    ) -> Result<Observation, NodeError> {
        let r = self.observe(header, pixels, scan, odom, now_ns);
        if r.is_err() {
            self.stats.rejected += 1;
        }
        r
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
            header.heading,
            &mut self.view,
        )?;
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

/// Command line of the perception node.
#[derive(Debug, Parser)]
#[command(name = "aifnav-perception", version, about = "aifnav perception node")]
pub struct Args {
    #[command(flatten)]
    pub stack: aifnav_runtime::StackArgs,
    /// View journal (see `aifnav_perception::store`): loaded at start if it exists, so
    /// view ids go on from where they were; every new view is appended and synced before
    /// the observation naming it is published. Without it views live in memory only.
    #[arg(long)]
    pub views: Option<std::path::PathBuf>,
}

/// Parses `argv` (program name first) and runs the node until SIGINT/SIGTERM.
pub fn main_with_args<I, T>(argv: I) -> anyhow::Result<()>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    run(Args::parse_from(argv))
}

/// Runs the node until SIGINT/SIGTERM.
pub fn run(args: Args) -> anyhow::Result<()> {
    let (names, profile) = args.stack.resolve()?;
    let mut node = PerceptionNode::new(&profile)?;
    let mut store = match &args.views {
        Some(path) => {
            let (store, dropped) = ViewStore::open(path, node.memory_mut())?;
            if let Some(d) = dropped {
                tracing::warn!("view journal: torn or corrupt tail not loaded: {d}");
            }
            tracing::info!(path = %path.display(), views = node.views(), "view journal loaded");
            Some(store)
        }
        None => None,
    };
    let bus = Bus::new(names, "perception")?;
    let pano_sub = bus.panorama_subscriber()?;
    let scan_sub = bus.subscriber::<Scan>(Topic::Scan)?;
    let odom_sub = bus.subscriber::<Odom>(Topic::Odom)?;
    let belief_sub = bus.subscriber::<Belief>(Topic::Belief)?;
    let obs_pub = bus.publisher::<Observation>(Topic::Observation)?;
    let ws = waitset()?;
    let pano_guard = ws.attach_notification(pano_sub.listener())?;
    let belief_guard = ws.attach_notification(belief_sub.listener())?;
    // Scans and odometry are read as they come (each one validated, the last good one
    // kept), so a bad message is always noticed even if no panorama follows it.
    let scan_guard = ws.attach_notification(scan_sub.listener())?;
    let odom_guard = ws.attach_notification(odom_sub.listener())?;
    let mut manager = aifnav_runtime::readiness::ServiceManager::from_env("perception");
    tracing::info!(pid = std::process::id(), prefix = %args.stack.prefix, robot = %profile.name, "perception node ready");
    let mut inputs = CaptureInputs::default();
    let exit = run_loop(
        &ws,
        &mut manager,
        "matching views",
        |wake| -> anyhow::Result<Flow> {
            let pano = wake.from(&pano_guard);
            if wake.from(&belief_guard) {
                let _ = belief_sub.drain(|b| node.on_belief(&b));
            }
            if wake.from(&scan_guard) || pano {
                let _ = scan_sub.drain(|s| match s.validate() {
                    Ok(()) => inputs.push_scan(s),
                    Err(e) => node.reject(&format!("scan: {e}")),
                });
            }
            if wake.from(&odom_guard) || pano {
                let _ = odom_sub.drain(|o| match o.validate() {
                    Ok(()) => inputs.push_odom(o),
                    Err(e) => node.reject(&format!("odom: {e}")),
                });
            }
            if !pano {
                return Ok(Flow::Continue);
            }
            let mut pending = Vec::new();
            pano_sub.drain(|h, px| {
                // The scan and odometry of the capture tick (see `CaptureInputs`).
                let Some((s, o)) = inputs.at(h.stamps.sensor_ns) else {
                    tracing::warn!("panorama before any scan and odometry: skipped");
                    return;
                };
                match node.on_panorama(h, px, s, o, aifnav_runtime::now_ns()) {
                    Ok(obs) => pending.push(obs),
                    Err(e) => tracing::warn!("{e}"),
                }
            })?;
            // Persist before anyone sees an id: every view an observation names is on
            // disk before the observation is published (the recovery point).
            let changes = node.take_view_changes();
            if let Some(store) = &mut store {
                for c in &changes {
                    store.append(c, node.memory())?;
                }
            }
            for obs in pending {
                obs_pub.send(obs)?;
            }
            Ok(Flow::Continue)
        },
    )?;
    let s = node.stats();
    tracing::info!(
        ?exit,
        observations = s.observations,
        views = node.views(),
        rejected = s.rejected,
        "perception node stopped"
    );
    Ok(())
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
}
