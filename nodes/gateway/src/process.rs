//! The gateway **process**: a [`GatewayCore`] between ROS 2 (ros2-client over RustDDS) and
//! the stack's iceoryx2 services. To perception, inference and control it is the simulator:
//! it publishes `odom`, `scan` and `panorama` on the same services with the same message
//! types, and takes `cmd_vel`; it also takes `motion_result` (the capture trigger, see
//! [`crate::adapter`]), `belief` (the believed pose) and `map` (inference's cognitive map,
//! drawn as markers for RViz).
//!
//! # ROS 2 side
//! Node `aifnav_gateway` (`--node-name`) on DDS domain `--ros-domain-id`, else
//! `ROS_DOMAIN_ID`, else 0. Topic names and QoS come from the robot profile's `[topics]`
//! (`[topics.qos]`): it subscribes `topics.scan` (`sensor_msgs/LaserScan`), `topics.odom`
//! (`nav_msgs/Odometry`) and, when `camera.panoramic`, `topics.camera`
//! (`sensor_msgs/Image`: `rgb8`, `bgr8` or `mono8`), or every camera of a rig on
//! `topics.cameras` (one image of each, joined in the order of `camera.mount_yaws`, makes
//! the panorama; see [`crate::adapter`]); it publishes `topics.cmd_vel`
//! (`geometry_msgs/Twist`, or `TwistStamped` with `topics.cmd_vel_stamped`), `topics.pose`
//! (`geometry_msgs/PoseWithCovarianceStamped`) and `topics.markers`
//! (`visualization_msgs/MarkerArray`, transient-local by default: one array per map
//! message, states, edges and the believed state; until a map arrives, the trail of
//! believed states). It subscribes
//! `topics.goal_pose` (`geometry_msgs/PoseStamped`, in `topics.odom_frame`) and asks
//! inference for that goal through the stack's goal service (on a thread of its own, see
//! [`GoalForwarder`]); inference's reply is logged and counted ([`GoalStats`]). It
//! subscribes `topics.goal_image` (`sensor_msgs/Image`: a 360° equirectangular goal
//! picture, `rgb8`, `bgr8` or `mono8`, any size, facing any way) and publishes each
//! picture that passes the checks on the stack's `goal_image` topic, where perception
//! matches it to a stored view and asks inference for that view (as `aifnav goal --image`
//! does). The publisher starts with room for the camera's panorama and its shared memory
//! grows (by powers of two) for a larger picture.
//!
//! # One loop, no polling
//! The loop blocks in an iceoryx2 WaitSet, like every node. The DDS subscriptions are
//! registered in a mio `Poll` whose epoll descriptor is attached to the same WaitSet
//! (epoll is readable while a registered subscription has news), so one thread waits on
//! both sides at once. A thread that follows ros2-client's discovery events wakes the loop
//! through the same `Poll` (a `Waker`), so matched publishers and subscribers are logged
//! when they appear, and so does [`GatewayHandle::stop`].
//!
//! # Bad input
//! Every ROS message goes through the core's validation; a rejected one is counted per
//! channel and per kind and logged the first time its kind is seen (later ones at debug
//! level). A message that does not even decode (bad CDR) is counted as a read error, logged
//! once per topic. Nothing a message carries stops the node.
//!
//! # Signals and readiness
//! SIGINT / SIGTERM end the loop cleanly (exit 0): they are blocked in every thread the
//! DDS side starts, so they interrupt the loop's wait. Started by systemd
//! (`NOTIFY_SOCKET`) the node says `READY=1` once its ports are open and feeds the
//! watchdog from its loop. On the way out it sends one zero velocity command if it has
//! forwarded any.

use std::collections::BTreeSet;
use std::os::fd::AsRawFd;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, PoisonError, mpsc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use aifnav_config::{
    ControlBackend, QosDurability, QosReliability, RobotProfile, RosServiceMapping, TopicQos,
};
use aifnav_messages::{
    Belief, CmdVel, Goal, GoalReply, GoalRequest, MotionResult, Odom, Scan, ServiceNames, Topic,
};
use aifnav_runtime::now_ns;
use aifnav_transport::{
    Bus, Flow, GoalRequestError, IpcError, LoopExit, MapSub, PanoramaPub, Pub, Sub, WaitSetFailure,
    run_loop, waitset,
};
use clap::Parser;
use iceoryx2_bb_posix::file_descriptor::{FileDescriptor, FileDescriptorBased};
use iceoryx2_bb_posix::file_descriptor_set::SynchronousMultiplexing;
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token, Waker};
use ros2_client::names::NameError;
use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::{
    Context, ContextOptions, CreateError, MessageInfo, MessageTypeName, Name, Node,
    NodeCreateError, NodeName, NodeOptions, Publisher, QosProfile, ServiceMapping, Subscription,
};
use serde::Serialize;

use crate::adapter::{Capture, Channel, CoreStats, GatewayCore, Rejected};
use crate::core::cmd_vel::RosCmdVel;
use crate::core::nav2::{Nav2Command, Nav2Config, Nav2Tracker};
use crate::core::panorama::RigError;
use crate::nav2_action::{ActionEvent, Nav2Action};
use crate::ros::Distro;
use crate::ros::msg::RosMessage;
use crate::ros::msg::geometry_msgs::{PoseStamped, PoseWithCovarianceStamped, Twist, TwistStamped};
use crate::ros::msg::nav_msgs::Odometry;
use crate::ros::msg::sensor_msgs::{Image, LaserScan};
use crate::ros::msg::visualization_msgs::MarkerArray;

/// The ROS node name by default.
pub const DEFAULT_NODE_NAME: &str = "aifnav_gateway";
/// Largest `ROS_DOMAIN_ID` (ROS 2 on Linux: the DDS ports of larger ids overflow).
pub const MAX_DOMAIN_ID: u16 = 232;
/// Samples taken from one subscription per wake-up before the others get their turn (the
/// loop wakes itself to come back).
const TAKE_LIMIT: usize = 256;
/// How long the zero command of the shutdown is given to leave.
const SHUTDOWN_LINGER: Duration = Duration::from_millis(100);
/// How long the shutdown waits for the DDS threads.
const THREAD_JOIN_TIMEOUT: Duration = Duration::from_secs(3);

const TOKEN_SCAN: Token = Token(0);
const TOKEN_ODOM: Token = Token(1);
const TOKEN_CAMERA: Token = Token(2);
const TOKEN_WAKE: Token = Token(3);
const TOKEN_GOAL_POSE: Token = Token(4);
const TOKEN_GOAL_IMAGE: Token = Token(5);
/// How long the goal thread waits for inference's reply to one request.
const GOAL_REPLY_TIMEOUT: Duration = Duration::from_secs(5);
/// How often the loop polls Nav2's action (its replies are not in the DDS poll) and a STAY
/// goal's dwell in Nav2 mode.
const NAV2_TICK: Duration = Duration::from_millis(20);

