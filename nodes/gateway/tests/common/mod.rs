//! What the gateway's Cyclone DDS tests share: the network namespace each test runs in,
//! the Python venv, the Cyclone peer (`python/cyclone_peer.py`) and the sample messages.
//!
//! Each test runs inside a network namespace of its own: it re-runs itself under
//! `unshare --net` (with `AIFNAV_IN_NETNS` set), brings up loopback with multicast
//! (discovery needs it) and a multicast route, then starts the peer. Nothing reaches a
//! real network, and tests run side by side. A namespace that cannot be created fails the
//! test, saying so.
//!
//! The Python venv comes from `setup_python.sh` (or `AIFNAV_PYTHON` names a python that
//! has the packages of `fixtures/requirements.txt`).

// Each test binary uses its own part of these helpers.
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use aifnav_gateway::ros::msg::builtin_interfaces::Time;
use aifnav_gateway::ros::msg::geometry_msgs::{Quaternion, Twist, Vector3};
use aifnav_gateway::ros::msg::nav_msgs::Odometry;
use aifnav_gateway::ros::msg::sensor_msgs::{Image, LaserScan};
use aifnav_gateway::ros::msg::std_msgs::Header;
use serde::Serialize;
use serde::de::DeserializeOwned;

pub const IN_NETNS: &str = "AIFNAV_IN_NETNS";
pub const DOMAIN: u16 = 7;
/// How long a run may wait for discovery and delivery before it fails.
pub const DEADLINE: Duration = Duration::from_secs(30);

/// The gateway crate's folder (`nodes/gateway`): this module is also included by the
/// tests of `nodes/aifnav` (`#[path]`), whose manifest folder is its sibling.
pub fn manifest_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../gateway")
}

/// The venv's python: `AIFNAV_PYTHON`, or the one `setup_python.sh` makes (idempotent).
pub fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("AIFNAV_PYTHON") {
        return p.into();
    }
    let script = manifest_dir().join("tests/setup_python.sh");
    let out = Command::new("bash")
        .arg(&script)
        .stderr(Stdio::inherit())
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", script.display()));
    assert!(
        out.status.success(),
        "{} failed ({}): the Python environment of the interop tests is missing",
        script.display(),
        out.status
    );
    PathBuf::from(String::from_utf8_lossy(&out.stdout).trim())
}

/// Outside the namespace: runs test `name` again inside a new network namespace, checks
/// it passed there and returns its output. Inside: `None`, the caller does the work.
pub fn in_own_netns(name: &str) -> Option<String> {
    if std::env::var_os(IN_NETNS).is_some() {
        set_up_loopback();
        return None;
    }
    let python = python();
    let exe = std::env::current_exe().expect("the test binary's path");
    let out = Command::new("unshare")
        .args(["--net", "--"])
        .arg(&exe)
        .args([name, "--exact", "--nocapture", "--test-threads=1"])
        .env(IN_NETNS, "1")
        .env("AIFNAV_PYTHON", &python)
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot create a network namespace: `unshare` did not run: {e}")
        });
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    if stderr.contains("unshare failed") {
        panic!(
            "cannot create a network namespace (`unshare --net` needs CAP_SYS_ADMIN, e.g. root): {stderr}"
        );
    }
    assert!(
        out.status.success() && stdout.contains("1 passed"),
        "the run inside the network namespace failed ({}):\n--- stdout\n{stdout}\n--- stderr\n{stderr}",
        out.status
    );
    println!("{stdout}");
    Some(stdout)
}

/// Outside the namespace: runs test `name` inside one (see [`in_own_netns`]) and checks
/// that its output has `expect`; `true` then, and the caller returns. Inside: `false`, the
/// caller does the work.
pub fn ran_in_own_netns(name: &str, expect: &str) -> bool {
    let Some(out) = in_own_netns(name) else {
        return false;
    };
    assert!(out.contains(expect), "{expect:?} not in the output:\n{out}");
    true
}

/// Inside the namespace: checks loopback is the only interface (a fresh namespace), then
/// brings it up with multicast and routes multicast to it.
pub fn set_up_loopback() {
    let links = Command::new("ip")
        .args(["-o", "link", "show"])
        .output()
        .expect("ip link");
    let links = String::from_utf8_lossy(&links.stdout);
    assert!(
        links.lines().count() == 1 && links.contains(": lo:"),
        "not in a fresh network namespace; interfaces:\n{links}"
    );
    if let Err(e) = aifnav_gateway::netns::set_up_loopback() {
        panic!("cannot set up loopback in the network namespace: {e}");
    }
}

/// The Cyclone peer; killed when dropped. Its stdout lines are read on a thread, so a test
/// can wait for one with a deadline.
pub struct Peer {
    child: Child,
    lines: mpsc::Receiver<String>,
}

