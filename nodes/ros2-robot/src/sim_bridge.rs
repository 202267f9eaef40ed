//! Node `sim-ros2` (`aifnav node sim-ros2`): the simulator as a ROS 2 robot. The mirror
//! image of the gateway, on the robot's side of the wire:
//!
//! - the simulator's iceoryx2 `odom`, `scan` and `panorama` (on this node's `--prefix`,
//!   the robot's own, not the pipeline's) are published over DDS as a robot's drivers
//!   publish them: `nav_msgs/Odometry` on `topics.odom` (frame `topics.odom_frame`, child
//!   `topics.base_frame`), `sensor_msgs/LaserScan` on `topics.scan`, and each panorama as a
//!   360° camera's `sensor_msgs/Image` on `topics.camera` (see
//!   [`crate::translate::panorama_image`]); the simulator streams panoramas at
//!   `camera.rate_hz` with `--camera-stream`, as a camera does;
//! - `topics.cmd_vel` (`Twist`, or `TwistStamped` with `topics.cmd_vel_stamped`) from DDS
//!   goes to the simulator's `cmd_vel`; a non-finite command is dropped and counted.
//!
//! QoS per topic from the profile's `[topics.qos]`, as the gateway uses them. Sensor data
//! published before a subscriber matched is lost, as with any robot driver (the streams
//! go on); nothing here waits for the gateway. One loop blocks in an iceoryx2 WaitSet on
//! the simulator's topics and on the DDS poll's descriptor; SIGINT/SIGTERM end it.
//! With `--stats-file` the counters ([`BridgeCounters`]) are written as JSON at the end.

use std::path::PathBuf;
use std::time::Duration;

use aifnav_config::RobotProfile;
use aifnav_gateway::process::{DdsReadiness, publisher, ros_name, subscription};
use aifnav_gateway::ros::msg::geometry_msgs::{Twist, TwistStamped};
use aifnav_gateway::ros::msg::nav_msgs::Odometry;
use aifnav_gateway::ros::msg::sensor_msgs::{Image, LaserScan};
use aifnav_messages::{CmdVel, Odom, Scan, ServiceNames, Topic};
use aifnav_runtime::now_ns;
use aifnav_transport::{Bus, Flow, IpcError, run_loop, waitset};
use clap::Parser;
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use ros2_client::{Publisher, Subscription};
use serde::Serialize;

use crate::ros_node::{RobotError, RosNode, domain_id};
use crate::translate::{Frames, cmd_vel, laser_scan, odometry, panorama_image};

/// The ROS node name by default.
pub const DEFAULT_NODE_NAME: &str = "aifnav_sim_robot";
const TOKEN_CMD: Token = Token(0);

/// The command line of `aifnav node sim-ros2`.
#[derive(Debug, Parser)]
#[command(
    name = "aifnav-sim-ros2",
    about = "the simulator as a ROS 2 robot: its scans, odometry and panoramas over DDS, /cmd_vel from DDS"
)]
pub struct Args {
    /// The simulator's service prefix and the robot profile.
    #[command(flatten)]
    pub stack: aifnav_runtime::StackArgs,
    /// DDS domain (default: $ROS_DOMAIN_ID, else 0).
    #[arg(long)]
    pub ros_domain_id: Option<u16>,
    /// Name of the robot's ROS node.
    #[arg(long, default_value = DEFAULT_NODE_NAME)]
    pub node_name: String,
    /// On the way out, write the counters as JSON here.
    #[arg(long, value_name = "FILE")]
    pub stats_file: Option<PathBuf>,
}

/// What went over the wire.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct BridgeCounters {
    /// LaserScans published.
    pub scans: u64,
    /// Odometry messages published.
    pub odoms: u64,
    /// Camera images published.
    pub images: u64,
    /// Panoramas that could not become an image.
    pub image_errors: u64,
    /// Commands from DDS passed to the simulator.
    pub cmd_vels: u64,
    /// Non-finite commands dropped.
    pub rejected_cmd_vels: u64,
    /// ROS samples that did not decode.
    pub ros_read_errors: u64,
    /// ROS publishes that failed.
    pub ros_write_errors: u64,
}