/// Why the gateway cannot run.
#[derive(Debug, thiserror::Error)]
pub enum GatewayError {
    /// `--prefix` or `--robot`.
    #[error(transparent)]
    Args(#[from] aifnav_runtime::StackArgsError),
    /// `ROS_DOMAIN_ID` / `--ros-domain-id`.
    #[error("ROS_DOMAIN_ID = {value:?}: {reason}")]
    DomainId {
        /// The value given.
        value: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The profile's camera cannot be a panorama.
    #[error("camera: {0}")]
    Rig(#[from] RigError),
    /// A ROS name from the profile (or `--node-name`) that ros2-client refuses.
    #[error("{field} = {name:?}: not a ROS name ros2-client takes: {source}")]
    Name {
        /// Where the name comes from.
        field: &'static str,
        /// The name.
        name: String,
        /// ros2-client's reason.
        #[source]
        source: NameError,
    },
    /// Creating the ROS node failed.
    #[error("cannot create the ROS node: {0}")]
    Node(#[source] NodeCreateError),
    /// Creating a DDS entity failed.
    #[error("cannot {what}: {source}")]
    Ros {
        /// What was being created.
        what: String,
        /// ros2-client's error.
        #[source]
        source: CreateError,
    },
    /// The DDS poll (or its waker) failed.
    #[error("DDS poll: {0}")]
    Poll(#[source] std::io::Error),
    /// A thread could not be started.
    #[error("cannot start thread {name}: {source}")]
    Thread {
        /// The thread.
        name: &'static str,
        /// The OS's reason.
        #[source]
        source: std::io::Error,
    },
    /// The iceoryx2 side.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// The WaitSet failed.
    #[error("waitset: {0}")]
    WaitSet(#[source] WaitSetFailure),
    /// The DDS poll has no file descriptor to attach to the WaitSet.
    #[error("waitset: the DDS poll has no valid file descriptor")]
    NoDdsDescriptor,
    /// The goal thread ended before it opened the goal service.
    #[error("waitset: the goal thread ended before it opened the goal service")]
    GoalThreadEnded,
}

/// The command line of `aifnav-gateway` / `aifnav node gateway`.
#[derive(Debug, Parser)]
#[command(
    name = "aifnav-gateway",
    version,
    about = "aifnav gateway node: a ROS 2 robot (DDS) in place of the simulator on the stack's iceoryx2 services"
)]
pub struct Args {
    #[command(flatten)]
    pub stack: aifnav_runtime::StackArgs,
    /// DDS domain of the robot's ROS 2 graph (default: $ROS_DOMAIN_ID, else 0).
    #[arg(long)]
    pub ros_domain_id: Option<u16>,
    /// Name of the gateway's ROS node.
    #[arg(long, default_value = DEFAULT_NODE_NAME)]
    pub node_name: String,
    /// On the way out, write the run's counters ([`GatewayCounters`]) as JSON here.
    #[arg(long, value_name = "FILE")]
    pub stats_file: Option<std::path::PathBuf>,
}

/// The counters a run writes with `--stats-file` (what came in over DDS, what went out).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct GatewayCounters {
    /// LaserScans translated and published.
    pub scans: u64,
    /// Odometry messages translated and published.
    pub odoms: u64,
    /// Camera images that passed the checks.
    pub images: u64,
    /// Captures published as panoramas.
    pub panoramas: u64,
    /// Commands sent on `topics.cmd_vel`.
    pub cmd_vels: u64,
    /// Commands not forwarded because Nav2 drives.
    pub cmd_vels_dropped: u64,
    /// ROS messages rejected by the checks.
    pub rejected: u64,
    /// ROS samples that did not decode.
    pub ros_read_errors: u64,
    /// ROS publishes that failed.
    pub ros_write_errors: u64,
    /// iceoryx2 errors.
    pub ipc_errors: u64,
    /// Nav2 mode: stack goals sent to `navigate_to_pose`.
    pub nav2_goals: u64,
    /// Nav2 mode: goals the server accepted.
    pub nav2_accepted: u64,
    /// Nav2 mode: feedback messages.
    pub nav2_feedbacks: u64,
    /// Nav2 mode: results received.
    pub nav2_results: u64,
    /// Nav2 mode: motion results published.
    pub nav2_motion_results: u64,
    /// Nav2 mode: results that carried a Nav2 error code.
    pub nav2_result_errors: u64,
}

impl From<&GatewayStats> for GatewayCounters {
    fn from(s: &GatewayStats) -> Self {
        let c = &s.core;
        Self {
            scans: c.scans,
            odoms: c.odoms,
            images: c.images,
            panoramas: c.panoramas,
            cmd_vels: c.cmd_vels,
            cmd_vels_dropped: s.cmd_vels_dropped,
            rejected: c.rejections.total(),
            ros_read_errors: s.ros_read_errors,
            ros_write_errors: s.ros_write_errors,
            ipc_errors: s.ipc_errors,
            nav2_goals: s.nav2.goals,
            nav2_accepted: s.nav2.accepted,
            nav2_feedbacks: s.nav2.feedbacks,
            nav2_results: s.nav2.results,
            nav2_motion_results: s.nav2.motion_results,
            nav2_result_errors: s.nav2.result_errors,
        }
    }
}

/// Writes `value` as pretty JSON to `path` (a node's `--stats-file`).
pub fn write_stats_file<T: Serialize>(path: &std::path::Path, value: &T) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(std::io::Error::other)?;
    std::fs::write(path, text + "\n")
}

/// Everything a run needs.
#[derive(Debug, Clone, PartialEq)]
pub struct GatewayConfig {
    /// The stack's iceoryx2 service names.
    pub names: ServiceNames,
    /// The robot: topic names, QoS, frames, camera.
    pub profile: RobotProfile,
    /// DDS domain.
    pub domain_id: u16,
    /// ROS node name.
    pub node_name: String,
}

impl GatewayConfig {
    /// The stack's names and the profile from the arguments, the domain from
    /// `--ros-domain-id` or the environment.
    pub fn from_args(args: &Args) -> Result<Self, GatewayError> {
        let (names, profile) = args.stack.resolve()?;
        let domain_id = match args.ros_domain_id {
            Some(d) => check_domain_id(d, &d.to_string())?,
            None => domain_id_from_env(std::env::var("ROS_DOMAIN_ID").ok().as_deref())?,
        };
        Ok(Self {
            names,
            profile,
            domain_id,
            node_name: args.node_name.clone(),
        })
    }
}

fn check_domain_id(d: u16, value: &str) -> Result<u16, GatewayError> {
    if d <= MAX_DOMAIN_ID {
        Ok(d)
    } else {
        Err(GatewayError::DomainId {
            value: value.to_owned(),
            reason: format!("must be between 0 and {MAX_DOMAIN_ID}"),
        })
    }
}

/// The DDS domain a `ROS_DOMAIN_ID` value names: unset or empty is 0 (as in ROS 2).
pub fn domain_id_from_env(value: Option<&str>) -> Result<u16, GatewayError> {
    let Some(v) = value.map(str::trim).filter(|v| !v.is_empty()) else {
        return Ok(0);
    };
    let d = v.parse::<u16>().map_err(|e| GatewayError::DomainId {
        value: v.to_owned(),
        reason: format!("not a domain number: {e}"),
    })?;
    check_domain_id(d, v)
}

/// How many remote endpoints each of the gateway's ROS endpoints has matched.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Matched {
    /// Publishers of `topics.scan`.
    pub scan_publishers: usize,
    /// Publishers of `topics.odom`.
    pub odom_publishers: usize,
    /// Publishers of `topics.camera`, or of the least matched of `topics.cameras` (0
    /// without a camera).
    pub camera_publishers: usize,
    /// Subscribers of `topics.cmd_vel`.
    pub cmd_vel_subscribers: usize,
    /// Subscribers of `topics.pose`.
    pub pose_subscribers: usize,
    /// Subscribers of `topics.markers`.
    pub markers_subscribers: usize,
    /// Publishers of `topics.goal_pose`.
    pub goal_pose_publishers: usize,
    /// Publishers of `topics.goal_image`.
    pub goal_image_publishers: usize,
}

/// What became of the goal requests made from `topics.goal_pose`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GoalStats {
    /// Requests sent to the goal service.
    pub sent: u64,
    /// Inference accepted them.
    pub accepted: u64,
    /// Inference refused them (its reason is logged).
    pub rejected: u64,
    /// No reply: no inference, a timeout, a transport error.
    pub failed: u64,
    /// Not sent because a newer goal arrived while a request was under way.
    pub superseded: u64,
}

/// The gateway's counters.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct GatewayStats {
    /// Translations and rejections.
    pub core: CoreStats,
    /// Discovery.
    pub matched: Matched,
    /// Goals from ROS.
    pub goals: GoalStats,
    /// Nav2 mode.
    pub nav2: Nav2Stats,
    /// Commands not forwarded because a newer one was pending.
    pub cmd_vels_superseded: u64,
    /// Commands not forwarded because Nav2 drives (Nav2 mode).
    pub cmd_vels_dropped: u64,
    /// ROS samples that did not decode (bad CDR).
    pub ros_read_errors: u64,
    /// ROS publishes that failed.
    pub ros_write_errors: u64,
    /// iceoryx2 sends or receives that failed.
    pub ipc_errors: u64,
    /// The ports are open and the loop runs.
    pub ready: bool,
}

/// Nav2 mode's counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Nav2Stats {
    /// Nav2 mode is on (`control.backend = "nav2"`).
    pub enabled: bool,
    /// The `navigate_to_pose` server is matched.
    pub server_ready: bool,
    /// Stack goals taken from iceoryx2.
    pub goals: u64,
    /// Goals Nav2 accepted.
    pub accepted: u64,
    /// Goals Nav2 refused.
    pub rejected: u64,
    /// Cancels requested (a goal replaced, or the gateway stopping).
    pub cancels: u64,
    /// Cancel requests Nav2 answered.
    pub cancels_answered: u64,
    /// Feedback messages for our goals.
    pub feedbacks: u64,
    /// Results received (ours included).
    pub results: u64,
    /// Motion results published.
    pub motion_results: u64,
    /// Results that carried a Nav2 error code (Jazzy's `error_code` not `NONE`; each is
    /// also logged with its message).
    pub result_errors: u64,
    /// The last such code (0: none yet).
    pub last_error_code: u16,
    /// Action errors (writes, reads).
    pub errors: u64,
}

/// Why [`run`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// SIGINT / SIGTERM.
    Signal,
    /// [`GatewayHandle::stop`].
    Requested,
}

/// What a run did.
#[derive(Debug, Clone, PartialEq)]
pub struct GatewaySummary {
    /// Why it ended.
    pub exit: Exit,
    /// Its counters at the end.
    pub stats: GatewayStats,
}

/// One ROS sample's way through the gateway, recorded for benchmarks once
/// [`GatewayHandle::record_publish_latencies`] is called: from the moment RustDDS had the
/// whole sample (its reception stamp, `MessageInfo::received_timestamp`) to the moment the
/// iceoryx2 send of what it became returned (the waiting in the loop, decoding, checks,
/// translation and the publish included). Both on the host clock ([`now_ns`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PublishLatency {
    /// [`Channel::Scan`], [`Channel::Odom`] or [`Channel::Image`] (a captured panorama).
    pub channel: Channel,
    /// The stack message's `stamps.sensor_ns` (the ROS header stamp): which sample it was.
    pub sensor_ns: u64,
    /// When RustDDS received the sample, ns since the epoch.
    pub received_ns: u64,
    /// When the iceoryx2 send returned, ns since the epoch.
    pub published_ns: u64,
}

impl PublishLatency {
    /// `published_ns - received_ns`, ns (0 if the clock stepped back).
    pub fn added_ns(&self) -> u64 {
        self.published_ns.saturating_sub(self.received_ns)
    }
}

/// Most [`PublishLatency`] records kept between two takes.
pub const MAX_LATENCY_RECORDS: usize = 1 << 20;

