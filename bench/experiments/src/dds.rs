//! `aifnav bench dds`: iceoryx2 against ros2-client DDS, side by side in one run, and the
//! gateway's own added latency (issue 8, item 5). Measured, never asserted.
//!
//! The same two payloads go four ways, one series after the other, in one process on the
//! host clock ([`now_ns`]):
//!
//! 1. **iceoryx2**, the stack's own ports (`aifnav_transport`): the 360-beam [`Scan`] on
//!    the `scan` service and a 1 MiB panorama (1024 × 341 `rgb8`, 1,047,552 bytes) on the
//!    `panorama` service, every pixel written into shared memory by the sender
//!    ([`aifnav_transport::PanoramaPub::send_with`]) after the clock is read, so the copy
//!    into shared memory is timed with the transport; the subscriber, woken by the event,
//!    borrows the sample (zero-copy). A second panorama row has the pixels written in
//!    place in the loan ([`aifnav_transport::PanoramaPub::loan`]) *before* the clock is
//!    read, as a camera driver that captures into shared memory has them, and times the
//!    transport alone (send, wake-up, the subscriber holding the sample), as the DDS row
//!    times DDS from a message that is ready: issue 8's 100× target is judged on it.
//! 2. **ros2-client DDS** (RustDDS over UDP on loopback): the same scan as a
//!    `sensor_msgs/LaserScan` (360 ranges and 360 intensities) and the same pixels as a
//!    `sensor_msgs/Image`, from one DDS participant to another, with the QoS the robot
//!    profile gives the gateway's scan and camera topics (best effort by default); the
//!    subscriber takes the decoded message.
//! 3. **Through the gateway**: the real gateway ([`aifnav_gateway::run`], its own DDS
//!    participant, in a thread) subscribes the ROS topics and publishes into iceoryx2,
//!    where a subscriber takes the result: the whole way from the DDS publish to the
//!    stack. Each image is captured as on a robot: a motion result arms the capture first.
//! 4. **The gateway's own part**: for each of those samples, from the moment RustDDS in
//!    the gateway had it (its reception stamp) to the moment the gateway's iceoryx2 send
//!    returned ([`aifnav_gateway::PublishLatency`], recorded by the gateway's loop itself).
//!
//! 5. **Subscribers spinning**: the direct iceoryx2 rows (the scan, the in-place panorama)
//!    and the direct DDS rows again, with the subscriber's thread busy-polling (`receive`
//!    or `take` in a loop) instead of sleeping until woken (a WaitSet on the port's
//!    event; mio for DDS): the transports without a sleeping thread's wake-up, which on
//!    this machine costs most of iceoryx2's one-way time. Under the default scheduling
//!    only: under `SCHED_FIFO` the kernel's real-time bandwidth limit stalls a thread that
//!    never sleeps.
//!
//! Every series is lock-step at `rate_hz` at most: a sample is sent once the one before
//! arrived (or was given up after `timeout`, counted as lost), so latencies do not queue.
//! Warm-up samples (discovery, page faults, first fragments) are sent and not counted.
//!
//! DDS runs inside a network namespace of this process's own
//! ([`enter_own_network_namespace`]: only loopback, with multicast), so nothing reaches a
//! real network.

use std::collections::BTreeSet;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

use aifnav_config::RobotProfile;
use aifnav_gateway::core::scan::{ScanConfig, scan_into};
use aifnav_gateway::process::{publisher, ros_name, subscription};
use aifnav_gateway::ros::msg::builtin_interfaces::Time;
use aifnav_gateway::ros::msg::geometry_msgs::Quaternion;
use aifnav_gateway::ros::msg::nav_msgs::Odometry;
use aifnav_gateway::ros::msg::sensor_msgs::{Image, LaserScan};
use aifnav_gateway::ros::msg::std_msgs::Header;
use aifnav_gateway::{Channel, GatewayConfig, GatewayHandle, GatewayStats};
use aifnav_launch::supervisor::LatencyStats;
use aifnav_messages::{
    Goal, MotionOutcome, MotionResult, PanoramaHeader, PixelEncoding, Scan, ServiceNames,
    StampChain, Topic,
};
use aifnav_runtime::now_ns;
use aifnav_transport::{Bus, waitset};
use iceoryx2::prelude::CallbackProgression;
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use ros2_client::{Context, ContextOptions, Node, NodeName, NodeOptions, Publisher};
use serde::Serialize;

/// Panorama width and height: 1024 × 341 × 3 = 1,047,552 bytes.
pub const IMAGE_WIDTH: u32 = 1024;
pub const IMAGE_HEIGHT: u32 = 341;
/// Beams of the scan.
pub const BEAMS: usize = 360;
/// The robot profile the gateway runs with (its camera resized to the panorama above).
pub const PROFILE: &str = "rosbot_xl";
/// The marker comments of the section this benchmark writes into `bench/RESULTS.md`.
pub const BEGIN: &str = "<!-- BEGIN dds-latency: written by `aifnav bench dds --results FILE`, regenerated on every run -->";
pub const END: &str = "<!-- END dds-latency -->";

const DDS_SCAN_TOPIC: &str = "/aifnav_bench/scan";
const DDS_IMAGE_TOPIC: &str = "/aifnav_bench/image";
/// Longest wait for discovery, the gateway's start and a capture trigger.
const SETUP_TIMEOUT: Duration = Duration::from_secs(30);

/// Why the benchmark could not run.
#[derive(Debug, thiserror::Error)]
pub enum DdsBenchError {
    /// A setting.
    #[error("{field} = {value}: {reason}")]
    Invalid {
        field: &'static str,
        value: String,
        reason: &'static str,
    },
    /// iceoryx2.
    #[error(transparent)]
    Ipc(#[from] aifnav_transport::IpcError),
    /// A service name.
    #[error(transparent)]
    Names(#[from] aifnav_messages::PrefixError),
    /// The gateway, or a DDS entity made with its helpers.
    #[error(transparent)]
    Gateway(#[from] aifnav_gateway::GatewayError),
    /// Anything else on the DDS side.
    #[error("DDS: {0}")]
    Dds(String),
    /// Something did not happen in time.
    #[error("timed out: {0}")]
    Timeout(String),
    /// A worker thread.
    #[error("thread: {0}")]
    Thread(String),
    /// The real-time scheduling policy could not be set.
    #[error(
        "SCHED_FIFO priority {priority}: {source} (needs root, CAP_SYS_NICE or an \
         RLIMIT_RTPRIO of at least {priority})"
    )]
    Scheduling {
        /// The priority asked for.
        priority: i32,
        /// What `sched_setscheduler` said.
        source: std::io::Error,
    },
}

/// The CPU scheduling a run's threads have.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Scheduling {
    /// The default time-sharing policy (`SCHED_OTHER`), as the nodes run unless told.
    Default,
    /// Real-time first-in first-out at this priority (1–99), as a robot PC would give the
    /// gateway (`CPUSchedulingPolicy=fifo` in its systemd unit, or `chrt -f`).
    Fifo(i32),
}

