//! [`GatewayCore`]: the translation core behind the node's inputs and outputs, with the
//! simulator's step protocol. No DDS, no iceoryx2; the clock is injected (`now_ns`).
//!
//! - ROS → stack: every valid `LaserScan` becomes a [`Scan`], every valid `Odometry` an
//!   [`Odom`], as the simulator publishes them at each tick.
//! - **Captures**: the simulator publishes a panorama once at start and whenever a
//!   [`MotionResult`] with a new sequence number arrives (the agent's next step), not at
//!   the camera's rate. The gateway does the same with the camera: a capture is pending at
//!   start and after each new motion result, and it is the first valid image that arrives
//!   *after* the trigger (so it was taken after the motion ended), published once the
//!   odometry is known (its yaw gives the panorama's heading). Images in between are only
//!   checked (and counted when malformed). With a rig of several cameras
//!   (`camera.mount_yaws`, `topics.cameras`) the capture waits for an image of every
//!   camera since the trigger (each camera's newest) and joins them side by side in the
//!   order of their mount yaw.
//! - **Goal pictures**: a 360° equirectangular `sensor_msgs/Image` of the place to go
//!   (`rgb8`, `bgr8` or `mono8`, any size the panorama message takes, facing any way)
//!   becomes a panorama header and its pixels, checked and flipped as camera images are
//!   (see [`GatewayCore::on_goal_image`]), for perception's goal-image topic.
//! - Stack → ROS: [`CmdVel`] → `Twist` / `TwistStamped`; [`Belief`] →
//!   `PoseWithCovarianceStamped`; inference's cognitive map ([`CognitiveMap`]) → a
//!   `MarkerArray` (see [`GatewayCore::on_map`]). Until a map arrives (a planner that
//!   sends none, such as the frontier explorer), the markers are the trail of states the
//!   agent believed itself in (see [`BeliefOutputs`]).
//!
//! Everything that comes in is validated by [`crate::core`]; a rejected message is
//! counted per [`Channel`] and per [`RejectKind`](crate::core::RejectKind), and
//! [`Rejected::first_of_kind`] tells the caller to log it (once per kind).

use std::collections::BTreeMap;

use aifnav_config::RobotProfile;
use aifnav_messages::{
    Belief, CmdVel, CognitiveMap, GoalRequest, MapHeader, MapStateStatus, MotionResult, Odom,
    PanoramaHeader, Scan,
};

use crate::core::belief::{PoseConfig, translate_belief};
use crate::core::cmd_vel::{CmdVelConfig, RosCmdVel, translate_cmd_vel};
use crate::core::goal::{GoalPoseConfig, translate_goal_pose};
use crate::core::markers::{EdgeView, MapView, MarkerConfig, StateStatus, StateView, map_markers};
use crate::core::odom::{OdomConfig, translate_odom};
use crate::core::panorama::{CameraRig, PanoramaPlan, RigConfig, RigError};
use crate::core::scan::{ScanConfig, ScanStats, scan_into};
use crate::core::{Rejection, RejectionCounters};
use crate::ros::msg::geometry_msgs::{PoseStamped, PoseWithCovarianceStamped};
use crate::ros::msg::nav_msgs::Odometry;
use crate::ros::msg::sensor_msgs::{Image, LaserScan};
use crate::ros::msg::visualization_msgs::MarkerArray;

/// Where a message came from (ROS inputs) or went to (stack inputs bound for ROS).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Channel {
    /// `sensor_msgs/LaserScan` from ROS.
    Scan,
    /// `nav_msgs/Odometry` from ROS.
    Odom,
    /// `sensor_msgs/Image` from ROS.
    Image,
    /// The stack's `cmd_vel`, bound for ROS.
    CmdVel,
    /// The stack's `belief`, bound for ROS.
    Belief,
    /// The stack's `motion_result` (the capture trigger).
    MotionResult,
    /// `geometry_msgs/PoseStamped` goals from ROS.
    GoalPose,
    /// The stack's `map` (inference's cognitive map), bound for ROS.
    Map,
    /// `sensor_msgs/Image` goal pictures from ROS.
    GoalImage,
}

impl Channel {
    /// Every channel, in counter order.
    pub const ALL: [Channel; 9] = [
        Self::Scan,
        Self::Odom,
        Self::Image,
        Self::CmdVel,
        Self::Belief,
        Self::MotionResult,
        Self::GoalPose,
        Self::Map,
        Self::GoalImage,
    ];