#[derive(Debug, Default)]
struct Shared {
    stop: AtomicBool,
    waker: Mutex<Option<Arc<Waker>>>,
    stats: Mutex<GatewayStats>,
    changed: Condvar,
    probing: AtomicBool,
    latencies: Mutex<Vec<PublishLatency>>,
}

/// A running gateway seen from another thread (tests, embedding): its counters, updated on
/// every turn of the loop, and a stop.
#[derive(Debug, Clone, Default)]
pub struct GatewayHandle(Arc<Shared>);

impl GatewayHandle {
    /// A handle to pass to [`run`].
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks the loop to end (it wakes at once).
    pub fn stop(&self) {
        self.0.stop.store(true, Ordering::SeqCst);
        if let Some(w) = self.lock_waker().as_ref() {
            let _ = w.wake();
        }
    }

    /// Whether [`GatewayHandle::stop`] was called.
    pub fn is_stopped(&self) -> bool {
        self.0.stop.load(Ordering::SeqCst)
    }

    /// The counters as of the last turn of the loop.
    pub fn stats(&self) -> GatewayStats {
        self.0
            .stats
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    /// Blocks until `done` holds for the counters or `timeout` passes, and returns the
    /// counters of that moment (check `done` again to tell which). Woken by every update,
    /// no polling.
    pub fn wait_for(
        &self,
        timeout: Duration,
        mut done: impl FnMut(&GatewayStats) -> bool,
    ) -> GatewayStats {
        let deadline = Instant::now() + timeout;
        let mut stats = self.0.stats.lock().unwrap_or_else(PoisonError::into_inner);
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if done(&stats) || left.is_zero() {
                return stats.clone();
            }
            stats = self
                .0
                .changed
                .wait_timeout(stats, left)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
    }

    /// From now on the loop records every published scan, odometry and capture as a
    /// [`PublishLatency`] (at most [`MAX_LATENCY_RECORDS`] between two
    /// [`GatewayHandle::take_publish_latencies`]).
    pub fn record_publish_latencies(&self) {
        self.0.probing.store(true, Ordering::SeqCst);
    }

    /// The records made since the last take.
    pub fn take_publish_latencies(&self) -> Vec<PublishLatency> {
        std::mem::take(
            &mut *self
                .0
                .latencies
                .lock()
                .unwrap_or_else(PoisonError::into_inner),
        )
    }

    fn record_latency(&self, channel: Channel, sensor_ns: u64, info: &MessageInfo) {
        if !self.0.probing.load(Ordering::Relaxed) {
            return;
        }
        let published_ns = now_ns();
        let Some(received_ns) = info
            .received_timestamp()
            .and_then(|t| u64::try_from(t.to_nanos()).ok())
        else {
            return;
        };
        let mut v = self
            .0
            .latencies
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        if v.len() < MAX_LATENCY_RECORDS {
            v.push(PublishLatency {
                channel,
                sensor_ns,
                received_ns,
                published_ns,
            });
        }
    }

    fn lock_waker(&self) -> std::sync::MutexGuard<'_, Option<Arc<Waker>>> {
        self.0.waker.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn attach(&self, waker: Arc<Waker>) {
        *self.lock_waker() = Some(waker);
    }

    fn publish(&self, stats: &GatewayStats) {
        let mut s = self.0.stats.lock().unwrap_or_else(PoisonError::into_inner);
        if *s != *stats {
            s.clone_from(stats);
            self.0.changed.notify_all();
        }
    }
}

/// Parses `argv` (program name first) and runs the node until SIGINT/SIGTERM.
pub fn main_with_args<I, T>(argv: I) -> Result<(), GatewayError>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let args = Args::parse_from(argv);
    let cfg = GatewayConfig::from_args(&args)?;
    let summary = run(&cfg, None)?;
    if let Some(path) = &args.stats_file
        && let Err(e) = write_stats_file(path, &GatewayCounters::from(&summary.stats))
    {
        tracing::warn!("cannot write {}: {e}", path.display());
    }
    Ok(())
}

/// The stack's side: the simulator's ports.
struct Ports {
    scan: Pub<Scan>,
    odom: Pub<Odom>,
    panorama: Option<PanoramaPub>,
    /// Goal pictures from ROS, for perception.
    goal_image: PanoramaPub,
    cmd: Sub<CmdVel>,
    motion: Sub<MotionResult>,
    belief: Sub<Belief>,
    map: MapSub,
    /// Nav2 mode: inference's goals in, and the motion results out.
    nav2: Option<(Sub<Goal>, Pub<MotionResult>)>,
}

impl Ports {
    fn open(bus: &Bus, core: &GatewayCore, nav2: bool) -> Result<Self, IpcError> {
        Ok(Self {
            odom: bus.publisher(Topic::Odom)?,
            scan: bus.publisher(Topic::Scan)?,
            panorama: if core.has_camera() {
                Some(bus.panorama_publisher(core.panorama_capacity())?)
            } else {
                None
            },
            // Room for a picture of the camera's size; larger ones grow the pool.
            goal_image: bus.goal_image_publisher(core.panorama_capacity())?,
            cmd: bus.subscriber(Topic::CmdVel)?,
            motion: bus.subscriber(Topic::MotionResult)?,
            belief: bus.subscriber(Topic::Belief)?,
            map: bus.map_subscriber()?,
            nav2: if nav2 {
                Some((
                    bus.subscriber(Topic::Goal)?,
                    bus.publisher(Topic::MotionResult)?,
                ))
            } else {
                None
            },
        })
    }

    /// Samples kept from before this run: a stale command must never reach a motor, an
    /// old motion result triggers nothing (the start capture stands for it), an old
    /// belief is not this run's. The map is kept: the newest map is what RViz should show
    /// (iceoryx2 delivers it with inference's next send). Goals are kept: in Nav2 mode one without a motion result
    /// is still to be driven (as the control node does after a restart).
    fn discard_history(&self, core: &mut GatewayCore) -> Result<(), IpcError> {
        self.cmd.drain(|_| {})?;
        self.motion.drain(|m| core.seen_motion_result(&m))?;
        self.belief.drain(|_| {})?;
        Ok(())
    }
}

/// `cmd_vel` as the profile asks.
enum CmdVelPub {
    Twist(Publisher<Twist>),
    Stamped(Publisher<TwistStamped>),
}

impl CmdVelPub {
    fn publish(&self, cmd: RosCmdVel) -> Result<(), String> {
        match (self, cmd) {
            (Self::Twist(p), RosCmdVel::Twist(t)) => p.publish(t).map_err(|e| e.to_string()),
            (Self::Twist(p), RosCmdVel::Stamped(s)) => {
                p.publish(s.twist).map_err(|e| e.to_string())
            }
            (Self::Stamped(p), RosCmdVel::Stamped(s)) => p.publish(s).map_err(|e| e.to_string()),
            (Self::Stamped(p), RosCmdVel::Twist(twist)) => p
                .publish(TwistStamped {
                    twist,
                    ..TwistStamped::default()
                })
                .map_err(|e| e.to_string()),
        }
    }

    fn subscription_count(&self, node: &Node) -> usize {
        match self {
            Self::Twist(p) => p.get_subscription_count(node),
            Self::Stamped(p) => p.get_subscription_count(node),
        }
    }
}

/// The DDS side's readiness as one file descriptor for the WaitSet: mio's epoll instance,
/// readable while a registered subscription (or the waker) has an event not yet taken.
#[derive(Debug)]
pub struct DdsReadiness(FileDescriptor);

impl DdsReadiness {
    /// The poll's epoll descriptor, to attach to an iceoryx2 WaitSet (`None`: no valid
    /// descriptor).
    pub fn new(poll: &Poll) -> Option<Self> {
        FileDescriptor::non_owning_new(poll.as_raw_fd()).map(Self)
    }
}

impl FileDescriptorBased for DdsReadiness {
    fn file_descriptor(&self) -> &FileDescriptor {
        &self.0
    }
}

impl SynchronousMultiplexing for DdsReadiness {}

/// The resolved ROS names, for logs.
#[derive(Debug, Clone)]
struct RosTopicNames {
    scan: String,
    odom: String,
    /// The camera topics (none without a camera).
    cameras: Vec<String>,
    cmd_vel: String,
    pose: String,
    markers: String,
    goal_pose: String,
    goal_image: String,
    navigate_to_pose: String,
}

/// The ROS side: the node, its endpoints, the poll they are registered in and the threads
/// that run ros2-client's spinner and follow its discovery events.
struct RosIo {
    scan: Subscription<LaserScan>,
    odom: Subscription<Odometry>,
    /// One per camera, in `topics.cameras` order (or the one on `topics.camera`); none
    /// without a camera.
    cameras: Vec<Subscription<Image>>,
    cmd_vel: CmdVelPub,
    pose: Publisher<PoseWithCovarianceStamped>,
    markers: Publisher<MarkerArray>,
    goal_pose: Subscription<PoseStamped>,
    goal_image: Subscription<Image>,
    nav2: Option<Nav2Action>,
    /// Set by the discovery thread at each graph change (whether the action server may
    /// have appeared).
    graph_changed: Arc<AtomicBool>,
    node: Node,
    poll: Poll,
    events: Events,
    waker: Arc<Waker>,
    threads: Vec<JoinHandle<()>>,
    names: RosTopicNames,
}