impl std::fmt::Display for Scheduling {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Default => f.write_str("SCHED_OTHER (the default)"),
            Self::Fifo(p) => write!(f, "SCHED_FIFO priority {p}"),
        }
    }
}

/// Sets the calling thread's scheduling; threads it starts afterwards inherit it.
fn set_scheduling(s: Scheduling) -> Result<(), DdsBenchError> {
    let fifo = match s {
        Scheduling::Default => None,
        Scheduling::Fifo(p) => Some(p),
    };
    aifnav_gateway::sched::set_thread_fifo(fifo).map_err(|source| DdsBenchError::Scheduling {
        priority: fifo.unwrap_or(0),
        source,
    })
}

/// Settings of one run.
#[derive(Debug, Clone)]
pub struct DdsBenchConfig {
    /// Measured samples per series.
    pub samples: usize,
    /// Unmeasured samples before each series.
    pub warmup: usize,
    /// At most this many samples a second (lock-step below it).
    pub rate_hz: f64,
    /// A sample not received within this is lost.
    pub timeout: Duration,
    /// DDS domain (inside the namespace).
    pub domain_id: u16,
    /// Progress on stderr.
    pub progress: bool,
    /// Also measure every series a second time with every thread of the run under
    /// `SCHED_FIFO` at this priority (1–99), after the run under the default policy.
    pub sched_fifo: Option<i32>,
}

impl Default for DdsBenchConfig {
    fn default() -> Self {
        Self {
            samples: 1000,
            warmup: 100,
            rate_hz: 50.0,
            timeout: Duration::from_millis(500),
            domain_id: 0,
            progress: false,
            sched_fifo: None,
        }
    }
}

impl DdsBenchConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), DdsBenchError> {
        let bad = |field, value: String, reason| {
            Err(DdsBenchError::Invalid {
                field,
                value,
                reason,
            })
        };
        if self.samples == 0 {
            return bad("samples", "0".into(), "must be at least 1");
        }
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 10_000.0) {
            return bad("rate_hz", self.rate_hz.to_string(), "must be in (0, 10000]");
        }
        if self.timeout.is_zero() {
            return bad("timeout", "0".into(), "must be positive");
        }
        if self.domain_id > aifnav_gateway::process::MAX_DOMAIN_ID {
            return bad("domain_id", self.domain_id.to_string(), "must be 0..=232");
        }
        if let Some(p) = self.sched_fifo
            && !(1..=99).contains(&p)
        {
            return bad("sched_fifo", p.to_string(), "must be a priority in 1..=99");
        }
        Ok(())
    }
}

/// One series: a transport and a payload.
#[derive(Debug, Clone, Serialize)]
pub struct Series {
    /// `iceoryx2`, `dds`, `gateway` (DDS publish → iceoryx2 subscriber) or
    /// `gateway_added` (the gateway's DDS reception → its iceoryx2 send returned).
    pub path: &'static str,
    /// `scan` or `image`.
    pub payload: &'static str,
    /// Bytes of the payload on this path (the stack's message, or the CDR sample).
    pub bytes: usize,
    /// Samples sent after the warm-up.
    pub sent: usize,
    /// Of those, never received within the timeout.
    pub lost: usize,
    /// One-way latency of the received ones, ms.
    pub latency: LatencyStats,
}

/// What one run measured.
#[derive(Debug, Clone, Serialize)]
pub struct DdsBenchReport {
    pub samples: usize,
    pub warmup: usize,
    pub rate_hz: f64,
    pub series: Vec<Series>,
    /// DDS p50 / iceoryx2 p50 and DDS p99 / iceoryx2 p99 of the panorama, the pixels
    /// written into the loan after the stamp (the copy timed as transport).
    pub image_ratio_p50: f64,
    pub image_ratio_p99: f64,
    /// The same with the pixels written in place before the stamp (as a driver that
    /// captures into shared memory): the transport alone, as the DDS row times DDS from a
    /// ready message. Issue 8's 100× target is judged on this one.
    pub image_in_place_ratio_p50: f64,
    pub image_in_place_ratio_p99: f64,
    /// The same for the scan.
    pub scan_ratio_p50: f64,
    pub scan_ratio_p99: f64,
    /// The in-place panorama's ratios with both subscribers busy-polling (spinning)
    /// instead of sleeping until woken: the transports without the thread wake-up
    /// (`None` in a run without those rows: the one under `SCHED_FIFO`).
    pub image_spin_ratio_p50: Option<f64>,
    pub image_spin_ratio_p99: Option<f64>,
    /// The same for the scan.
    pub scan_spin_ratio_p50: Option<f64>,
    pub scan_spin_ratio_p99: Option<f64>,
    /// `/proc/loadavg` (1, 5, 15 min) before and after the run.
    pub load_before: Option<[f64; 3]>,
    pub load_after: Option<[f64; 3]>,
    pub wall_time_s: f64,
    /// The scheduling every thread of the run had.
    pub scheduling: Scheduling,
}

impl DdsBenchReport {
    /// The series of `path` and `payload`.
    pub fn get(&self, path: &str, payload: &str) -> Option<&Series> {
        self.series
            .iter()
            .find(|s| s.path == path && s.payload == payload)
    }
}

pub use aifnav_gateway::netns::enter_own_network_namespace;

/// Which receiver busy-polls (spins) instead of sleeping until woken: nobody, the
/// iceoryx2 receiver's direct ports, or the DDS receiver.
const SPIN_NONE: u8 = 0;
const SPIN_IOX: u8 = 1;
const SPIN_DDS: u8 = 2;

/// Runs `f` with receiver `who` busy-polling, then puts every receiver back to sleeping
/// until woken (also when `f` fails).
fn with_spinning<T>(
    spin: &AtomicU8,
    who: u8,
    f: impl FnOnce() -> Result<T, DdsBenchError>,
) -> Result<T, DdsBenchError> {
    spin.store(who, Ordering::SeqCst);
    let r = f();
    spin.store(SPIN_NONE, Ordering::SeqCst);
    r
}