impl Peer {
    pub fn start(args: &[String]) -> Self {
        let script = manifest_dir().join("tests/python/cyclone_peer.py");
        let python = std::env::var_os("AIFNAV_PYTHON").expect("AIFNAV_PYTHON set by the outer run");
        let mut child = Command::new(python)
            .arg(&script)
            .args(["--domain", &DOMAIN.to_string()])
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {}: {e}", script.display()));
        let stdout = BufReader::new(child.stdout.take().expect("peer stdout"));
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in stdout.lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    return;
                }
            }
        });
        Self { child, lines }
    }

    /// The next line the peer prints (it prints nothing else on stdout), within `timeout`;
    /// `None` if none came. Fails if the peer ended without one.
    pub fn line_within(&mut self, timeout: Duration) -> Option<String> {
        match self.lines.recv_timeout(timeout) {
            Ok(l) => Some(l),
            Err(mpsc::RecvTimeoutError::Timeout) => None,
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                let status = self.child.wait();
                panic!("the Cyclone peer stopped ({status:?}) without printing a line")
            }
        }
    }

    /// The next line the peer prints, within [`DEADLINE`].
    pub fn line(&mut self) -> String {
        self.line_within(DEADLINE)
            .unwrap_or_else(|| panic!("no line from the Cyclone peer within {DEADLINE:?}"))
    }

    /// Lets a peer waiting at a `--sample wait` pause go on.
    pub fn go(&mut self) {
        let stdin = self.child.stdin.as_mut().expect("peer stdin");
        stdin
            .write_all(b"go\n")
            .and_then(|()| stdin.flush())
            .expect("write to the peer's stdin");
    }

    /// Closes its stdin and checks it exits cleanly.
    pub fn finish(mut self) {
        drop(self.child.stdin.take());
        let status = self.child.wait().expect("peer exit");
        assert!(status.success(), "the Cyclone peer failed: {status}");
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub fn sample<M: Serialize>(topic: &str, m: &M) -> String {
    format!(
        "--sample={topic}={}",
        serde_json::to_string(m).expect("JSON")
    )
}

/// A `--sample` whose JSON the peer reads from `path` (written here): for samples too
/// large for a command line.
pub fn sample_in_file<M: Serialize>(topic: &str, m: &M, path: &std::path::Path) -> String {
    let json = serde_json::to_string(m).expect("JSON");
    std::fs::write(path, json).unwrap_or_else(|e| panic!("write {}: {e}", path.display()));
    format!("--sample={topic}=@{}", path.display())
}

pub fn from_json<M: DeserializeOwned>(line: &str) -> M {
    serde_json::from_str(line).unwrap_or_else(|e| panic!("the peer's JSON {line}: {e}"))
}

/// The velocity command the interop tests send (0.22 m/s, −1.25 rad/s), as a Twist.
pub fn command_twist() -> Twist {
    Twist {
        linear: Vector3 {
            x: 0.22,
            y: 0.0,
            z: 0.0,
        },
        angular: Vector3 {
            x: 0.0,
            y: 0.0,
            z: -1.25,
        },
    }
}

pub fn header(frame: &str) -> Header {
    Header {
        stamp: Time {
            sec: 1_765_000_000,
            nanosec: 250_000_000,
        },
        frame_id: frame.into(),
    }
}

pub fn scan() -> LaserScan {
    let n = 360;
    let inc = std::f32::consts::TAU / n as f32;
    LaserScan {
        header: header("base_scan"),
        angle_min: 0.0,
        angle_max: inc * (n - 1) as f32,
        angle_increment: inc,
        time_increment: 0.000_5,
        scan_time: 0.2,
        range_min: 0.12,
        range_max: 3.5,
        ranges: (0..n).map(|i| 0.25 + (i % 90) as f32 * 0.031_25).collect(),
        intensities: (0..n).map(|i| (i % 5) as f32).collect(),
    }
}

pub fn odometry() -> Odometry {
    let mut o = Odometry {
        header: header("odom"),
        child_frame_id: "base_footprint".into(),
        ..Odometry::default()
    };
    o.pose.pose.position.x = 1.25;
    o.pose.pose.position.y = -0.5;
    o.pose.pose.orientation = Quaternion::from_yaw(0.75);
    o.pose.covariance[0] = 0.01;
    o.twist.twist.linear.x = 0.2;
    o.twist.twist.angular.z = -0.4;
    o.twist.covariance[35] = 0.02;
    o
}

pub fn camera_image() -> Image {
    let (w, h) = (64u32, 16u32);
    Image {
        header: header("camera"),
        height: h,
        width: w,
        encoding: "bgr8".into(),
        is_bigendian: 0,
        step: w * 3,
        data: (0..w * h * 3).map(|i| (i * 7 % 251) as u8).collect(),
    }
}