/// A ROS name from the profile: absolute, relative to the node's namespace (`/`), or
/// private (`~/x`, under the node's name). A relative name is resolved here: ros2-client
/// 0.12 would put the namespace `/` in front of it as is, giving the DDS name
/// `rq//navigate_to_pose/...` that no ROS 2 peer uses.
pub fn ros_name(field: &'static str, name: &str, node_name: &str) -> Result<Name, GatewayError> {
    let r = match name.strip_prefix("~/") {
        Some(rest) => Name::parse(&format!("/{node_name}/{rest}")),
        None if name.starts_with('/') => Name::parse(name),
        None => Name::parse(&format!("/{name}")),
    };
    r.map_err(|source| GatewayError::Name {
        field,
        name: name.to_owned(),
        source,
    })
}

/// The DDS QoS of a profile's `[topics.qos]` entry (benchmarks and tests use the same).
pub fn qos_profile(q: &TopicQos) -> QosProfile {
    let reliability = match q.reliability {
        QosReliability::BestEffort => Reliability::BestEffort,
        // Never block the loop on a full send window: the publish fails and is counted.
        QosReliability::Reliable => Reliability::Reliable {
            when_full: WhenFull::Fail,
        },
    };
    let durability = match q.durability {
        QosDurability::Volatile => Durability::Volatile,
        QosDurability::TransientLocal => Durability::TransientLocal,
    };
    QosProfile::subscription_default()
        .reliability(reliability)
        .durability(durability)
        .history(History::KeepLast {
            depth: q.depth as usize,
        })
}

fn ros_error(what: String) -> impl FnOnce(CreateError) -> GatewayError {
    move |source| GatewayError::Ros { what, source }
}

fn ros_topic<M: RosMessage>(
    node: &mut Node,
    name: &Name,
    qos: &TopicQos,
) -> Result<ros2_client::dds::rustdds::Topic, GatewayError> {
    node.create_topic(
        name,
        MessageTypeName::new(M::PACKAGE, M::NAME),
        &qos_profile(qos),
    )
    .map_err(ros_error(format!(
        "create topic {name} ({})",
        M::ros_type()
    )))
}

/// A subscription of `name` with the profile's QoS `qos`.
pub fn subscription<M: RosMessage + 'static>(
    node: &mut Node,
    name: &Name,
    qos: &TopicQos,
) -> Result<Subscription<M>, GatewayError> {
    let topic = ros_topic::<M>(node, name, qos)?;
    node.create_subscription::<M>(&topic, None)
        .map_err(ros_error(format!("subscribe {name} ({})", M::ros_type())))
}

/// A publisher of `name` with the profile's QoS `qos`.
pub fn publisher<M: RosMessage + Serialize>(
    node: &mut Node,
    name: &Name,
    qos: &TopicQos,
) -> Result<Publisher<M>, GatewayError> {
    let topic = ros_topic::<M>(node, name, qos)?;
    node.create_publisher::<M>(&topic, None)
        .map_err(ros_error(format!("publish {name} ({})", M::ros_type())))
}

/// Runs `f` with SIGINT and SIGTERM blocked in this thread, so the threads it starts (the
/// DDS participant's, the spinner's) inherit the mask and the signals go to the loop's
/// thread, whose wait they interrupt. A signal that arrives meanwhile stays pending and is
/// taken when the mask is restored.
pub fn with_termination_signals_blocked<T>(f: impl FnOnce() -> T) -> T {
    // SAFETY: plain libc calls on stack-allocated signal sets; pthread_sigmask only
    // changes this thread's mask, and the old one is restored below.
    let old = unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGINT);
        libc::sigaddset(&mut set, libc::SIGTERM);
        let mut old: libc::sigset_t = std::mem::zeroed();
        libc::pthread_sigmask(libc::SIG_BLOCK, &set, &mut old);
        old
    };
    let r = f();
    // SAFETY: as above; `old` is the mask read by the first call.
    unsafe {
        libc::pthread_sigmask(libc::SIG_SETMASK, &old, std::ptr::null_mut());
    }
    r
}

fn spawn(
    name: &'static str,
    f: impl FnOnce() + Send + 'static,
) -> Result<JoinHandle<()>, GatewayError> {
    std::thread::Builder::new()
        .name(name.into())
        .spawn(f)
        .map_err(|source| GatewayError::Thread { name, source })
}

impl RosIo {
    fn open(cfg: &GatewayConfig, core: &GatewayCore) -> Result<Self, GatewayError> {
        let t = &cfg.profile.topics;
        let node_name =
            NodeName::new("/", &cfg.node_name).map_err(|source| GatewayError::Name {
                field: "--node-name",
                name: cfg.node_name.clone(),
                source,
            })?;
        let n = |field, name: &str| ros_name(field, name, &cfg.node_name);
        let (scan_n, odom_n) = (n("topics.scan", &t.scan)?, n("topics.odom", &t.odom)?);
        let camera_n: Vec<Name> = match (core.has_camera(), t.cameras.is_empty()) {
            (false, _) => Vec::new(),
            (true, true) => vec![n("topics.camera", &t.camera)?],
            (true, false) => t
                .cameras
                .iter()
                .map(|c| n("topics.cameras", c))
                .collect::<Result<_, _>>()?,
        };
        let (cmd_n, pose_n, markers_n) = (
            n("topics.cmd_vel", &t.cmd_vel)?,
            n("topics.pose", &t.pose)?,
            n("topics.markers", &t.markers)?,
        );
        let goal_pose_n = n("topics.goal_pose", &t.goal_pose)?;
        let goal_image_n = n("topics.goal_image", &t.goal_image)?;
        let nav2_n = n("topics.navigate_to_pose", &t.navigate_to_pose)?;
        let context = Context::with_options(ContextOptions::new().domain_id(cfg.domain_id))
            .map_err(ros_error(format!(
                "join DDS domain {} (ros2-client context)",
                cfg.domain_id
            )))?;
        let mut node = context
            .new_node(node_name, NodeOptions::new())
            .map_err(GatewayError::Node)?;
        let mut scan = subscription::<LaserScan>(&mut node, &scan_n, &t.qos.scan)?;
        let mut odom = subscription::<Odometry>(&mut node, &odom_n, &t.qos.odom)?;
        let mut cameras = camera_n
            .iter()
            .map(|c| subscription::<Image>(&mut node, c, &t.qos.camera))
            .collect::<Result<Vec<_>, _>>()?;
        let cmd_vel = if t.cmd_vel_stamped {
            CmdVelPub::Stamped(publisher(&mut node, &cmd_n, &t.qos.cmd_vel)?)
        } else {
            CmdVelPub::Twist(publisher(&mut node, &cmd_n, &t.qos.cmd_vel)?)
        };
        let pose = publisher(&mut node, &pose_n, &t.qos.pose)?;
        let markers = publisher(&mut node, &markers_n, &t.qos.markers)?;
        let mut goal_pose = subscription::<PoseStamped>(&mut node, &goal_pose_n, &t.qos.goal_pose)?;
        let mut goal_image = subscription::<Image>(&mut node, &goal_image_n, &t.qos.goal_image)?;
        let nav2 = if cfg.profile.control.backend == ControlBackend::Nav2 {
            let mapping = match t.service_mapping {
                RosServiceMapping::Enhanced => ServiceMapping::Enhanced,
                RosServiceMapping::Cyclone => ServiceMapping::Cyclone,
                RosServiceMapping::Basic => ServiceMapping::Basic,
            };
            Some(
                Nav2Action::new(
                    &mut node,
                    mapping,
                    &nav2_n,
                    Distro::DEFAULT == Distro::Jazzy,
                )
                .map_err(ros_error(format!(
                    "create the action client {nav2_n} (nav2_msgs/action/NavigateToPose)"
                )))?,
            )
        } else {
            None
        };

        let poll = Poll::new().map_err(GatewayError::Poll)?;
        let waker = Arc::new(Waker::new(poll.registry(), TOKEN_WAKE).map_err(GatewayError::Poll)?);
        let reg = poll.registry();
        reg.register(&mut scan, TOKEN_SCAN, Interest::READABLE)
            .map_err(GatewayError::Poll)?;
        reg.register(&mut odom, TOKEN_ODOM, Interest::READABLE)
            .map_err(GatewayError::Poll)?;
        for c in &mut cameras {
            reg.register(c, TOKEN_CAMERA, Interest::READABLE)
                .map_err(GatewayError::Poll)?;
        }
        reg.register(&mut goal_pose, TOKEN_GOAL_POSE, Interest::READABLE)
            .map_err(GatewayError::Poll)?;
        reg.register(&mut goal_image, TOKEN_GOAL_IMAGE, Interest::READABLE)
            .map_err(GatewayError::Poll)?;

        let spinner = node
            .spinner()
            .map_err(ros_error("start the ROS spinner".into()))?;
        // Registered before the spinner runs, so no discovery event is missed.
        let status = node.status_receiver();
        let mut threads = vec![spawn("gateway-ros-spin", move || {
            if let Err(e) = futures::executor::block_on(spinner.spin()) {
                tracing::warn!("ros2-client spinner ended: {e}");
            }
        })?];
        let graph_changed = Arc::new(AtomicBool::new(true));
        if let Some(status) = status {
            let w = Arc::clone(&waker);
            let changed = Arc::clone(&graph_changed);
            // Ends when the node and its spinner are gone (the channel closes).
            threads.push(spawn("gateway-ros-discovery", move || {
                while futures::executor::block_on(status.recv()).is_ok() {
                    changed.store(true, Ordering::SeqCst);
                    let _ = w.wake();
                }
            })?);
        }
        let names = RosTopicNames {
            scan: scan_n.to_string(),
            odom: odom_n.to_string(),
            cameras: camera_n.iter().map(Name::to_string).collect(),
            cmd_vel: cmd_n.to_string(),
            pose: pose_n.to_string(),
            markers: markers_n.to_string(),
            goal_pose: goal_pose_n.to_string(),
            goal_image: goal_image_n.to_string(),
            navigate_to_pose: nav2_n.to_string(),
        };
        Ok(Self {
            scan,
            odom,
            cameras,
            cmd_vel,
            pose,
            markers,
            goal_pose,
            goal_image,
            nav2,
            graph_changed,
            node,
            poll,
            events: Events::with_capacity(16),
            waker,
            threads,
            names,
        })
    }