/// Which way a sample went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Way {
    IoxScan,
    IoxImage,
    DdsScan,
    DdsImage,
    GatewayScan,
    GatewayImage,
}

/// A sample taken by a receiver: its stamp (which sample) and when.
#[derive(Debug, Clone, Copy)]
struct Arrival {
    way: Way,
    sensor_ns: u64,
    at_ns: u64,
}

fn load_average() -> Option<[f64; 3]> {
    let s = std::fs::read_to_string("/proc/loadavg").ok()?;
    let mut it = s.split_whitespace().map(|x| x.parse::<f64>().ok());
    Some([it.next()??, it.next()??, it.next()??])
}

fn ros_time(ns: u64) -> Time {
    Time {
        sec: (ns / 1_000_000_000) as i32,
        nanosec: (ns % 1_000_000_000) as u32,
    }
}

fn stamp_ns(t: &Time) -> u64 {
    u64::try_from(t.sec).unwrap_or(0) * 1_000_000_000 + u64::from(t.nanosec)
}

fn header(frame: &str) -> Header {
    Header {
        stamp: ros_time(now_ns()),
        frame_id: frame.into(),
    }
}

/// The scan every path sends (360 ranges, 360 intensities).
pub fn laser_scan() -> LaserScan {
    let inc = std::f32::consts::TAU / BEAMS as f32;
    LaserScan {
        header: header("base_scan"),
        angle_min: 0.0,
        angle_max: inc * (BEAMS - 1) as f32,
        angle_increment: inc,
        time_increment: 0.000_1,
        scan_time: 0.1,
        range_min: 0.12,
        range_max: 12.0,
        ranges: (0..BEAMS).map(|i| 0.5 + (i % 97) as f32 * 0.1).collect(),
        intensities: (0..BEAMS).map(|i| (i % 7) as f32).collect(),
    }
}

/// The panorama every path sends.
pub fn panorama_image() -> Image {
    let step = IMAGE_WIDTH * 3;
    Image {
        header: header("camera"),
        height: IMAGE_HEIGHT,
        width: IMAGE_WIDTH,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step,
        data: (0..(step * IMAGE_HEIGHT) as usize)
            .map(|i| (i % 251) as u8)
            .collect(),
    }
}

fn odometry(frame: &str, child: &str) -> Odometry {
    let mut o = Odometry {
        header: header(frame),
        child_frame_id: child.into(),
        ..Odometry::default()
    };
    o.pose.pose.orientation = Quaternion::from_yaw(0.0);
    o
}

/// The gateway's profile: rosbot_xl with the benchmark's camera size.
fn profile() -> Result<RobotProfile, DdsBenchError> {
    let mut p = RobotProfile::builtin(PROFILE).map_err(|e| DdsBenchError::Dds(e.to_string()))?;
    p.camera.width = IMAGE_WIDTH;
    p.camera.height = IMAGE_HEIGHT;
    Ok(p)
}

fn dds<E: std::fmt::Display>(what: &str) -> impl FnOnce(E) -> DdsBenchError + '_ {
    move |e| DdsBenchError::Dds(format!("{what}: {e}"))
}

fn ros_node(domain_id: u16, name: &str) -> Result<Node, DdsBenchError> {
    let context = Context::with_options(ContextOptions::new().domain_id(domain_id))
        .map_err(dds("create a DDS participant"))?;
    let mut node = context
        .new_node(
            NodeName::new("/", name).map_err(dds("node name"))?,
            NodeOptions::new(),
        )
        .map_err(dds("create a ROS node"))?;
    // The spinner keeps the node's view of the graph (matched counts) up to date; it
    // ends when the node is dropped.
    let spinner = node.spinner().map_err(dds("start the ROS spinner"))?;
    std::thread::Builder::new()
        .name(format!("{name}-spin"))
        .spawn(move || {
            let _ = futures::executor::block_on(spinner.spin());
        })
        .map_err(|e| DdsBenchError::Thread(e.to_string()))?;
    Ok(node)
}