    /// A stable snake-case name (for logs).
    pub const fn name(self) -> &'static str {
        match self {
            Self::Scan => "scan",
            Self::Odom => "odom",
            Self::Image => "image",
            Self::CmdVel => "cmd_vel",
            Self::Belief => "belief",
            Self::MotionResult => "motion_result",
            Self::GoalPose => "goal_pose",
            Self::Map => "map",
            Self::GoalImage => "goal_image",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

impl std::fmt::Display for Channel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A message the core refused (already counted).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{channel} rejected: {rejection}")]
pub struct Rejected {
    /// Where it came from.
    pub channel: Channel,
    /// Why.
    #[source]
    pub rejection: Rejection,
    /// The first rejection of its kind: the caller logs it (later ones are only counted).
    pub first_of_kind: bool,
}

/// How the core translates, from a robot profile.
#[derive(Debug, Clone, PartialEq)]
pub struct TranslationConfig {
    /// LaserScan checks.
    pub scan: ScanConfig,
    /// Odometry checks.
    pub odom: OdomConfig,
    /// The camera, if the robot has a 360° one (`camera.panoramic`).
    pub rig: Option<RigConfig>,
    /// Twist or TwistStamped.
    pub cmd_vel: CmdVelConfig,
    /// The believed pose.
    pub pose: PoseConfig,
    /// The map markers.
    pub markers: MarkerConfig,
    /// Goals from ROS.
    pub goal_pose: GoalPoseConfig,
}

impl TranslationConfig {
    /// The profile's frames and camera: odometry must be in `topics.odom_frame` (any child
    /// frame, any scan frame), the camera is `camera.width × camera.height` with column 0
    /// at `camera.mount_yaw` (as the simulator renders it), poses and markers are in
    /// `topics.odom_frame` (the agent's frame is its odometry), a stamped command in
    /// `topics.base_frame`; goal poses must be in `topics.odom_frame` and are reached
    /// within `topics.goal_radius`.
    pub fn from_profile(profile: &RobotProfile) -> Self {
        let t = &profile.topics;
        let c = &profile.camera;
        Self {
            scan: ScanConfig::default(),
            odom: OdomConfig {
                frame_id: Some(t.odom_frame.clone()),
                ..OdomConfig::default()
            },
            rig: c.panoramic.then(|| {
                if c.mount_yaws.is_empty() {
                    RigConfig::panoramic(c.mount_yaw, c.width, c.height)
                } else {
                    RigConfig {
                        mount_yaws: c.mount_yaws.clone(),
                        image_size: Some((c.width, c.height)),
                        frame_id: None,
                    }
                }
            }),
            cmd_vel: CmdVelConfig {
                stamped: t.cmd_vel_stamped,
                frame_id: t.base_frame.clone(),
            },
            pose: PoseConfig {
                frame_id: t.odom_frame.clone(),
                ..PoseConfig::default()
            },
            markers: MarkerConfig {
                frame_id: t.odom_frame.clone(),
                ..MarkerConfig::default()
            },
            goal_pose: GoalPoseConfig {
                frame_id: t.odom_frame.clone(),
                radius: t.goal_radius,
                ..GoalPoseConfig::default()
            },
        }
    }
}

/// Counters of the core.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CoreStats {
    /// Scans translated.
    pub scans: u64,
    /// Odometry messages translated.
    pub odoms: u64,
    /// Images that passed the checks.
    pub images: u64,
    /// Panoramas captured.
    pub panoramas: u64,
    /// Motion results that armed a capture (new sequence numbers).
    pub captures_triggered: u64,
    /// Commands translated.
    pub cmd_vels: u64,
    /// Beliefs translated (one pose each).
    pub poses: u64,
    /// Marker arrays drawn (one per map message).
    pub marker_arrays: u64,
    /// Map messages that were cut to the message's capacity (`total_states` or
    /// `total_edges` above what they carry).
    pub partial_maps: u64,
    /// Believed states not drawn because the trail is full ([`MAX_TRAIL_STATES`]).
    pub trail_overflow: u64,
    /// Goal poses translated into goal requests.
    pub goal_poses: u64,
    /// Goal pictures that passed the checks (each then written for perception).
    pub goal_images: u64,
    /// NaN / `-inf` ranges of translated scans, turned into "no measurement" (REP 117).
    pub invalid_beams: u64,
    /// Scans reversed from clockwise order.
    pub reversed_scans: u64,
    /// Rejections per kind.
    pub rejections: RejectionCounters,
    rejected: [u64; Channel::ALL.len()],
}

impl CoreStats {
    /// Rejections of messages on `channel`.
    pub fn rejected(&self, channel: Channel) -> u64 {
        self.rejected[channel.index()]
    }
}

/// A capture ready to be written: the panorama's header and payload size.
#[derive(Debug, Clone, PartialEq)]
pub struct Capture {
    plan: PanoramaPlan,
}

impl Capture {
    /// The panorama's header.
    pub fn header(&self) -> PanoramaHeader {
        self.plan.header
    }

    /// Bytes of its pixels.
    pub fn len(&self) -> usize {
        self.plan.len
    }

    /// Whether the payload is empty (never for a valid capture).
    pub fn is_empty(&self) -> bool {
        self.plan.len == 0
    }
}

/// A goal picture that passed the checks: the panorama's header and payload size, to be
/// written from the same image ([`GatewayCore::write_goal_image`]).
#[derive(Debug, Clone, PartialEq)]
pub struct GoalPicture {
    plan: PanoramaPlan,
}

impl GoalPicture {
    /// The panorama's header.
    pub fn header(&self) -> PanoramaHeader {
        self.plan.header
    }

    /// Bytes of its pixels.
    pub fn len(&self) -> usize {
        self.plan.len
    }

    /// Whether the payload is empty (never for a checked picture).
    pub fn is_empty(&self) -> bool {
        self.plan.len == 0
    }
}

/// What a belief becomes on the ROS side.
#[derive(Debug, Clone, PartialEq)]
pub struct BeliefOutputs {
    /// `/aifnav/pose`.
    pub pose: PoseWithCovarianceStamped,
    /// `/aifnav/map_markers`, while no map has arrived and the drawing changed: one sphere
    /// per state the agent has believed itself in (at the believed pose of the first such
    /// step), the believed one highlighted. Once a map arrives the map is drawn instead.
    pub markers: Option<MarkerArray>,
}

/// Most states the marker trail draws.
pub const MAX_TRAIL_STATES: usize = 4096;

/// The gateway's state between messages.
pub struct GatewayCore {
    cfg: TranslationConfig,
    rig: Option<CameraRig>,
    /// Goal pictures: one 360° picture of any size.
    goal_rig: CameraRig,
    stats: CoreStats,
    odom: Option<Odom>,
    /// Per camera (in configuration order): its newest valid image since the capture
    /// trigger.
    images: Vec<Option<Image>>,
    capture_pending: bool,
    last_motion_seq: Option<u64>,
    /// The believed states drawn while no map has arrived.
    trail: BTreeMap<u32, (f64, f64)>,
    believed: Option<u32>,
    /// Whether a map has been drawn (the trail is no longer).
    map_seen: bool,
}

impl GatewayCore {
    /// A core for `cfg`; fails only on an unusable camera rig.
    pub fn new(cfg: TranslationConfig) -> Result<Self, RigError> {
        let rig = cfg.rig.as_ref().map(CameraRig::new).transpose()?;
        let cameras = rig.as_ref().map_or(0, CameraRig::cameras);
        let goal_rig = CameraRig::new(&RigConfig::any_picture())?;
        Ok(Self {
            cfg,
            rig,
            goal_rig,
            stats: CoreStats::default(),
            odom: None,
            images: vec![None; cameras],
            capture_pending: true,
            last_motion_seq: None,
            trail: BTreeMap::new(),
            believed: None,
            map_seen: false,
        })
    }

    /// [`GatewayCore::new`] from a robot profile.
    pub fn from_profile(profile: &RobotProfile) -> Result<Self, RigError> {
        Self::new(TranslationConfig::from_profile(profile))
    }

    /// The configuration.
    pub fn config(&self) -> &TranslationConfig {
        &self.cfg
    }

    /// The counters.
    pub fn stats(&self) -> &CoreStats {
        &self.stats
    }

    /// Whether the robot has a camera the gateway captures from.
    pub fn has_camera(&self) -> bool {
        self.rig.is_some()
    }

    /// Bytes of the largest panorama the configured camera gives (RGB), for the
    /// shared-memory pool; 0 without a camera.
    pub fn panorama_capacity(&self) -> usize {
        let n = self.rig.as_ref().map_or(0, CameraRig::cameras);
        self.cfg
            .rig
            .as_ref()
            .and_then(|r| r.image_size)
            .map_or(0, |(w, h)| w as usize * h as usize * 3 * n)
    }