    fn matched(&self) -> Matched {
        let node = &self.node;
        Matched {
            scan_publishers: self.scan.get_publisher_count(node),
            odom_publishers: self.odom.get_publisher_count(node),
            camera_publishers: self
                .cameras
                .iter()
                .map(|c| c.get_publisher_count(node))
                .min()
                .unwrap_or(0),
            cmd_vel_subscribers: self.cmd_vel.subscription_count(node),
            pose_subscribers: self.pose.get_subscription_count(node),
            markers_subscribers: self.markers.get_subscription_count(node),
            goal_pose_publishers: self.goal_pose.get_publisher_count(node),
            goal_image_publishers: self.goal_image.get_publisher_count(node),
        }
    }

    /// Drops the endpoints and the node (which stops the spinner), then waits a little
    /// for the threads.
    fn shutdown(self) {
        let Self {
            scan,
            odom,
            cameras,
            cmd_vel,
            pose,
            markers,
            goal_pose,
            goal_image,
            nav2,
            node,
            poll,
            threads,
            ..
        } = self;
        drop((
            scan, odom, cameras, cmd_vel, pose, markers, goal_pose, goal_image, nav2,
        ));
        drop(node);
        let deadline = Instant::now() + THREAD_JOIN_TIMEOUT;
        while threads.iter().any(|t| !t.is_finished()) && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        for t in threads {
            if t.is_finished() {
                let _ = t.join();
            } else {
                tracing::warn!(
                    thread = t.thread().name().unwrap_or("?"),
                    "a DDS thread did not end in time; leaving it"
                );
            }
        }
        drop(poll);
    }
}

/// Nav2 mode's settings from the profile: goals in the odometry frame (the stack's goals
/// are in the agent's frame, its odometry), the control node's motion timeout.
fn nav2_config(profile: &RobotProfile) -> Nav2Config {
    Nav2Config {
        frame_id: profile.topics.odom_frame.clone(),
        motion_timeout_s: profile.control.motion_timeout_s,
        ..Nav2Config::default()
    }
}

/// Carries out the tracker's commands on the action client.
fn apply(
    action: &mut Nav2Action,
    commands: Vec<Nav2Command>,
    stats: &mut Nav2Stats,
    events: &mut Vec<ActionEvent>,
) {
    for c in commands {
        match c {
            Nav2Command::Cancel { seq } => {
                stats.cancels += 1;
                tracing::info!(seq, "goal replaced: canceling it in Nav2");
                action.cancel(seq, events);
            }
            Nav2Command::Send { seq, goal } => {
                if !action.server_ready() {
                    tracing::info!(seq, "waiting for Nav2's action server before the goal");
                }
                action.send(seq, goal, events);
            }
        }
    }
}

/// What the goal thread reports.
enum GoalOutcome {
    /// A request went out; `superseded` older ones were dropped for it.
    Sent { superseded: u64 },
    /// Inference's reply to it.
    Reply(GoalRequest, GoalReply),
    /// It got no reply.
    Failed(GoalRequest, GoalRequestError),
}

/// Goal requests from ROS go to inference's goal service on a thread of their own: a
/// request waits for inference's reply, and the loop must not. A goal that arrives while
/// one is under way waits; of several waiting only the newest is sent (each replaces the
/// one before). The thread wakes the loop through the DDS poll's waker when it reports.
struct GoalForwarder {
    requests: Option<mpsc::Sender<GoalRequest>>,
    outcomes: mpsc::Receiver<GoalOutcome>,
    thread: Option<JoinHandle<()>>,
}

impl GoalForwarder {
    /// Starts the thread with its own iceoryx2 node (ports are not `Send`) and the goal
    /// service's client; fails if they cannot be opened.
    fn start(names: ServiceNames, waker: Arc<Waker>) -> Result<Self, GatewayError> {
        let (requests, rx) = mpsc::channel::<GoalRequest>();
        let (tx, outcomes) = mpsc::channel();
        let (opened_tx, opened) = mpsc::channel();
        let thread = spawn("gateway-goals", move || {
            let client = match Bus::new(names, "gateway_goals").and_then(|bus| {
                let client = bus.goal_client()?;
                Ok((bus, client))
            }) {
                Ok(c) => {
                    let _ = opened_tx.send(Ok(()));
                    c
                }
                Err(e) => {
                    let _ = opened_tx.send(Err(e));
                    return;
                }
            };
            let (_bus, client) = client;
            while let Ok(mut request) = rx.recv() {
                let mut superseded = 0;
                while let Ok(newer) = rx.try_recv() {
                    request = newer;
                    superseded += 1;
                }
                let _ = tx.send(GoalOutcome::Sent { superseded });
                let outcome = match client.request(&request, GOAL_REPLY_TIMEOUT) {
                    Ok(reply) => GoalOutcome::Reply(request, reply),
                    Err(e) => GoalOutcome::Failed(request, e),
                };
                if tx.send(outcome).is_err() {
                    return;
                }
                let _ = waker.wake();
            }
        })?;
        match opened.recv() {
            Ok(Ok(())) => Ok(Self {
                requests: Some(requests),
                outcomes,
                thread: Some(thread),
            }),
            Ok(Err(e)) => {
                let _ = thread.join();
                Err(e.into())
            }
            Err(_) => {
                let _ = thread.join();
                Err(GatewayError::GoalThreadEnded)
            }
        }
    }

    fn forward(&self, request: GoalRequest) {
        if let Some(r) = &self.requests {
            let _ = r.send(request);
        }
    }

    fn outcomes(&self) -> impl Iterator<Item = GoalOutcome> + '_ {
        self.outcomes.try_iter()
    }

    /// Closes the queue; waits for the request under way, if any (at most its timeout).
    fn shutdown(mut self) {
        drop(self.requests.take());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Keys already logged once.
#[derive(Debug, Default)]
struct LogOnce(BTreeSet<String>);

impl LogOnce {
    fn first(&mut self, key: &str) -> bool {
        self.0.insert(key.to_owned())
    }
}

fn log_rejected(r: &Rejected) {
    if r.first_of_kind {
        tracing::warn!(
            channel = r.channel.name(),
            kind = r.rejection.kind().name(),
            "{r} (further rejections of this kind are counted, not logged)"
        );
    } else {
        tracing::debug!(
            channel = r.channel.name(),
            kind = r.rejection.kind().name(),
            "{r}"
        );
    }
}

/// The loop's state.
struct Io<'a> {
    core: &'a mut GatewayCore,
    ports: &'a Ports,
    ros: &'a mut RosIo,
    stats: GatewayStats,
    once: LogOnce,
    scan: Box<Scan>,
    goals: &'a GoalForwarder,
    /// Nav2 mode's bookkeeping.
    tracker: Option<Nav2Tracker>,
    events: Vec<ActionEvent>,
    handle: Option<&'a GatewayHandle>,
}

fn ipc_error(stats: &mut GatewayStats, once: &mut LogOnce, what: &str, e: &IpcError) {
    stats.ipc_errors += 1;
    if once.first(&format!("ipc {what}")) {
        tracing::warn!("{what}: {e} (further errors here are counted, not logged)");
    }
}

fn publish_markers(ros: &RosIo, stats: &mut GatewayStats, once: &mut LogOnce, m: MarkerArray) {
    if let Err(e) = ros.markers.publish(m) {
        ros_write_error(stats, once, &ros.names.markers, &e.to_string());
    }
}

fn ros_write_error(stats: &mut GatewayStats, once: &mut LogOnce, topic: &str, e: &str) {
    stats.ros_write_errors += 1;
    if once.first(&format!("ros write {topic}")) {
        tracing::warn!("cannot publish {topic}: {e} (further errors here are counted, not logged)");
    }
}

fn ros_read_error(
    stats: &mut GatewayStats,
    once: &mut LogOnce,
    topic: &str,
    e: &ros2_client::ReadError,
) {
    stats.ros_read_errors += 1;
    if once.first(&format!("ros read {topic}")) {
        tracing::warn!(
            "a sample on {topic} did not decode: {e} (further ones are counted, not logged)"
        );
    }
}

/// Takes up to [`TAKE_LIMIT`] samples from `sub`, each to `f` (with the counters); a
/// sample that does not decode is counted. Whether samples are left for the next turn.
fn take_ros<M>(
    sub: &Subscription<M>,
    topic: &str,
    stats: &mut GatewayStats,
    once: &mut LogOnce,
    mut f: impl FnMut(M, &MessageInfo, &mut GatewayStats, &mut LogOnce),
) -> bool
where
    M: serde::de::DeserializeOwned + 'static,
{
    for _ in 0..TAKE_LIMIT {
        match sub.take() {
            Ok(Some((msg, info))) => f(msg, &info, stats, once),
            Ok(None) => return false,
            Err(e) => ros_read_error(stats, once, topic, &e),
        }
    }
    true
}