enum CmdSub {
    Twist(Subscription<Twist>),
    Stamped(Subscription<TwistStamped>),
}

impl CmdSub {
    /// The next command, `Ok(None)` when there is none; `Err` for one that did not decode.
    fn take(&self) -> Result<Option<Twist>, String> {
        match self {
            CmdSub::Twist(s) => s
                .take()
                .map(|o| o.map(|(t, _)| t))
                .map_err(|e| e.to_string()),
            CmdSub::Stamped(s) => s
                .take()
                .map(|o| o.map(|(t, _)| t.twist))
                .map_err(|e| e.to_string()),
        }
    }
}

struct Ros {
    scan: Publisher<LaserScan>,
    odom: Publisher<Odometry>,
    camera: Publisher<Image>,
    cmd: CmdSub,
    poll: Poll,
    events: Events,
}

impl Ros {
    fn open(
        node: &mut RosNode,
        profile: &RobotProfile,
        node_name: &str,
    ) -> Result<Self, RobotError> {
        let t = &profile.topics;
        let n = |field, name: &str| ros_name(field, name, node_name);
        let node = &mut node.node;
        let scan = publisher(node, &n("topics.scan", &t.scan)?, &t.qos.scan)?;
        let odom = publisher(node, &n("topics.odom", &t.odom)?, &t.qos.odom)?;
        let camera = publisher(node, &n("topics.camera", &t.camera)?, &t.qos.camera)?;
        let cmd_n = n("topics.cmd_vel", &t.cmd_vel)?;
        let mut cmd = if t.cmd_vel_stamped {
            CmdSub::Stamped(subscription(node, &cmd_n, &t.qos.cmd_vel)?)
        } else {
            CmdSub::Twist(subscription(node, &cmd_n, &t.qos.cmd_vel)?)
        };
        let poll = Poll::new().map_err(RobotError::Poll)?;
        let reg = poll.registry();
        match &mut cmd {
            CmdSub::Twist(s) => reg.register(s, TOKEN_CMD, Interest::READABLE),
            CmdSub::Stamped(s) => reg.register(s, TOKEN_CMD, Interest::READABLE),
        }
        .map_err(RobotError::Poll)?;
        Ok(Self {
            scan,
            odom,
            camera,
            cmd,
            poll,
            events: Events::with_capacity(8),
        })
    }
}

/// Everything a run needs.
#[derive(Debug, Clone)]
pub struct BridgeConfig {
    /// The simulator's service names.
    pub names: ServiceNames,
    /// The robot.
    pub profile: RobotProfile,
    /// DDS domain.
    pub domain_id: u16,
    /// ROS node name.
    pub node_name: String,
}