    /// Whether a capture waits for its image.
    pub fn capture_pending(&self) -> bool {
        self.capture_pending
    }

    /// The newest odometry.
    pub fn odom(&self) -> Option<&Odom> {
        self.odom.as_ref()
    }

    fn reject(&mut self, channel: Channel, rejection: Rejection) -> Rejected {
        self.stats.rejected[channel.index()] += 1;
        let first_of_kind = self.stats.rejections.record(&rejection);
        Rejected {
            channel,
            rejection,
            first_of_kind,
        }
    }

    /// Translates a scan into `out` (every field written on success).
    pub fn on_scan(
        &mut self,
        ros: &LaserScan,
        now_ns: u64,
        out: &mut Scan,
    ) -> Result<ScanStats, Rejected> {
        match scan_into(ros, &self.cfg.scan, now_ns, out) {
            Ok(s) => {
                self.stats.scans += 1;
                self.stats.invalid_beams += s.invalid_beams as u64;
                self.stats.reversed_scans += u64::from(s.reversed);
                Ok(s)
            }
            Err(e) => Err(self.reject(Channel::Scan, e)),
        }
    }

    /// Translates odometry and keeps it (its yaw heads the next panorama); returns the
    /// capture it completes, if a capture was waiting only for the odometry.
    pub fn on_odom(
        &mut self,
        ros: &Odometry,
        now_ns: u64,
    ) -> Result<(Odom, Option<Capture>), Rejected> {
        let odom = translate_odom(ros, &self.cfg.odom, now_ns)
            .map_err(|e| self.reject(Channel::Odom, e))?;
        self.stats.odoms += 1;
        self.odom = Some(odom);
        let capture = self.try_capture(now_ns);
        Ok((odom, capture))
    }

    /// Number of cameras the gateway captures from (0 without a camera): the entries of
    /// `topics.cameras`, or 1 for a 360° camera on `topics.camera`.
    pub fn cameras(&self) -> usize {
        self.images.len()
    }

    /// Checks an image of camera `camera` (its index in `topics.cameras`; 0 for a 360°
    /// camera); returns the capture it completes, if one was pending: the capture takes
    /// each camera's newest image since the trigger, once every camera has sent one.
    pub fn on_image(
        &mut self,
        camera: usize,
        image: Image,
        now_ns: u64,
    ) -> Result<Option<Capture>, Rejected> {
        let Some(rig) = &self.rig else {
            return Ok(None);
        };
        if camera >= self.images.len() {
            let e = Rejection::Inconsistent {
                field: aifnav_messages::FieldName::new("Image"),
                value: camera as f64,
                reason: format!("camera index out of the {} configured", self.images.len()),
            };
            return Err(self.reject(Channel::Image, e));
        }
        // Checked on arrival, whether or not it is captured.
        if let Err(e) = rig.check(&image) {
            return Err(self.reject(Channel::Image, e));
        }
        self.stats.images += 1;
        if self.capture_pending {
            self.images[camera] = Some(image);
        }
        Ok(self.try_capture(now_ns))
    }

    /// A pending capture, if every camera's image and the odometry are there.
    fn try_capture(&mut self, now_ns: u64) -> Option<Capture> {
        if !self.capture_pending {
            return None;
        }
        let (rig, odom) = (self.rig.as_ref()?, self.odom?);
        let images: Option<Vec<&Image>> = self.images.iter().map(Option::as_ref).collect();
        match rig.plan(&images?, odom.yaw, now_ns) {
            Ok(plan) => {
                self.capture_pending = false;
                Some(Capture { plan })
            }
            Err(e) => {
                // Each image passed on arrival; what is new here is their joining (a
                // colour camera beside a mono one) or the odometry's yaw. Count it and wait
                // for new images.
                self.images.iter_mut().for_each(|i| *i = None);
                let _ = self.reject(Channel::Image, e);
                None
            }
        }
    }

    /// Writes the pixels of `capture` (from the image it was planned on) into `out`
    /// (exactly [`Capture::len`] bytes), then forgets the image.
    pub fn write_capture<O: crate::core::panorama::PixelSink + ?Sized>(
        &mut self,
        capture: &Capture,
        out: &mut O,
    ) -> Result<(), Rejected> {
        let images: Option<Vec<&Image>> = self.images.iter().map(Option::as_ref).collect();
        let r = match (&self.rig, images) {
            (Some(rig), Some(images)) => rig.write(&capture.plan, &images, out),
            _ => Err(Rejection::Inconsistent {
                field: aifnav_messages::FieldName::new("PanoramaHeader.payload"),
                value: out.len() as f64,
                reason: "no image to write the capture from".into(),
            }),
        };
        self.images.iter_mut().for_each(|i| *i = None);
        match r {
            Ok(()) => {
                self.stats.panoramas += 1;
                Ok(())
            }
            Err(e) => Err(self.reject(Channel::Image, e)),
        }
    }

    /// A motion result: one with a new sequence number makes the next image a capture
    /// (returns `true` then). Results from before the gateway started are passed to
    /// [`GatewayCore::seen_motion_result`] instead.
    pub fn on_motion_result(&mut self, m: &MotionResult) -> Result<bool, Rejected> {
        if let Err(e) = m.validate() {
            return Err(self.reject(Channel::MotionResult, e.into()));
        }
        if self.last_motion_seq == Some(m.seq) {
            return Ok(false);
        }
        self.last_motion_seq = Some(m.seq);
        self.capture_pending = true;
        self.stats.captures_triggered += 1;
        // Only images taken after the trigger make its capture.
        self.images.iter_mut().for_each(|i| *i = None);
        Ok(true)
    }

    /// The sequence number of the newest motion result seen.
    pub fn last_motion_seq(&self) -> Option<u64> {
        self.last_motion_seq
    }

    /// Records a motion result kept from before the start (iceoryx2 history): it triggers
    /// nothing (the start capture stands for it), but the same result again is not new.
    pub fn seen_motion_result(&mut self, m: &MotionResult) {
        if m.validate().is_ok() {
            self.last_motion_seq = Some(m.seq);
        }
    }

    /// Translates a goal pose from ROS (the odometry frame) into the goal service's
    /// request, an odometry-frame pose that inference carries into the agent's frame.
    pub fn on_goal_pose(&mut self, ros: &PoseStamped) -> Result<GoalRequest, Rejected> {
        let r = translate_goal_pose(ros, &self.cfg.goal_pose)
            .map_err(|e| self.reject(Channel::GoalPose, e))?;
        self.stats.goal_poses += 1;
        Ok(r)
    }