/// Sends a capture from the core's image, written in place in shared memory; whether it
/// went out.
fn send_capture(
    core: &mut GatewayCore,
    pano: Option<&PanoramaPub>,
    stats: &mut GatewayStats,
    once: &mut LogOnce,
    capture: &Capture,
) -> bool {
    let Some(pano) = pano else {
        return false;
    };
    let mut failed = None;
    let sent = pano.send_with(capture.header(), capture.len(), |buf| {
        if let Err(e) = core.write_capture(capture, buf) {
            failed = Some(e);
        }
    });
    if let Err(e) = sent {
        ipc_error(stats, once, "panorama", &e);
        false
    } else if let Some(r) = failed {
        log_rejected(&r);
        false
    } else {
        tracing::debug!(
            heading = capture.header().heading,
            width = capture.header().width,
            "panorama captured"
        );
        true
    }
}

impl Io<'_> {
    /// Handles everything pending on both sides. Never blocks.
    fn process(&mut self) -> Result<(), GatewayError> {
        // Take the poll's events first: the WaitSet sees its descriptor readable until then.
        match self
            .ros
            .poll
            .poll(&mut self.ros.events, Some(Duration::ZERO))
        {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(GatewayError::Poll(e)),
        }
        self.update_matched();
        // ROS first, in causal order (odometry locates the scans and heads the panorama),
        // then the stack.
        let more = self.take_odom()
            | self.take_scans()
            | self.take_images()
            | self.take_goal_poses()
            | self.take_goal_images();
        self.take_goal_outcomes();
        self.take_motion_results();
        self.take_nav2();
        self.take_beliefs();
        self.take_maps();
        self.take_cmd_vel();
        if more {
            // Samples left for the next turn: come back at once.
            let _ = self.ros.waker.wake();
        }
        self.stats.core.clone_from(self.core.stats());
        if let Some(h) = self.handle {
            h.publish(&self.stats);
        }
        Ok(())
    }

    fn update_matched(&mut self) {
        let now = self.ros.matched();
        let was = self.stats.matched;
        if now == was {
            return;
        }
        let n = &self.ros.names;
        for (topic, role, before, after) in [
            (
                &n.scan,
                "publishers",
                was.scan_publishers,
                now.scan_publishers,
            ),
            (
                &n.odom,
                "publishers",
                was.odom_publishers,
                now.odom_publishers,
            ),
            (
                &n.cameras.join(", "),
                "publishers",
                was.camera_publishers,
                now.camera_publishers,
            ),
            (
                &n.cmd_vel,
                "subscribers",
                was.cmd_vel_subscribers,
                now.cmd_vel_subscribers,
            ),
            (
                &n.pose,
                "subscribers",
                was.pose_subscribers,
                now.pose_subscribers,
            ),
            (
                &n.markers,
                "subscribers",
                was.markers_subscribers,
                now.markers_subscribers,
            ),
            (
                &n.goal_pose,
                "publishers",
                was.goal_pose_publishers,
                now.goal_pose_publishers,
            ),
            (
                &n.goal_image,
                "publishers",
                was.goal_image_publishers,
                now.goal_image_publishers,
            ),
        ] {
            if before != after {
                tracing::info!(topic = %topic, "{after} matched ROS {role} (was {before})");
            }
        }
        self.stats.matched = now;
    }

    fn take_odom(&mut self) -> bool {
        let Io {
            core,
            ports,
            ros,
            tracker,
            handle,
            ..
        } = self;
        take_ros(
            &ros.odom,
            &ros.names.odom,
            &mut self.stats,
            &mut self.once,
            |msg, info, stats, once| match core.on_odom(&msg, now_ns()) {
                Ok((odom, capture)) => {
                    if let Some(t) = tracker.as_mut() {
                        t.on_odom(&odom);
                    }
                    match ports.odom.send(odom) {
                        Ok(()) => {
                            if let Some(h) = handle {
                                h.record_latency(Channel::Odom, odom.stamps.sensor_ns, info);
                            }
                        }
                        Err(e) => ipc_error(stats, once, "odom", &e),
                    }
                    if let Some(c) = capture {
                        // Completed by the odometry: not a latency of the image's.
                        send_capture(core, ports.panorama.as_ref(), stats, once, &c);
                    }
                }
                Err(r) => log_rejected(&r),
            },
        )
    }

    fn take_scans(&mut self) -> bool {
        let Io {
            core,
            ports,
            ros,
            scan,
            handle,
            ..
        } = self;
        take_ros(
            &ros.scan,
            &ros.names.scan,
            &mut self.stats,
            &mut self.once,
            |msg, info, stats, once| match core.on_scan(&msg, now_ns(), scan) {
                Ok(_) => match ports.scan.send(**scan) {
                    Ok(()) => {
                        if let Some(h) = handle {
                            h.record_latency(Channel::Scan, scan.stamps.sensor_ns, info);
                        }
                    }
                    Err(e) => ipc_error(stats, once, "scan", &e),
                },
                Err(r) => log_rejected(&r),
            },
        )
    }

    fn take_images(&mut self) -> bool {
        let Io {
            core,
            ports,
            ros,
            handle,
            ..
        } = self;
        let mut more = false;
        for (i, (camera, name)) in ros.cameras.iter().zip(&ros.names.cameras).enumerate() {
            more |= take_ros(
                camera,
                name,
                &mut self.stats,
                &mut self.once,
                |msg, info, stats, once| match core.on_image(i, msg, now_ns()) {
                    Ok(Some(c)) => {
                        if send_capture(core, ports.panorama.as_ref(), stats, once, &c)
                            && let Some(h) = handle
                        {
                            h.record_latency(Channel::Image, c.header().stamps.sensor_ns, info);
                        }
                    }
                    Ok(None) => {}
                    Err(r) => log_rejected(&r),
                },
            );
        }
        more
    }

    fn take_goal_poses(&mut self) -> bool {
        let Io {
            core, ros, goals, ..
        } = self;
        take_ros(
            &ros.goal_pose,
            &ros.names.goal_pose,
            &mut self.stats,
            &mut self.once,
            |msg, _, _, _| match core.on_goal_pose(&msg) {
                Ok(request) => {
                    tracing::info!(
                        x = request.x,
                        y = request.y,
                        radius = request.radius,
                        frame = %msg.header.frame_id,
                        "goal pose from ROS: asking inference"
                    );
                    goals.forward(request);
                }
                Err(r) => log_rejected(&r),
            },
        )
    }

    /// Goal pictures from ROS to perception's goal-image topic, each written in place in
    /// shared memory.
    fn take_goal_images(&mut self) -> bool {
        let Io {
            core, ports, ros, ..
        } = self;
        take_ros(
            &ros.goal_image,
            &ros.names.goal_image,
            &mut self.stats,
            &mut self.once,
            |msg, _, stats, once| match core.on_goal_image(&msg, now_ns()) {
                Ok(goal) => {
                    let mut failed = None;
                    let sent = ports
                        .goal_image
                        .send_with(goal.header(), goal.len(), |buf| {
                            if let Err(e) = core.write_goal_image(&goal, &msg, buf) {
                                failed = Some(e);
                            }
                        });
                    match (sent, failed) {
                        (Err(e), _) => ipc_error(stats, once, "goal_image", &e),
                        (Ok(()), Some(r)) => log_rejected(&r),
                        (Ok(()), None) => tracing::info!(
                            width = msg.width,
                            height = msg.height,
                            encoding = %msg.encoding,
                            frame = %msg.header.frame_id,
                            "goal picture from ROS: passed to perception"
                        ),
                    }
                }
                Err(r) => log_rejected(&r),
            },
        )
    }

    /// Nav2 mode: inference's new goals to Nav2 (replacing the one pursued), the action's
    /// progress, and the motion results that follow from it.
    fn take_nav2(&mut self) {
        let (Some(tracker), Some((goals, _))) = (self.tracker.as_mut(), self.ports.nav2.as_ref())
        else {
            return;
        };
        let now = now_ns();
        let answered = self.core.last_motion_seq();
        let mut newest = None;
        let stats = &mut self.stats;
        if let Err(e) = goals.drain(|g| {
            stats.nav2.goals += 1;
            // A goal that already has a motion result (history after a restart) is done.
            if answered.is_none_or(|seq| g.seq > seq) {
                newest = Some(g);
            }
        }) {
            ipc_error(stats, &mut self.once, "goal", &e);
        }
        let mut results = Vec::new();
        if let Some(g) = newest {
            match tracker.on_goal(&g, now) {
                Ok(commands) => {
                    let (seq, pose) = (g.seq, (g.x, g.y, g.yaw));
                    tracing::info!(seq, ?pose, stay = g.is_stay(), "goal for Nav2");
                    if let Some(action) = self.ros.nav2.as_mut() {
                        apply(action, commands, &mut stats.nav2, &mut self.events);
                    }
                }
                Err(r) => tracing::warn!(seq = g.seq, "goal not sent to Nav2: {r}"),
            }
        }
        if let Some(action) = self.ros.nav2.as_mut() {
            let changed = self.ros.graph_changed.swap(false, Ordering::SeqCst);
            action.poll(&self.ros.node, changed, &mut self.events);
        }
        for event in self.events.drain(..) {
            let n = &mut stats.nav2;
            match event {
                ActionEvent::ServerReady => {
                    n.server_ready = true;
                    tracing::info!(action = %self.ros.names.navigate_to_pose, "Nav2's action server is there");
                }
                ActionEvent::Accepted(seq) => {
                    n.accepted += 1;
                    tracing::debug!(seq, "Nav2 accepted the goal");
                }
                ActionEvent::Rejected(seq) => {
                    n.rejected += 1;
                    tracing::warn!(seq, "Nav2 rejected the goal: reported aborted");
                    results.extend(tracker.on_rejected(seq, now));
                }
                ActionEvent::Feedback(seq, f) => {
                    n.feedbacks += 1;
                    tracing::debug!(
                        seq,
                        distance_remaining = f.distance_remaining,
                        recoveries = f.number_of_recoveries,
                        "Nav2 feedback"
                    );
                }
                ActionEvent::Result {
                    seq,
                    status,
                    result,
                } => {
                    n.results += 1;
                    if let Some((code, msg)) = result.error() {
                        n.result_errors += 1;
                        n.last_error_code = code;
                        tracing::warn!(seq, status, code, "Nav2 error: {msg}");
                    }
                    let r = tracker.on_result(seq, status, &result, now);
                    if r.is_none() {
                        tracing::debug!(seq, status, "Nav2 result of a goal we canceled: dropped");
                    }
                    results.extend(r);
                }
                ActionEvent::CancelAnswered(seq, code) => {
                    n.cancels_answered += 1;
                    tracing::debug!(seq, code, "Nav2 answered the cancel");
                }
                ActionEvent::Error(e) => {
                    n.errors += 1;
                    if self.once.first("nav2 action") {
                        tracing::warn!(
                            "Nav2 action: {e} (further errors here are counted, not logged)"
                        );
                    }
                }
            }
        }
        // Not while waiting for the action server: the first goal waits as long as it takes.
        let server_ready = self.ros.nav2.as_ref().is_some_and(Nav2Action::server_ready);
        if server_ready && let Some((cancel, r)) = tracker.timed_out(now) {
            tracing::warn!(
                seq = r.seq,
                "Nav2 did not end the goal within control.motion_timeout_s: canceled, reported aborted"
            );
            if let Some(action) = self.ros.nav2.as_mut() {
                apply(action, vec![cancel], &mut stats.nav2, &mut self.events);
            }
            results.push(r);
        }
        results.extend(tracker.poll(now));
        self.publish_motion_results(results);
    }

    fn publish_motion_results(&mut self, results: Vec<MotionResult>) {
        let Some((_, out)) = self.ports.nav2.as_ref() else {
            return;
        };
        for r in results {
            tracing::info!(
                seq = r.seq,
                outcome = ?r.outcome(),
                distance = r.distance,
                "motion result"
            );
            match out.send(r) {
                Ok(()) => self.stats.nav2.motion_results += 1,
                Err(e) => ipc_error(&mut self.stats, &mut self.once, "motion_result", &e),
            }
        }
    }

    /// On the way out: the goal Nav2 pursues is canceled and reported aborted.
    fn abort_nav2(&mut self) {
        let Some(tracker) = self.tracker.as_mut() else {
            return;
        };
        let (commands, result) = tracker.abort(now_ns());
        if let Some(action) = self.ros.nav2.as_mut() {
            let sent = !commands.is_empty();
            apply(action, commands, &mut self.stats.nav2, &mut self.events);
            if sent {
                std::thread::sleep(SHUTDOWN_LINGER);
            }
        }
        self.events.clear();
        self.publish_motion_results(result.into_iter().collect());
    }

    fn take_goal_outcomes(&mut self) {
        let g = &mut self.stats.goals;
        for outcome in self.goals.outcomes() {
            match outcome {
                GoalOutcome::Sent { superseded } => {
                    g.sent += 1;
                    g.superseded += superseded;
                }
                GoalOutcome::Reply(request, reply) => match reply.status() {
                    Ok(aifnav_messages::GoalStatus::Accepted) => {
                        g.accepted += 1;
                        tracing::info!(
                            x = request.x,
                            y = request.y,
                            step = reply.step,
                            "inference took the goal"
                        );
                    }
                    _ => {
                        g.rejected += 1;
                        tracing::warn!(
                            x = request.x,
                            y = request.y,
                            step = reply.step,
                            "inference rejected the goal: {}",
                            reply.reason()
                        );
                    }
                },
                GoalOutcome::Failed(request, e) => {
                    g.failed += 1;
                    tracing::warn!(x = request.x, y = request.y, "goal not delivered: {e}");
                }
            }
        }
    }

    fn take_motion_results(&mut self) {
        let core = &mut *self.core;
        let r = self
            .ports
            .motion
            .drain(|m| match core.on_motion_result(&m) {
                Ok(true) => {
                    tracing::debug!(seq = m.seq, "motion result: the next image is a capture")
                }
                Ok(false) => {}
                Err(r) => log_rejected(&r),
            });
        if let Err(e) = r {
            ipc_error(&mut self.stats, &mut self.once, "motion_result", &e);
        }
    }

    fn take_beliefs(&mut self) {
        let Io {
            core,
            ports,
            ros,
            stats,
            once,
            ..
        } = self;
        let r = ports.belief.drain(|b| match core.on_belief(&b, now_ns()) {
            Ok(out) => {
                if let Err(e) = ros.pose.publish(out.pose) {
                    ros_write_error(stats, once, &ros.names.pose, &e.to_string());
                }
                // The trail, while no map has arrived.
                if let Some(m) = out.markers {
                    publish_markers(ros, stats, once, m);
                }
            }
            Err(r) => log_rejected(&r),
        });
        if let Err(e) = r {
            ipc_error(stats, once, "belief", &e);
        }
    }

    /// Draws the newest pending map (older ones would be replaced at once).
    fn take_maps(&mut self) {
        let mut newest = None;
        let r = self.ports.map.drain(|h, payload| {
            if let Some(m) = newest.replace((*h, payload.to_vec())) {
                tracing::debug!(
                    step = m.0.step,
                    "map replaced by a newer one before drawing"
                );
            }
        });
        if let Err(e) = r {
            ipc_error(&mut self.stats, &mut self.once, "map", &e);
        }
        let Some((header, payload)) = newest else {
            return;
        };
        match self.core.on_map(&header, &payload, now_ns()) {
            Ok(m) => publish_markers(self.ros, &mut self.stats, &mut self.once, m),
            Err(r) => log_rejected(&r),
        }
    }

    fn take_cmd_vel(&mut self) {
        let mut newest = None;
        let mut n = 0u64;
        if let Err(e) = self.ports.cmd.drain(|c| {
            newest = Some(c);
            n += 1;
        }) {
            ipc_error(&mut self.stats, &mut self.once, "cmd_vel", &e);
        }
        if self.tracker.is_some() {
            // Nav2's controller owns the base's cmd_vel.
            self.stats.cmd_vels_dropped += n;
            return;
        }
        self.stats.cmd_vels_superseded += n.saturating_sub(1);
        let Some(cmd) = newest else {
            return;
        };
        match self.core.on_cmd_vel(&cmd, now_ns()) {
            Ok(ros) => {
                if let Err(e) = self.ros.cmd_vel.publish(ros) {
                    ros_write_error(&mut self.stats, &mut self.once, &self.ros.names.cmd_vel, &e);
                }
            }
            Err(r) => log_rejected(&r),
        }
    }
}