/// Blocks until `done` or `timeout` (discovery: checked every 20 ms).
fn wait_until(what: &str, mut done: impl FnMut() -> bool) -> Result<(), DdsBenchError> {
    let deadline = Instant::now() + SETUP_TIMEOUT;
    while !done() {
        if Instant::now() > deadline {
            return Err(DdsBenchError::Timeout(format!(
                "{what} within {SETUP_TIMEOUT:?}"
            )));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(())
}

/// The iceoryx2 receiver: the direct ports and the gateway's, one WaitSet.
fn iox_receiver(
    direct: ServiceNames,
    gateway: ServiceNames,
    stop: Arc<AtomicBool>,
    spin: Arc<AtomicU8>,
    tx: mpsc::Sender<Arrival>,
    ready: mpsc::Sender<Result<(), DdsBenchError>>,
) {
    let opened = (|| -> Result<_, DdsBenchError> {
        let d = Bus::new(direct, "aifnav_bench_dds_iox_rx")?;
        let g = Bus::new(gateway, "aifnav_bench_dds_gw_rx")?;
        Ok((
            d.subscriber::<Scan>(Topic::Scan)?,
            d.panorama_subscriber()?,
            g.subscriber::<Scan>(Topic::Scan)?,
            g.panorama_subscriber()?,
            waitset()?,
            (d, g),
        ))
    })();
    let (ds, dp, gs, gp, ws, _buses) = match opened {
        Ok(x) => {
            let _ = ready.send(Ok(()));
            x
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    let guards = (
        ws.attach_notification(ds.listener()),
        ws.attach_notification(dp.listener()),
        ws.attach_notification(gs.listener()),
        ws.attach_notification(gp.listener()),
        ws.attach_interval(Duration::from_millis(50)),
    );
    let push = |way, sensor_ns| {
        let _ = tx.send(Arrival {
            way,
            sensor_ns,
            at_ns: now_ns(),
        });
    };
    let direct = || {
        let _ = ds.drain(|s| push(Way::IoxScan, s.stamps.sensor_ns));
        let _ = dp.drain(|h, px| {
            std::hint::black_box((px.first(), px.last()));
            push(Way::IoxImage, h.stamps.sensor_ns)
        });
    };
    while !stop.load(Ordering::SeqCst) {
        if spin.load(Ordering::Relaxed) == SPIN_IOX {
            // Busy-polling: the sample is taken as soon as it is in shared memory.
            direct();
            std::hint::spin_loop();
            continue;
        }
        let _ = ws.wait_and_process_once(|_| {
            direct();
            let _ = gs.drain(|s| push(Way::GatewayScan, s.stamps.sensor_ns));
            let _ = gp.drain(|h, px| {
                std::hint::black_box((px.first(), px.last()));
                push(Way::GatewayImage, h.stamps.sensor_ns)
            });
            CallbackProgression::Continue
        });
    }
    drop(guards);
}

/// The DDS receiver: its own participant, both benchmark topics, woken by mio.
fn dds_receiver(
    domain_id: u16,
    profile: RobotProfile,
    stop: Arc<AtomicBool>,
    spin: Arc<AtomicU8>,
    tx: mpsc::Sender<Arrival>,
    ready: mpsc::Sender<Result<(), DdsBenchError>>,
) {
    let opened = (|| -> Result<_, DdsBenchError> {
        let mut node = ros_node(domain_id, "aifnav_bench_dds_rx")?;
        let q = &profile.topics.qos;
        let mut scan =
            subscription::<LaserScan>(&mut node, &ros_name("scan", DDS_SCAN_TOPIC, "x")?, &q.scan)?;
        let mut image = subscription::<Image>(
            &mut node,
            &ros_name("image", DDS_IMAGE_TOPIC, "x")?,
            &q.camera,
        )?;
        let poll = Poll::new().map_err(dds("mio poll"))?;
        poll.registry()
            .register(&mut scan, Token(0), Interest::READABLE)
            .map_err(dds("register"))?;
        poll.registry()
            .register(&mut image, Token(1), Interest::READABLE)
            .map_err(dds("register"))?;
        Ok((node, scan, image, poll))
    })();
    let (_node, scan, image, mut poll) = match opened {
        Ok(x) => {
            let _ = ready.send(Ok(()));
            x
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    let mut events = Events::with_capacity(8);
    while !stop.load(Ordering::SeqCst) {
        if spin.load(Ordering::Relaxed) == SPIN_DDS {
            // Busy-polling: `take` as soon as RustDDS has the sample in its reader.
            std::hint::spin_loop();
        } else if let Err(e) = poll.poll(&mut events, Some(Duration::from_millis(50)))
            && e.kind() != std::io::ErrorKind::Interrupted
        {
            return;
        }
        while let Ok(Some((m, _))) = scan.take() {
            let at_ns = now_ns();
            let _ = tx.send(Arrival {
                way: Way::DdsScan,
                sensor_ns: stamp_ns(&m.header.stamp),
                at_ns,
            });
        }
        while let Ok(Some((m, _))) = image.take() {
            let at_ns = now_ns();
            let _ = tx.send(Arrival {
                way: Way::DdsImage,
                sensor_ns: stamp_ns(&m.header.stamp),
                at_ns,
            });
        }
    }
}

/// What one series gave: latencies of the measured samples and their stamps.
struct Measured {
    latencies_ns: Vec<u64>,
    stamps: BTreeSet<u64>,
    sent: usize,
    lost: usize,
}

struct Runner<'a> {
    cfg: &'a DdsBenchConfig,
    rx: &'a mpsc::Receiver<Arrival>,
    last_stamp: u64,
}

impl Runner<'_> {
    /// A fresh stamp, later than every one before (it names the sample).
    fn stamp(&mut self) -> u64 {
        self.last_stamp = now_ns().max(self.last_stamp + 1);
        self.last_stamp
    }

    /// Sends warm-up + samples lock-step; `prepare(i)` runs before the stamp is taken,
    /// `send(stamp)` sends one sample stamped `stamp` (the clock reading right before).
    fn series(
        &mut self,
        label: &str,
        way: Way,
        mut prepare: impl FnMut(usize) -> Result<(), DdsBenchError>,
        mut send: impl FnMut(u64) -> Result<(), DdsBenchError>,
    ) -> Result<Measured, DdsBenchError> {
        let period = Duration::from_secs_f64(1.0 / self.cfg.rate_hz);
        let total = self.cfg.warmup + self.cfg.samples;
        let mut m = Measured {
            latencies_ns: Vec::with_capacity(self.cfg.samples),
            stamps: BTreeSet::new(),
            sent: 0,
            lost: 0,
        };
        let start = Instant::now();
        for i in 0..total {
            prepare(i)?;
            let stamp = self.stamp();
            send(stamp)?;
            let deadline = Instant::now() + self.cfg.timeout;
            let mut got = None;
            loop {
                let left = deadline.saturating_duration_since(Instant::now());
                match self.rx.recv_timeout(left) {
                    Ok(a) if a.way == way && a.sensor_ns == stamp => {
                        got = Some(a.at_ns.saturating_sub(stamp));
                        break;
                    }
                    // A late sample of an earlier step, or of another way.
                    Ok(_) => {}
                    Err(mpsc::RecvTimeoutError::Timeout) => break,
                    Err(mpsc::RecvTimeoutError::Disconnected) => {
                        return Err(DdsBenchError::Thread("a receiver ended".into()));
                    }
                }
            }
            if i >= self.cfg.warmup {
                m.sent += 1;
                m.stamps.insert(stamp);
                match got {
                    Some(ns) => m.latencies_ns.push(ns),
                    None => m.lost += 1,
                }
            }
            if let Some(wait) =
                (start + period * (i as u32 + 1)).checked_duration_since(Instant::now())
            {
                std::thread::sleep(wait);
            }
        }
        if self.cfg.progress {
            let l = LatencyStats::from_ns(m.latencies_ns.clone());
            eprintln!(
                "{label}: p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms, {} lost of {}",
                l.p50_ms, l.p99_ms, l.max_ms, m.lost, m.sent
            );
        }
        Ok(m)
    }
}

fn series(path: &'static str, payload: &'static str, bytes: usize, m: &Measured) -> Series {
    Series {
        path,
        payload,
        bytes,
        sent: m.sent,
        lost: m.lost,
        latency: LatencyStats::from_ns(m.latencies_ns.clone()),
    }
}

fn cdr_len<M: Serialize>(m: &M) -> usize {
    aifnav_gateway::ros::cdr::to_payload(m).map_or(0, |v| v.len())
}

fn ratio(a: f64, b: f64) -> f64 {
    if b > 0.0 { a / b } else { f64::NAN }
}

/// Runs the benchmark. DDS must be confined first ([`enter_own_network_namespace`]).
/// [`run`] under the default scheduling and then, with [`DdsBenchConfig::sched_fifo`],
/// once more with every thread of the run under `SCHED_FIFO` (set on the calling thread,
/// inherited by every thread the run starts; the calling thread's policy is restored
/// afterwards): the two runs side by side, in one invocation.
pub fn run_all(cfg: &DdsBenchConfig) -> Result<Vec<DdsBenchReport>, DdsBenchError> {
    cfg.validate()?;
    let mut reports = vec![run(cfg, true)?];
    if let Some(p) = cfg.sched_fifo {
        set_scheduling(Scheduling::Fifo(p))?;
        let r = run(cfg, false);
        set_scheduling(Scheduling::Default)?;
        let mut r = r?;
        r.scheduling = Scheduling::Fifo(p);
        reports.push(r);
    }
    Ok(reports)
}

/// One run of every series, under the calling thread's scheduling; `spinning`: with the
/// rows whose subscriber busy-polls (not under `SCHED_FIFO`: the kernel's real-time
/// bandwidth limit, 950 ms of every second by default, stalls a real-time thread that
/// never sleeps for the rest of the second: 42 ms p99 measured).
pub fn run(cfg: &DdsBenchConfig, spinning: bool) -> Result<DdsBenchReport, DdsBenchError> {
    cfg.validate()?;
    let started = Instant::now();
    let load_before = load_average();
    let profile = profile()?;
    let tag = format!("{}_{}", std::process::id(), now_ns() % 1_000_000_000);
    let direct = ServiceNames::new(&format!("aifnav_bench_dds/{tag}/iox/"))?;
    let gw_names = ServiceNames::new(&format!("aifnav_bench_dds/{tag}/gw/"))?;
    let stop = Arc::new(AtomicBool::new(false));
    let spin = Arc::new(AtomicU8::new(SPIN_NONE));
    let (tx, rx) = mpsc::channel();

    let spawn = |name: &str, f: Box<dyn FnOnce() + Send>| {
        std::thread::Builder::new()
            .name(name.into())
            .spawn(f)
            .map_err(|e| DdsBenchError::Thread(e.to_string()))
    };
    let (ready_tx, ready) = mpsc::channel();
    let iox_rx = {
        let (d, g, s, sp, t, r) = (
            direct.clone(),
            gw_names.clone(),
            Arc::clone(&stop),
            Arc::clone(&spin),
            tx.clone(),
            ready_tx.clone(),
        );
        spawn(
            "bench-iox-rx",
            Box::new(move || iox_receiver(d, g, s, sp, t, r)),
        )?
    };
    let dds_rx = {
        let (p, s, sp, t, r) = (
            profile.clone(),
            Arc::clone(&stop),
            Arc::clone(&spin),
            tx,
            ready_tx,
        );
        let domain = cfg.domain_id;
        spawn(
            "bench-dds-rx",
            Box::new(move || dds_receiver(domain, p, s, sp, t, r)),
        )?
    };
    for _ in 0..2 {
        ready
            .recv_timeout(SETUP_TIMEOUT)
            .map_err(|_| DdsBenchError::Timeout("the receivers to open their ports".into()))??;
    }

    // The gateway, as `aifnav node gateway` runs it, with its latency records on.
    let handle = GatewayHandle::new();
    handle.record_publish_latencies();
    let gw_cfg = GatewayConfig {
        names: gw_names.clone(),
        profile: profile.clone(),
        domain_id: cfg.domain_id,
        node_name: "aifnav_bench_gateway".into(),
    };
    let gateway = {
        let h = handle.clone();
        std::thread::Builder::new()
            .name("bench-gateway".into())
            .spawn(move || aifnav_gateway::run(&gw_cfg, Some(&h)))
            .map_err(|e| DdsBenchError::Thread(e.to_string()))?
    };

    let spin = spinning.then_some(&*spin);
    let result = measure(cfg, &profile, &direct, &gw_names, &handle, &rx, spin);
    stop.store(true, Ordering::SeqCst);
    handle.stop();
    let gw = gateway
        .join()
        .map_err(|_| DdsBenchError::Thread("the gateway panicked".into()))?;
    let _ = iox_rx.join();
    let _ = dds_rx.join();
    let mut report = result?;
    gw?;
    report.load_before = load_before;
    report.load_after = load_average();
    report.wall_time_s = started.elapsed().as_secs_f64();
    Ok(report)
}

fn measure(
    cfg: &DdsBenchConfig,
    profile: &RobotProfile,
    direct: &ServiceNames,
    gw_names: &ServiceNames,
    handle: &GatewayHandle,
    rx: &mpsc::Receiver<Arrival>,
    spin: Option<&AtomicU8>,
) -> Result<DdsBenchReport, DdsBenchError> {
    let mut runner = Runner {
        cfg,
        rx,
        last_stamp: 0,
    };
    let laser = laser_scan();
    let image = panorama_image();
    let pixels = image.data.clone();
    let mut scan = Box::new(Scan::default());
    scan_into(&laser, &ScanConfig::default(), now_ns(), &mut scan)
        .map_err(|e| DdsBenchError::Dds(format!("the benchmark's scan: {e}")))?;
    let mut out = Vec::new();

    // 1. iceoryx2, the stack's ports.
    {
        let bus = Bus::new(direct.clone(), "aifnav_bench_dds_iox_tx")?;
        let scan_pub = bus.publisher::<Scan>(Topic::Scan)?;
        let pano_pub = bus.panorama_publisher(pixels.len())?;
        wait_until("the iceoryx2 subscribers", || {
            scan_pub.connections().at_least(1) && pano_pub.connections().at_least(1)
        })?;
        let mut send_scan = |stamp| {
            scan.stamps = StampChain::ingest(stamp, stamp);
            Ok(scan_pub.send(*scan)?)
        };
        let m = runner.series("iceoryx2 scan", Way::IoxScan, |_| Ok(()), &mut send_scan)?;
        out.push(series("iceoryx2", "scan", size_of::<Scan>(), &m));
        let m = runner.series(
            "iceoryx2 panorama",
            Way::IoxImage,
            |_| Ok(()),
            |stamp| {
                let h = image_header(stamp)?;
                Ok(pano_pub.send_with(h, pixels.len(), |buf| {
                    buf.write_copy_of_slice(&pixels);
                })?)
            },
        )?;
        out.push(series(
            "iceoryx2",
            "image",
            pixels.len() + size_of::<PanoramaHeader>(),
            &m,
        ));
        // The same panorama written in place before the stamp, as a camera driver that
        // captures into shared memory has it: the loan is filled in `prepare`, the clock
        // read after it, so only the transport is timed (send, wake-up, the subscriber
        // holding the sample), as the DDS rows time theirs from a ready message.
        let loan = std::cell::RefCell::new(None);
        let fill_loan = |_| {
            let mut l = pano_pub.loan(pixels.len())?;
            l.payload_mut().write_copy_of_slice(&pixels);
            *loan.borrow_mut() = Some(l);
            Ok(())
        };
        let send_loan = |stamp| {
            let h = image_header(stamp)?;
            let l = loan
                .borrow_mut()
                .take()
                .ok_or_else(|| DdsBenchError::Thread("no loan prepared".into()))?;
            Ok(l.send(h)?)
        };
        let m = runner.series(
            "iceoryx2 panorama, written in place before the stamp",
            Way::IoxImage,
            &fill_loan,
            &send_loan,
        )?;
        out.push(series(
            "iceoryx2_in_place",
            "image",
            pixels.len() + size_of::<PanoramaHeader>(),
            &m,
        ));
        // The scan and the in-place panorama again, the subscriber busy-polling: the
        // transport without the wake-up of a sleeping thread.
        if let Some(spin) = spin {
            let (scan_m, image_m) = with_spinning(spin, SPIN_IOX, || {
                let scan_m = runner.series(
                    "iceoryx2 scan, subscriber spinning",
                    Way::IoxScan,
                    |_| Ok(()),
                    &mut send_scan,
                )?;
                let image_m = runner.series(
                    "iceoryx2 panorama, written in place before the stamp, subscriber spinning",
                    Way::IoxImage,
                    &fill_loan,
                    &send_loan,
                )?;
                Ok((scan_m, image_m))
            })?;
            out.push(series("iceoryx2_spin", "scan", size_of::<Scan>(), &scan_m));
            out.push(series(
                "iceoryx2_in_place_spin",
                "image",
                pixels.len() + size_of::<PanoramaHeader>(),
                &image_m,
            ));
        }
    }

    // 2. ros2-client DDS, participant to participant.
    let mut node = ros_node(cfg.domain_id, "aifnav_bench_dds_tx")?;
    let q = &profile.topics.qos;
    let scan_tx: Publisher<LaserScan> =
        publisher(&mut node, &ros_name("scan", DDS_SCAN_TOPIC, "x")?, &q.scan)?;
    let image_tx: Publisher<Image> = publisher(
        &mut node,
        &ros_name("image", DDS_IMAGE_TOPIC, "x")?,
        &q.camera,
    )?;
    wait_until("the benchmark's DDS subscriber to match", || {
        scan_tx.get_subscription_count(&node) >= 1 && image_tx.get_subscription_count(&node) >= 1
    })?;
    let publish_scan = |p: &Publisher<LaserScan>, stamp: u64| {
        let mut l = laser.clone();
        l.header.stamp = ros_time(stamp);
        p.publish(l).map_err(dds("publish a LaserScan"))
    };
    let m = runner.series(
        "DDS scan",
        Way::DdsScan,
        |_| Ok(()),
        |stamp| publish_scan(&scan_tx, stamp),
    )?;
    out.push(series("dds", "scan", cdr_len(&laser), &m));
    // The image is cloned before the stamp is taken: a driver has its buffer ready.
    let next: std::cell::Cell<Option<Image>> = std::cell::Cell::new(None);
    let publish_image = |p: &Publisher<Image>, stamp: u64| {
        let mut i = next.take().unwrap_or_else(|| image.clone());
        i.header.stamp = ros_time(stamp);
        p.publish(i).map_err(dds("publish an Image"))
    };
    let ready_image = |_| {
        next.set(Some(image.clone()));
        Ok(())
    };
    let send_image = |stamp| publish_image(&image_tx, stamp);
    let m = runner.series("DDS image", Way::DdsImage, &ready_image, &send_image)?;
    out.push(series("dds", "image", cdr_len(&image), &m));
    // Both again with the DDS subscriber busy-polling `take`.
    if let Some(spin) = spin {
        let (scan_m, image_m) = with_spinning(spin, SPIN_DDS, || {
            let scan_m = runner.series(
                "DDS scan, subscriber spinning",
                Way::DdsScan,
                |_| Ok(()),
                |stamp| publish_scan(&scan_tx, stamp),
            )?;
            let image_m = runner.series(
                "DDS image, subscriber spinning",
                Way::DdsImage,
                &ready_image,
                &send_image,
            )?;
            Ok((scan_m, image_m))
        })?;
        out.push(series("dds_spin", "scan", cdr_len(&laser), &scan_m));
        out.push(series("dds_spin", "image", cdr_len(&image), &image_m));
    }

    // 3 and 4. Through the gateway.
    let t = &profile.topics;
    let gw_scan: Publisher<LaserScan> =
        publisher(&mut node, &ros_name("topics.scan", &t.scan, "x")?, &q.scan)?;
    let gw_odom: Publisher<Odometry> =
        publisher(&mut node, &ros_name("topics.odom", &t.odom, "x")?, &q.odom)?;
    let gw_image: Publisher<Image> = publisher(
        &mut node,
        &ros_name("topics.camera", &t.camera, "x")?,
        &q.camera,
    )?;
    let matched = |s: &GatewayStats| {
        s.ready
            && s.matched.scan_publishers >= 1
            && s.matched.odom_publishers >= 1
            && s.matched.camera_publishers >= 1
    };
    wait_until("the gateway to match the benchmark's publishers", || {
        matched(&handle.stats())
            && gw_scan.get_subscription_count(&node) >= 1
            && gw_odom.get_subscription_count(&node) >= 1
            && gw_image.get_subscription_count(&node) >= 1
    })?;
    // The panorama's heading needs the odometry (best effort: sent until it is in).
    let odom = odometry(&t.odom_frame, &t.base_frame);
    wait_until("the gateway to take the odometry", || {
        let _ = gw_odom.publish(odom.clone());
        handle
            .wait_for(Duration::from_millis(100), |s| s.core.odoms >= 1)
            .core
            .odoms
            >= 1
    })?;
    let _ = handle.take_publish_latencies();
    let m = runner.series(
        "gateway scan",
        Way::GatewayScan,
        |_| Ok(()),
        |stamp| publish_scan(&gw_scan, stamp),
    )?;
    let records = handle.take_publish_latencies();
    out.push(series("gateway", "scan", cdr_len(&laser), &m));
    out.push(added(
        &records,
        Channel::Scan,
        "scan",
        size_of::<Scan>(),
        &m,
    ));

    // Each image after a new motion result, as the gateway captures on a robot.
    let bus = Bus::new(gw_names.clone(), "aifnav_bench_dds_motion")?;
    let motion = bus.publisher::<MotionResult>(Topic::MotionResult)?;
    let mut seq = 0u64;
    let m = runner.series(
        "gateway image",
        Way::GatewayImage,
        |_| {
            seq += 1;
            let goal = Goal {
                seq,
                ..Goal::default()
            };
            motion.send(MotionResult::for_goal(
                &goal,
                MotionOutcome::Reached,
                (0.0, 0.0, 0.0),
                0.0,
                now_ns(),
            ))?;
            let s = handle.wait_for(SETUP_TIMEOUT, |s| s.core.captures_triggered >= seq);
            if s.core.captures_triggered < seq {
                return Err(DdsBenchError::Timeout(format!(
                    "the gateway to arm capture {seq} (motion results rejected: {})",
                    s.core.rejected(Channel::MotionResult)
                )));
            }
            next.set(Some(image.clone()));
            Ok(())
        },
        |stamp| publish_image(&gw_image, stamp),
    )?;
    let records = handle.take_publish_latencies();
    out.push(series("gateway", "image", cdr_len(&image), &m));
    out.push(added(
        &records,
        Channel::Image,
        "image",
        pixels.len() + size_of::<PanoramaHeader>(),
        &m,
    ));

    let p = |path: &str, payload: &str| {
        out.iter()
            .find(|s| s.path == path && s.payload == payload)
            .map(|s| s.latency)
            .unwrap_or_default()
    };
    let spun = |f: fn(&LatencyStats) -> f64, a: &str, b: &str, payload: &str| {
        spin.map(|_| ratio(f(&p(a, payload)), f(&p(b, payload))))
    };
    let (ii, iw, di, is, ds) = (
        p("iceoryx2", "image"),
        p("iceoryx2_in_place", "image"),
        p("dds", "image"),
        p("iceoryx2", "scan"),
        p("dds", "scan"),
    );
    Ok(DdsBenchReport {
        samples: cfg.samples,
        warmup: cfg.warmup,
        rate_hz: cfg.rate_hz,
        image_ratio_p50: ratio(di.p50_ms, ii.p50_ms),
        image_ratio_p99: ratio(di.p99_ms, ii.p99_ms),
        image_in_place_ratio_p50: ratio(di.p50_ms, iw.p50_ms),
        image_in_place_ratio_p99: ratio(di.p99_ms, iw.p99_ms),
        scan_ratio_p50: ratio(ds.p50_ms, is.p50_ms),
        scan_ratio_p99: ratio(ds.p99_ms, is.p99_ms),
        image_spin_ratio_p50: spun(|l| l.p50_ms, "dds_spin", "iceoryx2_in_place_spin", "image"),
        image_spin_ratio_p99: spun(|l| l.p99_ms, "dds_spin", "iceoryx2_in_place_spin", "image"),
        scan_spin_ratio_p50: spun(|l| l.p50_ms, "dds_spin", "iceoryx2_spin", "scan"),
        scan_spin_ratio_p99: spun(|l| l.p99_ms, "dds_spin", "iceoryx2_spin", "scan"),
        series: out,
        load_before: None,
        load_after: None,
        wall_time_s: 0.0,
        scheduling: Scheduling::Default,
    })
}

/// The gateway's own part of the measured samples of a series.
fn added(
    records: &[aifnav_gateway::PublishLatency],
    channel: Channel,
    payload: &'static str,
    bytes: usize,
    m: &Measured,
) -> Series {
    let ns: Vec<u64> = records
        .iter()
        .filter(|r| r.channel == channel && m.stamps.contains(&r.sensor_ns))
        .map(aifnav_gateway::PublishLatency::added_ns)
        .collect();
    Series {
        path: "gateway_added",
        payload,
        bytes,
        sent: m.sent,
        lost: m.sent - ns.len(),
        latency: LatencyStats::from_ns(ns),
    }
}

fn fmt_ms(ms: f64) -> String {
    if !ms.is_finite() {
        "–".into()
    } else if ms < 1.0 {
        format!("{:.0} µs", ms * 1e3)
    } else if ms < 100.0 {
        format!("{ms:.2} ms")
    } else {
        format!("{ms:.0} ms")
    }
}

fn describe(s: &Series) -> (&'static str, String) {
    let what = match (s.path, s.payload) {
        ("iceoryx2", "scan") => "iceoryx2 (the stack's `scan` port)",
        ("iceoryx2", _) => {
            "iceoryx2 (the stack's `panorama` port, every pixel written after the stamp)"
        }
        ("iceoryx2_in_place", _) => {
            "iceoryx2 (the stack's `panorama` port, pixels written in place before the stamp)"
        }
        ("iceoryx2_spin", _) => "iceoryx2 (the stack's `scan` port), subscriber spinning",
        ("iceoryx2_in_place_spin", _) => {
            "iceoryx2 (`panorama`, pixels written in place before the stamp), subscriber spinning"
        }
        ("dds", "scan") => "ros2-client DDS, `LaserScan`",
        ("dds", _) => "ros2-client DDS, `Image`",
        ("dds_spin", "scan") => "ros2-client DDS, `LaserScan`, subscriber spinning",
        ("dds_spin", _) => "ros2-client DDS, `Image`, subscriber spinning",
        ("gateway", _) => "through the gateway: DDS publish → iceoryx2 subscriber",
        _ => "the gateway's own part: DDS reception → iceoryx2 send returned",
    };
    let payload = match s.payload {
        "scan" => format!("360-beam scan ({} B)", s.bytes),
        _ => format!("1 MiB panorama ({} B)", s.bytes),
    };
    (what, payload)
}

/// The figures as a Markdown table.
pub fn table(r: &DdsBenchReport) -> String {
    let mut t = String::from(
        "| path | payload | p50 | p99 | max | received / sent |\n|---|---|---|---|---|---|\n",
    );
    for s in &r.series {
        let (what, payload) = describe(s);
        let l = &s.latency;
        t.push_str(&format!(
            "| {what} | {payload} | {} | {} | {} | {} / {} |\n",
            fmt_ms(l.p50_ms),
            fmt_ms(l.p99_ms),
            fmt_ms(l.max_ms),
            s.sent - s.lost,
            s.sent
        ));
    }
    t
}

fn fmt_load(l: Option<[f64; 3]>) -> String {
    l.map_or("unknown".into(), |[a, b, c]| {
        format!("{a:.2} {b:.2} {c:.2}")
    })
}

/// One run's paragraph, table and verdict.
fn run_text(r: &DdsBenchReport) -> String {
    let ga = |p| r.get("gateway_added", p).map(|s| s.latency.p99_ms);
    let target = |v: Option<f64>| match v {
        Some(ms) if ms <= 1.0 => format!("{} (met)", fmt_ms(ms)),
        Some(ms) => format!("{} (not met)", fmt_ms(ms)),
        None => "–".into(),
    };
    let ratio_verdict = if r.image_in_place_ratio_p50 >= 100.0 {
        "met"
    } else {
        "not met"
    };
    format!(
        "### Threads under {sched}\n\n\
         Load average (1, 5, 15 min) before: {lb}, after: {la}; {wall:.0} s.\n\n\
         {table}\n\
         Against issue 8's targets, in this run: the gateway adds at most 1 ms p99: scan \
         {gs}, panorama {gi}; iceoryx2 at least 100 times faster than DDS on the 1 MiB \
         panorama, judged on the row with the pixels written in place before the stamp: \
         {wp50:.0}× at p50, {wp99:.0}× at p99 ({ratio_verdict} at p50); with the pixels \
         written after the stamp (the copy into shared memory timed too) {ip50:.0}× at p50, \
         {ip99:.0}× at p99; on the scan {sp50:.1}× at p50, {sp99:.1}× at p99.{spinning}\n",
        sched = r.scheduling,
        lb = fmt_load(r.load_before),
        la = fmt_load(r.load_after),
        wall = r.wall_time_s,
        table = table(r),
        gs = target(ga("scan")),
        gi = target(ga("image")),
        wp50 = r.image_in_place_ratio_p50,
        wp99 = r.image_in_place_ratio_p99,
        ip50 = r.image_ratio_p50,
        ip99 = r.image_ratio_p99,
        sp50 = r.scan_ratio_p50,
        sp99 = r.scan_ratio_p99,
        spinning = match (
            r.image_spin_ratio_p50,
            r.image_spin_ratio_p99,
            r.scan_spin_ratio_p50,
            r.scan_spin_ratio_p99,
        ) {
            (Some(wp50), Some(wp99), Some(sp50), Some(sp99)) => format!(
                " With both subscribers spinning (busy-polling instead of sleeping until \
                 woken, so the wake-up of a thread is not timed): the in-place panorama \
                 {wp50:.0}× at p50, {wp99:.0}× at p99 ({} at p50); the scan {sp50:.1}× at \
                 p50, {sp99:.1}× at p99.",
                if wp50 >= 100.0 { "met" } else { "not met" }
            ),
            _ => " No spinning rows in this run: a real-time thread that never sleeps is \
                  stalled by the kernel's real-time bandwidth limit."
                .into(),
        },
    )
}

/// The section of `bench/RESULTS.md` (between [`BEGIN`] and [`END`]): the runs of one
/// invocation ([`run_all`]).
pub fn section(reports: &[DdsBenchReport], command_line: &str) -> String {
    let Some(first) = reports.first() else {
        return String::new();
    };
    let mut out = format!(
        "## Latency: iceoryx2 against ros2-client DDS, and the gateway\n\n\
         Written by `aifnav bench dds` (issue 8, item 5; `bench/experiments/src/dds.rs` says \
         what each row measures). Regenerate with:\n\n\
         ```sh\n{command_line}\n```\n\n\
         {runs} in one invocation, in a network namespace of its own (loopback only), every \
         series one after the other in one process on the host clock: {samples} samples per \
         row after {warmup} of warm-up, lock-step at {rate} Hz at most (a sample is sent once \
         the one before arrived). One-way latency from the clock reading just before the \
         publish to the subscriber holding the sample (DDS: the decoded message; iceoryx2: \
         the sample in shared memory). The gateway rows run the real gateway (its own DDS \
         participant, in a thread); its own part is recorded by its loop for each sample, \
         from RustDDS's reception stamp to the return of the iceoryx2 send. The panorama goes \
         over iceoryx2 twice: with every pixel copied into the loaned sample after the clock \
         reading (the copy timed as if it were transport), and with the pixels written in \
         place in the loan before it, as a camera driver that captures into shared memory \
         has them; the DDS rows likewise start from a message that is ready. The 100× target \
         is judged on the second: it times the same thing as the DDS row, the transport \
         of an image that exists. The rows \"subscriber spinning\" repeat the direct rows \
         with the subscriber's thread busy-polling (iceoryx2: `receive` in a loop; DDS: \
         `take` in a loop, RustDDS's own threads as before) instead of sleeping until \
         woken (iceoryx2: a WaitSet on the port's event; DDS: mio): they time the \
         transports without the wake-up of a sleeping thread, at the price of a core \
         kept busy while they wait; they run under the default scheduling only.{fifo}\n\n",
        runs = if reports.len() == 1 {
            "One run".to_string()
        } else {
            format!("{} runs", reports.len())
        },
        samples = first.samples,
        warmup = first.warmup,
        rate = first.rate_hz,
        fifo = if reports.len() > 1 {
            " The second run repeats every series with every thread of the process \
             (publishers, subscribers, the gateway and RustDDS's own threads) under the \
             real-time policy, as `CPUSchedulingPolicy=fifo` in the gateway's systemd unit \
             gives it on a robot PC."
        } else {
            ""
        },
    );
    for r in reports {
        out.push_str(&run_text(r));
        out.push('\n');
    }
    out.pop();
    out
}

/// Rewrites the section in `path` (created if missing; the rest of the file is kept).
pub fn write_section(
    path: &Path,
    reports: &[DdsBenchReport],
    command_line: &str,
) -> Result<(), crate::exploration::BenchError> {
    crate::exploration::report::update_section(path, BEGIN, END, &section(reports, command_line))
}

/// The header of the benchmark's panorama, stamped at `stamp`.
fn image_header(stamp: u64) -> Result<PanoramaHeader, DdsBenchError> {
    PanoramaHeader::new(
        StampChain::ingest(stamp, stamp),
        0.0,
        IMAGE_WIDTH,
        IMAGE_HEIGHT,
        PixelEncoding::Rgb8,
    )
    .map_err(|e| DdsBenchError::Dds(e.to_string()))
}