    /// Checks a goal picture from ROS, stamped `now_ns` on arrival: one 360°
    /// equirectangular image (left to right = clockwise, as a camera sees), `rgb8`, `bgr8`
    /// or `mono8`, of any size within [`PanoramaHeader`]'s limits, with the camera images'
    /// checks (the encoding, data of at least `height × step` bytes, a step of at least a
    /// row, a non-zero size, the stamp). Its heading is that of a picture whose centre
    /// looks the robot's way; perception tries every heading, so it does not matter. A
    /// malformed picture is rejected and counted under [`Channel::GoalImage`].
    pub fn on_goal_image(&mut self, image: &Image, now_ns: u64) -> Result<GoalPicture, Rejected> {
        let plan = self
            .goal_rig
            .plan(&[image], 0.0, now_ns)
            .map_err(|e| self.reject(Channel::GoalImage, e))?;
        self.stats.goal_images += 1;
        Ok(GoalPicture { plan })
    }

    /// Writes the pixels of `goal` (planned from `image`) into `out` (exactly
    /// [`GoalPicture::len`] bytes): flipped into the panorama's column order, BGR as RGB.
    pub fn write_goal_image<O: crate::core::panorama::PixelSink + ?Sized>(
        &mut self,
        goal: &GoalPicture,
        image: &Image,
        out: &mut O,
    ) -> Result<(), Rejected> {
        self.goal_rig
            .write(&goal.plan, &[image], out)
            .map_err(|e| self.reject(Channel::GoalImage, e))
    }

    /// Translates a velocity command (stamped `now_ns` when `TwistStamped`).
    pub fn on_cmd_vel(&mut self, cmd: &CmdVel, now_ns: u64) -> Result<RosCmdVel, Rejected> {
        let r = translate_cmd_vel(cmd, &self.cfg.cmd_vel, now_ns)
            .map_err(|e| self.reject(Channel::CmdVel, e))?;
        self.stats.cmd_vels += 1;
        Ok(r)
    }

    /// Zero velocity, in the configured message type (sent when the gateway stops).
    pub fn stop_command(&self, now_ns: u64) -> RosCmdVel {
        let zero = CmdVel::stop(aifnav_messages::StampChain::default());
        match translate_cmd_vel(&zero, &self.cfg.cmd_vel, now_ns) {
            Ok(r) => r,
            // Zero is finite: unreachable, but a stop must never fail.
            Err(_) => RosCmdVel::Twist(Default::default()),
        }
    }

    /// Translates a belief into the believed pose, and, while no map has arrived, the
    /// markers of the trail when it changed.
    pub fn on_belief(&mut self, b: &Belief, now_ns: u64) -> Result<BeliefOutputs, Rejected> {
        let pose =
            translate_belief(b, &self.cfg.pose).map_err(|e| self.reject(Channel::Belief, e))?;
        self.stats.poses += 1;
        let believed = b.most_likely().map(|(s, _)| s);
        if self.map_seen {
            return Ok(BeliefOutputs {
                pose,
                markers: None,
            });
        }
        let mut changed = believed != self.believed;
        if let Some(s) = believed
            && !self.trail.contains_key(&s)
        {
            if self.trail.len() < MAX_TRAIL_STATES {
                self.trail.insert(s, (b.x, b.y));
                changed = true;
            } else {
                self.stats.trail_overflow += 1;
            }
        }
        self.believed = believed;
        let markers = if changed {
            let view = MapView {
                states: self
                    .trail
                    .iter()
                    .map(|(&id, &(x, y))| StateView {
                        id,
                        x,
                        y,
                        status: StateStatus::Visited,
                        observation: None,
                    })
                    .collect(),
                edges: Vec::new(),
                believed: believed.filter(|s| self.trail.contains_key(s)),
            };
            let m = map_markers(&view, &self.cfg.markers, now_ns)
                .map_err(|e| self.reject(Channel::Belief, e))?;
            self.stats.marker_arrays += 1;
            Some(m)
        } else {
            None
        };
        Ok(BeliefOutputs { pose, markers })
    }