/// Runs the gateway until SIGINT/SIGTERM or `handle`'s stop.
pub fn run(
    cfg: &GatewayConfig,
    handle: Option<&GatewayHandle>,
) -> Result<GatewaySummary, GatewayError> {
    let mut core = GatewayCore::from_profile(&cfg.profile)?;
    let bus = Bus::new(cfg.names.clone(), "gateway")?;
    // iceoryx2 installs its SIGINT/SIGTERM handlers on the first check: do it before the
    // slow part of the start, so a signal from now on ends the run cleanly.
    let early_signal = bus.node().wait(Duration::ZERO).is_err();
    let nav2_mode = cfg.profile.control.backend == ControlBackend::Nav2;
    let ports = Ports::open(&bus, &core, nav2_mode)?;
    ports.discard_history(&mut core)?;
    let mut ros = with_termination_signals_blocked(|| RosIo::open(cfg, &core))?;
    let goals = with_termination_signals_blocked(|| {
        GoalForwarder::start(cfg.names.clone(), Arc::clone(&ros.waker))
    })?;
    if let Some(h) = handle {
        h.attach(Arc::clone(&ros.waker));
    }
    let profile = &cfg.profile;
    if !core.has_camera() {
        tracing::warn!(
            robot = %profile.name,
            "camera.panoramic is false: no panoramas reach perception, so the agent never steps"
        );
    }
    if nav2_mode {
        tracing::info!(
            robot = %profile.name,
            action = %ros.names.navigate_to_pose,
            distro = %Distro::DEFAULT,
            "control.backend is nav2: the stack's goals go to Nav2's navigate_to_pose (do not run the control node)"
        );
    }
    let mut io = Io {
        core: &mut core,
        ports: &ports,
        ros: &mut ros,
        stats: GatewayStats::default(),
        once: LogOnce::default(),
        scan: Box::new(Scan::default()),
        goals: &goals,
        tracker: nav2_mode.then(|| Nav2Tracker::new(nav2_config(profile))),
        events: Vec::new(),
        handle,
    };
    io.stats.nav2.enabled = nav2_mode;
    let result = if early_signal {
        Ok(Exit::Signal)
    } else {
        event_loop(&mut io, cfg)
    };
    // Nav2 pursues no goal of a stopped stack.
    io.abort_nav2();
    // A last stop to the base, if commands went out.
    if io.core.stats().cmd_vels > 0 {
        let stop = io.core.stop_command(now_ns());
        match io.ros.cmd_vel.publish(stop) {
            Ok(()) => std::thread::sleep(SHUTDOWN_LINGER),
            Err(e) => tracing::warn!("cannot send the last stop command: {e}"),
        }
    }
    io.stats.core.clone_from(io.core.stats());
    io.stats.ready = false;
    if let Some(h) = handle {
        h.publish(&io.stats);
    }
    let stats = io.stats.clone();
    goals.shutdown();
    ros.shutdown();
    let exit = result?;
    let c = &stats.core;
    tracing::info!(
        ?exit,
        scans = c.scans,
        odoms = c.odoms,
        images = c.images,
        panoramas = c.panoramas,
        cmd_vels = c.cmd_vels,
        poses = c.poses,
        goal_poses = c.goal_poses,
        goal_images = c.goal_images,
        rejected = c.rejections.total(),
        rejected_by_kind = ?c.rejections.nonzero().map(|(k, n)| (k.name(), n)).collect::<Vec<_>>(),
        rejected_by_channel = ?Channel::ALL.iter().map(|&ch| (ch.name(), c.rejected(ch))).filter(|&(_, n)| n > 0).collect::<Vec<_>>(),
        ros_read_errors = stats.ros_read_errors,
        ros_write_errors = stats.ros_write_errors,
        ipc_errors = stats.ipc_errors,
        "gateway node stopped"
    );
    Ok(GatewaySummary { exit, stats })
}