/// Runs the bridge until SIGINT/SIGTERM; returns its counters.
pub fn run(cfg: &BridgeConfig) -> Result<BridgeCounters, RobotError> {
    let bus = Bus::new(cfg.names.clone(), "sim_ros2")?;
    let early_signal = bus.node().wait(Duration::ZERO).is_err();
    let scan_sub = bus.subscriber::<Scan>(Topic::Scan)?;
    let odom_sub = bus.subscriber::<Odom>(Topic::Odom)?;
    let pano_sub = bus.panorama_subscriber()?;
    let cmd_pub = bus.publisher::<CmdVel>(Topic::CmdVel)?;
    let mut node = RosNode::open(cfg.domain_id, &cfg.node_name)?;
    let mut ros = Ros::open(&mut node, &cfg.profile, &cfg.node_name)?;
    node.spin()?;
    let frames = Frames::from_profile(&cfg.profile);
    let scan_time = (1.0 / cfg.profile.control.rate_hz) as f32;
    let mut c = BridgeCounters::default();
    let mut once = [false; 4];
    let mut warn_once = |i: usize, msg: String| {
        if !once[i] {
            once[i] = true;
            tracing::warn!("{msg}");
        }
    };
    let result = (|| -> Result<(), RobotError> {
        if early_signal {
            return Ok(());
        }
        let ws = waitset()?;
        let attach_err = |e: iceoryx2::waitset::WaitSetAttachmentError| IpcError::WaitSet(e.into());
        let dds = DdsReadiness::new(&ros.poll).ok_or(RobotError::NoDdsDescriptor)?;
        let _g = [
            ws.attach_notification(&dds).map_err(attach_err)?,
            ws.attach_notification(scan_sub.listener())
                .map_err(attach_err)?,
            ws.attach_notification(odom_sub.listener())
                .map_err(attach_err)?,
            ws.attach_notification(pano_sub.listener())
                .map_err(attach_err)?,
        ];
        let mut manager = aifnav_runtime::readiness::ServiceManager::from_env("sim-ros2");
        tracing::info!(
            prefix = cfg.names.prefix(),
            robot = %cfg.profile.name,
            domain = cfg.domain_id,
            node = %cfg.node_name,
            "sim-ros2 ready: the simulator's sensors go out over DDS, cmd_vel comes in"
        );
        run_loop(
            &ws,
            &mut manager,
            "the simulator as a ROS 2 robot",
            |_| -> Result<Flow, RobotError> {
                match ros.poll.poll(&mut ros.events, Some(Duration::ZERO)) {
                    Ok(()) => {}
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(e) => return Err(RobotError::Poll(e)),
                }
                odom_sub.drain(|o| match ros.odom.publish(odometry(&o, &frames)) {
                    Ok(()) => c.odoms += 1,
                    Err(e) => {
                        c.ros_write_errors += 1;
                        warn_once(0, format!("cannot publish odometry: {e:?}"));
                    }
                })?;
                scan_sub.drain(|s| {
                    match ros.scan.publish(laser_scan(&s, &frames.scan, scan_time)) {
                        Ok(()) => c.scans += 1,
                        Err(e) => {
                            c.ros_write_errors += 1;
                            warn_once(0, format!("cannot publish a scan: {e:?}"));
                        }
                    }
                })?;
                pano_sub.drain(|h, px| match panorama_image(h, px, &frames.camera) {
                    Ok(img) => match ros.camera.publish(img) {
                        Ok(()) => c.images += 1,
                        Err(e) => {
                            c.ros_write_errors += 1;
                            warn_once(0, format!("cannot publish an image: {e:?}"));
                        }
                    },
                    Err(e) => {
                        c.image_errors += 1;
                        warn_once(1, format!("panorama not published: {e}"));
                    }
                })?;
                loop {
                    match ros.cmd.take() {
                        Ok(Some(t)) => match cmd_vel(&t, now_ns()) {
                            Some(cmd) => {
                                cmd_pub.send(cmd)?;
                                c.cmd_vels += 1;
                            }
                            None => {
                                c.rejected_cmd_vels += 1;
                                warn_once(2, format!("non-finite cmd_vel dropped: {t:?}"));
                            }
                        },
                        Ok(None) => break,
                        Err(e) => {
                            c.ros_read_errors += 1;
                            warn_once(3, format!("cmd_vel does not decode: {e}"));
                            break;
                        }
                    }
                }
                Ok(Flow::Continue)
            },
        )?;
        Ok(())
    })();
    drop(ros);
    node.shutdown();
    result?;
    tracing::info!(
        scans = c.scans,
        odoms = c.odoms,
        images = c.images,
        cmd_vels = c.cmd_vels,
        rejected_cmd_vels = c.rejected_cmd_vels,
        "sim-ros2 stopped"
    );
    Ok(c)
}

/// Parses `argv` (program name first) and runs the node until SIGINT/SIGTERM.
pub fn main_with_args<I, T>(argv: I) -> Result<(), RobotError>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let args = Args::parse_from(argv);
    let (names, profile) = args
        .stack
        .resolve()
        .map_err(aifnav_gateway::GatewayError::from)?;
    let cfg = BridgeConfig {
        names,
        profile,
        domain_id: domain_id(args.ros_domain_id)?,
        node_name: args.node_name.clone(),
    };
    let counters = run(&cfg)?;
    if let Some(path) = &args.stats_file
        && let Err(e) = aifnav_gateway::process::write_stats_file(path, &counters)
    {
        tracing::warn!("cannot write {}: {e}", path.display());
    }
    Ok(())
}