    /// Draws a map message (its header and records, as they arrive) for RViz, stamped
    /// `now_ns`: every state a sphere coloured by its observation (imagined ones smaller
    /// and translucent), every edge a line whose width grows with its probability, the
    /// believed state highlighted (see [`crate::core::markers`]). A map that fails its
    /// validation is rejected and counted.
    pub fn on_map(
        &mut self,
        header: &MapHeader,
        payload: &[u8],
        now_ns: u64,
    ) -> Result<MarkerArray, Rejected> {
        let map = CognitiveMap::decode(header, payload)
            .map_err(|e| self.reject(Channel::Map, e.into()))?;
        let view = map_view(&map);
        let markers = map_markers(&view, &self.cfg.markers, now_ns)
            .map_err(|e| self.reject(Channel::Map, e))?;
        self.stats.marker_arrays += 1;
        // The map replaces the trail (its DELETEALL clears the trail's markers).
        self.map_seen = true;
        self.trail.clear();
        if map.states.len() < map.total_states as usize
            || map.edges.len() < map.total_edges as usize
        {
            self.stats.partial_maps += 1;
        }
        Ok(markers)
    }
}

/// The drawing of a (validated) map message.
pub fn map_view(map: &CognitiveMap) -> MapView {
    MapView {
        states: map
            .states
            .iter()
            .map(|s| StateView {
                id: s.id,
                x: s.x,
                y: s.y,
                status: match s.status() {
                    Ok(MapStateStatus::Visited) => StateStatus::Visited,
                    // Validated: the only other code.
                    _ => StateStatus::Imagined,
                },
                observation: s.observation(),
            })
            .collect(),
        edges: map
            .edges
            .iter()
            .map(|e| EdgeView {
                from: e.from,
                to: e.to,
                probability: f64::from(e.probability),
            })
            .collect(),
        believed: map.believed,
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use aifnav_messages::{Goal, MotionOutcome, PixelEncoding, wrap_angle};

    use super::*;
    use crate::core::RejectKind;
    use crate::core::markers::NS_BELIEVED;
    use crate::ros::msg::builtin_interfaces::Time;
    use crate::ros::msg::geometry_msgs::Quaternion;
    use crate::ros::msg::std_msgs::Header;

    fn profile() -> RobotProfile {
        RobotProfile::from_toml_str(
            "name = \"t\"\n[camera]\npanoramic = true\nwidth = 16\nheight = 8\nmount_yaw = 0.25\n",
            "t.toml",
        )
        .unwrap()
    }

    fn header(frame: &str) -> Header {
        Header {
            stamp: Time {
                sec: 100,
                nanosec: 5,
            },
            frame_id: frame.into(),
        }
    }

    fn laser() -> LaserScan {
        let n = 8;
        let inc = std::f32::consts::TAU / n as f32;
        LaserScan {
            header: header("base_scan"),
            angle_min: 0.0,
            angle_max: inc * (n - 1) as f32,
            angle_increment: inc,
            range_min: 0.1,
            range_max: 5.0,
            ranges: vec![1.0; n],
            ..LaserScan::default()
        }
    }

    fn odometry(yaw: f64) -> Odometry {
        let mut o = Odometry {
            header: header("odom"),
            child_frame_id: "base_link".into(),
            ..Odometry::default()
        };
        o.pose.pose.orientation = Quaternion::from_yaw(yaw);
        o.pose.pose.position.x = 2.0;
        o
    }

    fn image(k: u8) -> Image {
        Image {
            header: header("camera"),
            height: 8,
            width: 16,
            encoding: "rgb8".into(),
            is_bigendian: 0,
            step: 48,
            data: vec![k; 48 * 8],
        }
    }

    fn motion(seq: u64) -> MotionResult {
        let goal = Goal {
            seq,
            ..Goal::default()
        };
        MotionResult::for_goal(&goal, MotionOutcome::Reached, (0.0, 0.0, 0.0), 1.0, 9)
    }

    fn capture(core: &mut GatewayCore, c: &Capture) -> Vec<u8> {
        let mut px = vec![0; c.len()];
        core.write_capture(c, &mut px).unwrap();
        px
    }

    #[test]
    fn the_profile_sets_frames_camera_and_command_type() {
        let mut p = profile();
        p.topics.cmd_vel_stamped = true;
        p.topics.base_frame = "base_footprint".into();
        let cfg = TranslationConfig::from_profile(&p);
        assert_eq!(cfg.odom.frame_id.as_deref(), Some("odom"));
        assert!(cfg.cmd_vel.stamped);
        assert_eq!(cfg.cmd_vel.frame_id, "base_footprint");
        assert_eq!(cfg.rig.as_ref().unwrap().image_size, Some((16, 8)));
        let core = GatewayCore::new(cfg).unwrap();
        assert!(core.has_camera());
        assert_eq!(core.panorama_capacity(), 16 * 8 * 3);
        let no_camera = GatewayCore::from_profile(&RobotProfile::default()).unwrap();
        assert!(!no_camera.has_camera());
        assert_eq!(no_camera.panorama_capacity(), 0);
        assert!(matches!(
            no_camera.stop_command(1),
            RosCmdVel::Twist(t) if t == Default::default()
        ));
    }

    #[test]
    fn scans_and_odometry_translate_and_malformed_ones_are_counted_once_per_kind() {
        let mut core = GatewayCore::from_profile(&profile()).unwrap();
        let mut out = Scan::default();
        let mut l = laser();
        l.ranges[2] = f32::NAN;
        core.on_scan(&l, 7, &mut out).unwrap();
        assert_eq!(out.ranges()[2], 0.0);
        assert_eq!(out.stamps.ingest_ns, 7);
        assert_eq!(core.stats().invalid_beams, 1);
        let bad = LaserScan {
            range_min: 9.0,
            ..laser()
        };
        let first = core.on_scan(&bad, 8, &mut out).unwrap_err();
        assert!(first.first_of_kind);
        assert_eq!(first.channel, Channel::Scan);
        assert_eq!(first.rejection.kind(), RejectKind::RangeOrder);
        let again = core.on_scan(&bad, 9, &mut out).unwrap_err();
        assert!(!again.first_of_kind);
        assert!(
            again
                .to_string()
                .starts_with("scan rejected: LaserScan.range_min")
        );
        let mut o = odometry(0.5);
        o.header.frame_id = "map".into();
        let e = core.on_odom(&o, 1).unwrap_err();
        assert_eq!(e.rejection.kind(), RejectKind::FrameMismatch);
        let (odom, cap) = core.on_odom(&odometry(0.5), 1).unwrap();
        assert!((odom.yaw - 0.5).abs() < 1e-12);
        assert!(cap.is_none(), "no image yet");
        let s = core.stats();
        assert_eq!((s.scans, s.odoms), (1, 1));
        assert_eq!(s.rejected(Channel::Scan), 2);
        assert_eq!(s.rejected(Channel::Odom), 1);
        assert_eq!(s.rejections.count(RejectKind::RangeOrder), 2);
        assert_eq!(s.rejections.total(), 3);
    }

    #[test]
    fn the_start_capture_waits_for_image_and_odometry_in_either_order() {
        // Image first.
        let mut core = GatewayCore::from_profile(&profile()).unwrap();
        assert!(core.capture_pending());
        assert!(core.on_image(0, image(1), 1).unwrap().is_none());
        let (_, cap) = core.on_odom(&odometry(1.0), 2).unwrap();
        let cap = cap.expect("the odometry completes the capture");
        let h = cap.header();
        assert_eq!((h.width, h.height), (16, 8));
        assert_eq!(h.encoding().unwrap(), PixelEncoding::Rgb8);
        // Heading = odometry yaw + camera mount yaw, as the simulator's.
        assert!(wrap_angle(h.heading - 1.25).abs() < 1e-12, "{}", h.heading);
        assert_eq!(h.stamps.sensor_ns, 100_000_000_005);
        assert_eq!(h.stamps.ingest_ns, 2);
        assert_eq!(capture(&mut core, &cap), vec![1; 16 * 8 * 3]);
        assert!(!core.capture_pending());
        // Later images are checked, not captured.
        assert!(core.on_image(0, image(2), 3).unwrap().is_none());
        assert_eq!(core.stats().images, 2);
        assert_eq!(core.stats().panoramas, 1);

        // Odometry first.
        let mut core = GatewayCore::from_profile(&profile()).unwrap();
        assert!(core.on_odom(&odometry(0.0), 1).unwrap().1.is_none());
        let cap = core.on_image(0, image(3), 2).unwrap().expect("capture");
        assert_eq!(capture(&mut core, &cap)[0], 3);
    }

    #[test]
    fn a_new_motion_result_captures_the_next_image() {
        let mut core = GatewayCore::from_profile(&profile()).unwrap();
        core.seen_motion_result(&motion(4));
        core.on_odom(&odometry(0.0), 1).unwrap();
        let cap = core.on_image(0, image(1), 2).unwrap().unwrap();
        capture(&mut core, &cap);
        // A result seen before the start is not new.
        assert!(!core.on_motion_result(&motion(4)).unwrap());
        assert!(core.on_image(0, image(2), 3).unwrap().is_none());
        // A new one: the image received before it is not its capture, the next one is.
        assert!(core.on_motion_result(&motion(5)).unwrap());
        assert!(core.capture_pending());
        assert_eq!(core.stats().captures_triggered, 1);
        assert!(!core.on_motion_result(&motion(5)).unwrap());
        let cap = core
            .on_image(0, image(7), 4)
            .unwrap()
            .expect("capture after the trigger");
        assert_eq!(capture(&mut core, &cap)[0], 7);
        let e = core.on_motion_result(&MotionResult::default()).unwrap_err();
        assert_eq!(e.channel, Channel::MotionResult);
        assert_eq!(e.rejection.kind(), RejectKind::Message);
    }

    #[test]
    fn a_camera_rig_joins_each_cameras_newest_image_after_the_trigger_in_yaw_order() {
        // Camera 0 looks left, camera 1 right: the panorama starts with camera 1.
        let p = RobotProfile::from_toml_str(
            "name = \"rig\"\n[camera]\npanoramic = true\nwidth = 16\nheight = 8\n\
             mount_yaws = [1.5707963267948966, -1.5707963267948966]\n\
             [topics]\ncameras = [\"/left/image_raw\", \"/right/image_raw\"]\n",
            "rig.toml",
        )
        .unwrap();
        let mut core = GatewayCore::from_profile(&p).unwrap();
        assert_eq!(core.cameras(), 2);
        assert_eq!(core.panorama_capacity(), 2 * 16 * 8 * 3);
        let halves = |px: &[u8]| (px[0], px[16 * 3], px[32 * 3 * 8 - 1]);
        core.on_odom(&odometry(0.0), 1).unwrap();
        assert!(
            core.on_image(1, image(5), 2).unwrap().is_none(),
            "camera 0 missing"
        );
        let cap = core
            .on_image(0, image(3), 3)
            .unwrap()
            .expect("both cameras in");
        let h = cap.header();
        assert_eq!((h.width, h.height), (32, 8));
        assert!(
            wrap_angle(h.heading - (-PI + PI / 32.0)).abs() < 1e-12,
            "{}",
            h.heading
        );
        assert_eq!(halves(&capture(&mut core, &cap)), (5, 3, 3));

        // After a trigger: each camera's newest image since it.
        assert!(
            core.on_image(1, image(1), 4).unwrap().is_none(),
            "before the trigger"
        );
        assert!(core.on_motion_result(&motion(1)).unwrap());
        assert!(core.on_image(0, image(7), 5).unwrap().is_none());
        assert!(core.on_image(0, image(8), 6).unwrap().is_none());
        let cap = core.on_image(1, image(9), 7).unwrap().expect("capture");
        assert_eq!(halves(&capture(&mut core, &cap)), (9, 8, 8));

        // A camera the profile does not have.
        let e = core.on_image(2, image(1), 8).unwrap_err();
        assert_eq!(e.rejection.kind(), RejectKind::Inconsistent);
        // A mono camera beside a colour one cannot be joined: counted, and the capture waits
        // for new images.
        assert!(core.on_motion_result(&motion(2)).unwrap());
        let mono = Image {
            encoding: "mono8".into(),
            step: 16,
            data: vec![4; 16 * 8],
            ..image(0)
        };
        assert!(core.on_image(0, mono, 9).unwrap().is_none());
        let before = core.stats().rejected(Channel::Image);
        assert!(core.on_image(1, image(2), 10).unwrap().is_none());
        assert_eq!(core.stats().rejected(Channel::Image), before + 1);
        assert!(core.capture_pending());
        assert!(
            core.on_image(1, image(2), 11).unwrap().is_none(),
            "camera 0 dropped"
        );
        let cap = core.on_image(0, image(6), 12).unwrap().expect("capture");
        assert_eq!(halves(&capture(&mut core, &cap)), (2, 6, 6));
        assert_eq!(core.stats().panoramas, 3);
    }

    #[test]
    fn malformed_images_are_counted_and_never_captured() {
        let mut core = GatewayCore::from_profile(&profile()).unwrap();
        core.on_odom(&odometry(0.0), 1).unwrap();
        let mut short = image(1);
        short.data.truncate(10);
        let e = core.on_image(0, short, 2).unwrap_err();
        assert_eq!(e.rejection.kind(), RejectKind::ShortImageData);
        let mut yuv = image(1);
        yuv.encoding = "yuv422".into();
        let e = core.on_image(0, yuv, 2).unwrap_err();
        assert_eq!(e.rejection.kind(), RejectKind::UnknownEncoding);
        assert!(e.first_of_kind);
        let mut wide = image(1);
        wide.width = 32;
        assert_eq!(
            core.on_image(0, wide, 2).unwrap_err().rejection.kind(),
            RejectKind::SizeMismatch
        );
        assert!(core.capture_pending());
        assert_eq!(core.stats().rejected(Channel::Image), 3);
        let cap = core
            .on_image(0, image(9), 3)
            .unwrap()
            .expect("a good image");
        assert_eq!(capture(&mut core, &cap)[5], 9);
    }

    /// A `w x h` picture in `enc` whose pixel `(row, col)` is `[row, col, 7]` (colour) or
    /// `row * 16 + col` (mono), with `pad` bytes of `0xEE` after each row, from a goal
    /// camera.
    fn picture(w: u32, h: u32, enc: &str, pad: u32) -> Image {
        Image {
            header: header("goal_camera"),
            ..crate::core::panorama::tests::image(w, h, enc, 7, pad)
        }
    }

    fn goal_pixels(core: &mut GatewayCore, g: &GoalPicture, img: &Image) -> Vec<u8> {
        let mut px = vec![0; g.len()];
        core.write_goal_image(g, img, &mut px).unwrap();
        px
    }

    #[test]
    fn goal_pictures_of_any_size_become_flipped_panoramas_and_malformed_ones_are_counted() {
        // A robot without a camera still takes goal pictures, of a size of their own.
        let mut core = GatewayCore::from_profile(&RobotProfile::default()).unwrap();
        let img = picture(5, 3, "bgr8", 2);
        let g = core.on_goal_image(&img, 42).unwrap();
        let h = g.header();
        assert_eq!((h.width, h.height), (5, 3));
        assert_eq!(h.encoding().unwrap(), PixelEncoding::Rgb8);
        assert_eq!(
            (h.stamps.sensor_ns, h.stamps.ingest_ns),
            (100_000_000_005, 42)
        );
        assert!(h.heading.is_finite());
        assert_eq!(g.len(), 5 * 3 * 3);
        let px = goal_pixels(&mut core, &g, &img);
        h.validate_payload(px.len()).unwrap();
        // Each row reversed (column 0 is the picture's rightmost), BGR [r, c, 7] as RGB
        // [7, c, r], the row padding dropped.
        let want: Vec<u8> = (0..3u8)
            .flat_map(|r| (0..5u8).rev().flat_map(move |c| [7, c, r]))
            .collect();
        assert_eq!(px, want);
        let mono = picture(4, 2, "mono8", 0);
        let g = core.on_goal_image(&mono, 43).unwrap();
        assert_eq!(g.header().encoding().unwrap(), PixelEncoding::Mono8);
        assert_eq!(
            goal_pixels(&mut core, &g, &mono),
            vec![3, 2, 1, 0, 19, 18, 17, 16]
        );
        let rgb = picture(2, 1, "rgb8", 0);
        let g = core.on_goal_image(&rgb, 44).unwrap();
        assert_eq!(goal_pixels(&mut core, &g, &rgb), vec![0, 1, 7, 0, 0, 7]);
        assert_eq!(core.stats().goal_images, 3);

        // Malformed: each rejected, counted under its own channel, logged once per kind.
        let good = || picture(5, 3, "rgb8", 0);
        let mut short = good();
        short.data.truncate(44);
        let mut short_step = good();
        short_step.step = 14;
        let mut zero_width = good();
        zero_width.width = 0;
        let mut zero_height = good();
        zero_height.height = 0;
        let mut bad_stamp = good();
        bad_stamp.header.stamp.nanosec = 1_000_000_000;
        let wide = picture(PanoramaHeader::MAX_WIDTH + 1, 1, "mono8", 0);
        let tall = picture(1, PanoramaHeader::MAX_HEIGHT + 1, "mono8", 0);
        let bad = [
            (picture(5, 3, "yuv422", 0), RejectKind::UnknownEncoding),
            (picture(5, 3, "rgba8", 0), RejectKind::UnknownEncoding),
            (short, RejectKind::ShortImageData),
            (short_step, RejectKind::ShortImageData),
            (zero_width, RejectKind::SizeMismatch),
            (zero_height, RejectKind::SizeMismatch),
            (bad_stamp, RejectKind::BadStamp),
            (wide, RejectKind::OverCapacity),
            (tall, RejectKind::Message),
        ];
        let mut seen = std::collections::BTreeSet::new();
        for (img, kind) in &bad {
            let e = core.on_goal_image(img, 50).unwrap_err();
            assert_eq!(e.channel, Channel::GoalImage);
            assert_eq!(e.rejection.kind(), *kind, "{e}");
            assert_eq!(e.first_of_kind, seen.insert(*kind), "{e}");
            assert!(e.to_string().starts_with("goal_image rejected: "), "{e}");
        }
        let s = core.stats();
        assert_eq!(s.rejected(Channel::GoalImage), bad.len() as u64);
        assert_eq!(s.rejections.count(RejectKind::UnknownEncoding), 2);
        assert_eq!(s.rejections.count(RejectKind::ShortImageData), 2);
        assert_eq!(s.rejections.count(RejectKind::SizeMismatch), 2);
        assert_eq!(s.rejected(Channel::Image), 0);
        assert_eq!((s.goal_images, s.images, s.panoramas), (3, 0, 0));
        // A buffer of the wrong size is refused, not overrun.
        let g = core.on_goal_image(&img, 51).unwrap();
        let e = core
            .write_goal_image(&g, &img, &mut vec![0; g.len() - 1])
            .unwrap_err();
        assert_eq!(e.channel, Channel::GoalImage);
        assert_eq!(e.rejection.kind(), RejectKind::Inconsistent);
    }

    #[test]
    fn goal_pictures_leave_the_camera_capture_alone() {
        let mut core = GatewayCore::from_profile(&profile()).unwrap();
        core.on_odom(&odometry(0.0), 1).unwrap();
        // Any size, not the camera's 16 x 8; it is no capture.
        let g = core.on_goal_image(&picture(32, 4, "rgb8", 0), 2).unwrap();
        assert_eq!((g.header().width, g.header().height), (32, 4));
        assert!(core.capture_pending());
        let cap = core
            .on_image(0, image(5), 3)
            .unwrap()
            .expect("the camera's capture");
        assert_eq!(capture(&mut core, &cap)[0], 5);
        assert_eq!((core.stats().goal_images, core.stats().panoramas), (1, 1));
    }

    #[test]
    fn commands_and_beliefs() {
        let mut p = profile();
        p.topics.cmd_vel_stamped = true;
        let mut core = GatewayCore::from_profile(&p).unwrap();
        let cmd = CmdVel::new(Default::default(), 0.2, -0.1);
        let RosCmdVel::Stamped(s) = core.on_cmd_vel(&cmd, 2_000_000_003).unwrap() else {
            panic!("stamped");
        };
        assert_eq!(s.header.stamp, Time { sec: 2, nanosec: 3 });
        assert_eq!((s.twist.linear.x, s.twist.angular.z), (0.2, -0.1));
        let nan = CmdVel::new(Default::default(), f64::NAN, 0.0);
        assert_eq!(
            core.on_cmd_vel(&nan, 1).unwrap_err().channel,
            Channel::CmdVel
        );

        let mut b = Belief {
            x: 1.0,
            y: 2.0,
            yaw: PI / 2.0,
            state_count: 3,
            ..Belief::default()
        };
        b.set_top([(1, 0.9)]);
        let out = core.on_belief(&b, 10).unwrap();
        assert_eq!(out.pose.pose.pose.position.x, 1.0);
        assert_eq!(out.pose.header.frame_id, "odom");
        let m = out.markers.expect("a new state is drawn");
        assert!(m.markers.iter().any(|m| m.ns == NS_BELIEVED));
        // Same state again: nothing new to draw.
        b.x = 1.1;
        assert!(core.on_belief(&b, 11).unwrap().markers.is_none());
        // Another state: both drawn, at their first believed poses.
        b.set_top([(2, 0.8), (1, 0.1)]);
        b.x = 3.0;
        assert!(core.on_belief(&b, 12).unwrap().markers.is_some());
        assert_eq!(core.trail.get(&1), Some(&(1.0, 2.0)));
        assert_eq!(core.trail.get(&2), Some(&(3.0, 2.0)));
        assert_eq!(core.stats().marker_arrays, 2);
        assert_eq!(core.stats().poses, 3);
        b.yaw = f64::NAN;
        assert_eq!(core.on_belief(&b, 13).unwrap_err().channel, Channel::Belief);

        // Once a map arrives it is drawn instead: beliefs give the pose only.
        let map = map_message();
        core.on_map(&map.header(), &map.payload(), 14).unwrap();
        assert!(core.trail.is_empty());
        b.yaw = 0.0;
        b.set_top([(0, 0.9)]);
        let out = core.on_belief(&b, 15).unwrap();
        assert!(out.markers.is_none(), "a new believed state draws no trail");
        assert_eq!(core.stats().marker_arrays, 3);
    }

    /// A map message of two visited states and an imagined one, two edges, the second
    /// visited state believed.
    fn map_message() -> CognitiveMap {
        use MapStateStatus::{Imagined, Visited};
        use aifnav_messages::{MapEdge, MapState};
        CognitiveMap {
            step: 9,
            believed: Some(5),
            total_states: 8,
            total_edges: 2,
            edge_floor: 0.05,
            states: vec![
                MapState::new(2, Visited, Some(0), 0.0, 1.0),
                MapState::new(5, Visited, Some(1), 1.0, 1.0),
                MapState::new(7, Imagined, None, 2.0, 1.0),
            ],
            edges: vec![MapEdge::new(2, 5, 0.8), MapEdge::new(5, 7, 0.2)],
            ..CognitiveMap::default()
        }
    }

    #[test]
    fn a_map_message_becomes_markers_with_imagined_states_and_edges() {
        use crate::core::markers::{NS_EDGES, NS_STATES};
        use crate::ros::msg::visualization_msgs::Marker;
        let mut p = profile();
        p.topics.odom_frame = "odom_combined".into();
        let mut core = GatewayCore::from_profile(&p).unwrap();
        let map = map_message();
        let m = core
            .on_map(&map.header(), &map.payload(), 3_000_000_000)
            .unwrap()
            .markers;
        assert_eq!(m[0].action, Marker::DELETEALL);
        let states: Vec<_> = m.iter().filter(|k| k.ns == NS_STATES).collect();
        assert_eq!(
            states.iter().map(|k| k.id).collect::<Vec<_>>(),
            vec![2, 5, 7]
        );
        assert!(states.iter().all(|k| k.r#type == Marker::SPHERE));
        // Visited opaque, imagined translucent and smaller.
        assert_eq!((states[0].color.a, states[1].color.a), (1.0, 1.0));
        assert!(states[2].color.a < 1.0 && states[2].scale.x < states[1].scale.x);
        assert_eq!(states[2].pose.position.x, 2.0);
        let edges: Vec<_> = m.iter().filter(|k| k.ns == NS_EDGES).collect();
        assert_eq!(edges.len(), 2);
        assert!(edges[0].scale.x > edges[1].scale.x, "width by probability");
        assert_eq!(
            (edges[1].points[0].x, edges[1].points[1].x),
            (1.0, 2.0),
            "from state 5 to state 7"
        );
        let believed = m.iter().find(|k| k.ns == NS_BELIEVED).unwrap();
        assert_eq!(believed.pose.position.x, 1.0);
        assert!(
            m.iter()
                .all(|k| k.header.frame_id == "odom_combined" && k.header.stamp.sec == 3)
        );
        assert_eq!(core.stats().marker_arrays, 1);
        assert_eq!(core.stats().partial_maps, 1, "8 states in the whole map");

        // A map that breaks its contract draws nothing and is counted.
        let mut bad = map_message();
        bad.edges[1].to = 6;
        let e = core.on_map(&bad.header(), &bad.payload(), 0).unwrap_err();
        assert_eq!(e.channel, Channel::Map);
        assert_eq!(
            e.rejection.field(),
            aifnav_messages::FieldName::at("MapEdge.to", 1)
        );
        let short = map.payload();
        let e = core
            .on_map(&map.header(), &short[..short.len() - 16], 0)
            .unwrap_err();
        assert_eq!(e.rejection.kind(), RejectKind::Message);
        assert_eq!(
            e.rejection.field(),
            aifnav_messages::FieldName::new("MapHeader.payload")
        );
        assert_eq!(core.stats().rejected(Channel::Map), 2);
        assert_eq!(core.stats().marker_arrays, 1);
    }

    #[test]
    fn goal_poses_in_the_odometry_frame_become_requests_with_the_profile_radius() {
        let mut p = profile();
        p.topics.odom_frame = "odom_combined".into();
        p.topics.goal_radius = 0.3;
        let mut core = GatewayCore::from_profile(&p).unwrap();
        let mut g = PoseStamped {
            header: header("odom_combined"),
            ..PoseStamped::default()
        };
        g.pose.position.x = 4.0;
        g.pose.position.y = -2.0;
        g.pose.orientation = Quaternion::from_yaw(2.0);
        assert_eq!(
            core.on_goal_pose(&g).unwrap(),
            GoalRequest::odometry_pose(4.0, -2.0, 0.3)
        );
        g.header.frame_id = "odom".into();
        let e = core.on_goal_pose(&g).unwrap_err();
        assert_eq!(e.channel, Channel::GoalPose);
        assert_eq!(e.rejection.kind(), RejectKind::FrameMismatch);
        assert!(e.first_of_kind);
        assert!(!core.on_goal_pose(&g).unwrap_err().first_of_kind);
        g.header.frame_id = "odom_combined".into();
        g.pose.position.x = f64::NAN;
        assert_eq!(
            core.on_goal_pose(&g).unwrap_err().rejection.kind(),
            RejectKind::NotFinite
        );
        let s = core.stats();
        assert_eq!((s.goal_poses, s.rejected(Channel::GoalPose)), (1, 3));
    }

    /// A goal stays in the odometry frame whatever the agent believes: inference, which
    /// holds the belief of its latest step, carries it into the agent's frame (the
    /// gateway does not think; a belief it kept could be a step old).
    #[test]
    fn goal_poses_go_to_inference_in_the_odometry_frame_whatever_the_belief() {
        let p = profile();
        let mut core = GatewayCore::from_profile(&p).unwrap();
        let b = Belief {
            x: 5.0,
            y: 5.0,
            odom_x: 1.0,
            odom_y: 0.0,
            heading_offset: std::f64::consts::FRAC_PI_2,
            ..Belief::default()
        };
        core.on_belief(&b, 10).unwrap();
        let mut g = PoseStamped {
            header: header(&p.topics.odom_frame),
            ..PoseStamped::default()
        };
        g.pose.position.x = 1.0;
        g.pose.position.y = 1.0;
        g.pose.orientation = Quaternion::from_yaw(0.0);
        let r = core.on_goal_pose(&g).unwrap();
        assert_eq!(
            r,
            GoalRequest::odometry_pose(1.0, 1.0, p.topics.goal_radius)
        );
    }
}