fn event_loop(io: &mut Io<'_>, cfg: &GatewayConfig) -> Result<Exit, GatewayError> {
    let ws = waitset()?;
    fn wait_err(e: impl Into<WaitSetFailure>) -> GatewayError {
        GatewayError::WaitSet(e.into())
    }
    let dds = DdsReadiness::new(&io.ros.poll).ok_or(GatewayError::NoDdsDescriptor)?;
    let _dds = ws.attach_notification(&dds).map_err(wait_err)?;
    let _cmd = ws
        .attach_notification(io.ports.cmd.listener())
        .map_err(wait_err)?;
    let _motion = ws
        .attach_notification(io.ports.motion.listener())
        .map_err(wait_err)?;
    let _belief = ws
        .attach_notification(io.ports.belief.listener())
        .map_err(wait_err)?;
    let _map = ws
        .attach_notification(io.ports.map.listener())
        .map_err(wait_err)?;
    let _nav2 = match &io.ports.nav2 {
        Some((goal, _)) => Some((
            ws.attach_notification(goal.listener()).map_err(wait_err)?,
            ws.attach_interval(NAV2_TICK).map_err(wait_err)?,
        )),
        None => None,
    };
    // A service manager (systemd) is told the node is up (by `run_loop`, once the ports
    // are attached) and is fed its watchdog on every turn of the loop.
    let mut manager = aifnav_runtime::readiness::ServiceManager::from_env("gateway");
    io.stats.ready = true;
    let t = &cfg.profile.topics;
    let n = &io.ros.names;
    let camera = if io.core.has_camera() {
        format!("{} {:?}", n.cameras.join(", "), t.qos.camera)
    } else {
        "none (camera.panoramic = false)".into()
    };
    let cmd_type = if t.cmd_vel_stamped {
        "TwistStamped"
    } else {
        "Twist"
    };
    tracing::info!(
        pid = std::process::id(),
        prefix = cfg.names.prefix(),
        robot = %cfg.profile.name,
        domain = cfg.domain_id,
        node = %cfg.node_name,
        distro = %Distro::DEFAULT,
        scan = %format!("{} {:?}", n.scan, t.qos.scan),
        odom = %format!("{} {:?}", n.odom, t.qos.odom),
        camera = %camera,
        cmd_vel = %format!("{} ({cmd_type}) {:?}", n.cmd_vel, t.qos.cmd_vel),
        pose = %n.pose,
        markers = %format!("{} {:?}", n.markers, t.qos.markers),
        goal_pose = %format!("{} {:?}", n.goal_pose, t.qos.goal_pose),
        goal_image = %format!("{} {:?}", n.goal_image, t.qos.goal_image),
        "gateway node ready"
    );
    // Whatever arrived before the attachments.
    io.process()?;
    if io.handle.is_some_and(GatewayHandle::is_stopped) {
        manager.stopping();
        return Ok(Exit::Requested);
    }
    let exit = run_loop(
        &ws,
        &mut manager,
        "bridging ROS 2 and the stack",
        |_| -> Result<Flow, GatewayError> {
            // `GatewayHandle::stop` wakes the DDS poll, so the loop sees it at once.
            if io.handle.is_some_and(GatewayHandle::is_stopped) {
                return Ok(Flow::Stop);
            }
            io.process()?;
            Ok(Flow::Continue)
        },
    )?;
    Ok(match exit {
        LoopExit::TerminationRequest => Exit::Signal,
        LoopExit::Stopped => Exit::Requested,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn domain_ids() {
        assert_eq!(domain_id_from_env(None).unwrap(), 0);
        assert_eq!(domain_id_from_env(Some("")).unwrap(), 0);
        assert_eq!(domain_id_from_env(Some(" 42 ")).unwrap(), 42);
        assert_eq!(domain_id_from_env(Some("232")).unwrap(), 232);
        let e = domain_id_from_env(Some("233")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "ROS_DOMAIN_ID = \"233\": must be between 0 and 232"
        );
        let e = domain_id_from_env(Some("seven")).unwrap_err();
        assert!(e.to_string().contains("not a domain number"), "{e}");
        assert!(check_domain_id(300, "300").is_err());
    }

    #[test]
    fn ros_names_from_the_profile() {
        let n = |s: &str| ros_name("t", s, "aifnav_gateway").map(|n| n.to_string());
        assert_eq!(n("/scan").unwrap(), "/scan");
        assert_eq!(n("/camera/image_raw").unwrap(), "/camera/image_raw");
        assert_eq!(n("scan").unwrap(), "/scan");
        assert_eq!(n("navigate_to_pose").unwrap(), "/navigate_to_pose");
        let dds = |name: &str| {
            ros_name("t", name, "aifnav_gateway").unwrap().to_dds_name(
                "rq",
                &NodeName::new("/", "aifnav_gateway").unwrap(),
                "Request",
            )
        };
        assert_eq!(dds("navigate_to_pose"), "rq/navigate_to_poseRequest");
        assert_eq!(dds("/navigate_to_pose"), "rq/navigate_to_poseRequest");
        assert_eq!(n("~/pose").unwrap(), "/aifnav_gateway/pose");
        let e = n("/a__b").unwrap_err();
        assert!(e.to_string().starts_with("t = \"/a__b\""), "{e}");
        // Every shipped profile's names are taken.
        for robot in RobotProfile::builtin_names() {
            let p = RobotProfile::builtin(robot).unwrap();
            let t = &p.topics;
            for name in [
                &t.scan,
                &t.odom,
                &t.camera,
                &t.cmd_vel,
                &t.pose,
                &t.markers,
                &t.goal_pose,
                &t.goal_image,
                &t.navigate_to_pose,
            ] {
                n(name).unwrap();
            }
        }
    }

    #[test]
    fn qos_from_the_profile() {
        let q = aifnav_config::TopicsQos::default();
        let scan = qos_profile(&q.scan);
        assert_eq!(scan.reliability, Reliability::BestEffort);
        assert_eq!(scan.history, History::KeepLast { depth: 5 });
        let markers = qos_profile(&q.markers);
        assert_eq!(markers.durability, Durability::TransientLocal);
        assert!(matches!(
            qos_profile(&q.cmd_vel).reliability,
            Reliability::Reliable {
                when_full: WhenFull::Fail
            }
        ));
    }

    #[test]
    fn args() {
        let a = Args::parse_from([
            "aifnav-gateway",
            "--prefix",
            "t1",
            "--robot",
            "rosbot_xl",
            "--ros-domain-id",
            "9",
        ]);
        let cfg = GatewayConfig::from_args(&a).unwrap();
        assert_eq!(cfg.names.prefix(), "t1/");
        assert_eq!(cfg.domain_id, 9);
        assert_eq!(cfg.node_name, DEFAULT_NODE_NAME);
        assert!(cfg.profile.camera.panoramic);
        let a = Args::parse_from(["aifnav-gateway", "--ros-domain-id", "500"]);
        assert!(matches!(
            GatewayConfig::from_args(&a),
            Err(GatewayError::DomainId { .. })
        ));
    }

    #[test]
    fn handle_waits_for_updates() {
        let h = GatewayHandle::new();
        assert!(!h.is_stopped());
        let t = {
            let h = h.clone();
            std::thread::spawn(move || {
                let s = GatewayStats {
                    ros_read_errors: 3,
                    ..GatewayStats::default()
                };
                h.publish(&s);
            })
        };
        let s = h.wait_for(Duration::from_secs(10), |s| s.ros_read_errors == 3);
        assert_eq!(s.ros_read_errors, 3);
        t.join().unwrap();
        let last = h.wait_for(Duration::from_millis(10), |s| s.ready);
        assert!(!last.ready);
        assert_eq!(last.ros_read_errors, 3);
        h.stop();
        assert!(h.is_stopped());
    }
}
