//! A node started by a service manager: it says READY=1 once its ports are open, feeds the
//! watchdog from its loop while idle, stops feeding when its loop stops turning (here: the
//! process is frozen with SIGSTOP, as a deadlock would freeze it), and says STOPPING=1 on
//! SIGTERM. The test plays systemd: it listens on the NOTIFY_SOCKET it hands the node.
//! The same checks run for every node command below (one test each): a node with a
//! systemd unit belongs in the list (gateway, perception, inference, control, sim), each
//! started with the arguments its unit gives it. The gateway joins DDS, so it runs in a
//! network namespace of its own (`unshare --net`, loopback with multicast), where nothing
//! reaches a real network; a namespace that cannot be made fails its test.

mod stack;

use std::os::unix::net::UnixDatagram;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use stack::signal;

const WATCHDOG: Duration = Duration::from_millis(400);

struct Node(Child);

impl Drop for Node {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Datagrams received until `deadline`, each with its arrival time.
fn receive_until(sock: &UnixDatagram, deadline: Instant) -> Vec<(Instant, String)> {
    let mut v = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        let now = Instant::now();
        if now >= deadline {
            return v;
        }
        sock.set_read_timeout(Some(deadline - now)).unwrap();
        match sock.recv(&mut buf) {
            Ok(n) => v.push((
                Instant::now(),
                String::from_utf8_lossy(&buf[..n]).into_owned(),
            )),
            Err(e)
                if e.kind() == std::io::ErrorKind::WouldBlock
                    || e.kind() == std::io::ErrorKind::TimedOut =>
            {
                return v;
            }
            Err(e) => panic!("notify socket: {e}"),
        }
    }
}

fn has(msgs: &[(Instant, String)], line: &str) -> bool {
    msgs.iter().any(|(_, m)| m.lines().any(|l| l == line))
}

#[test]
fn control_reports_ready_feeds_the_watchdog_and_a_frozen_node_is_detected() {
    check_supervised_node("control", &["node", "control"], false);
}

/// The simulator as its unit runs it: in real time, alone (ready without any subscriber).
#[test]
fn sim_reports_ready_feeds_the_watchdog_and_a_frozen_node_is_detected() {
    check_supervised_node(
        "sim",
        &["node", "sim", "--realtime", "--world", "mini_warehouse"],
        false,
    );
}

/// Perception with the view journal its unit gives it, no sensor data.
#[test]
fn perception_reports_ready_feeds_the_watchdog_and_a_frozen_node_is_detected() {
    check_supervised_node(
        "perception",
        &["node", "perception", "--views", "{dir}/views.journal"],
        false,
    );
}

/// Inference with the checkpoint its unit gives it, no observation.
#[test]
fn inference_reports_ready_feeds_the_watchdog_and_a_frozen_node_is_detected() {
    check_supervised_node(
        "inference",
        &["node", "inference", "--checkpoint", "{dir}/model.ckpt"],
        false,
    );
}

/// The gateway on a DDS domain with no robot on it (inside its own network namespace):
/// ready once its ports are open, fed while nothing arrives from ROS or iceoryx2.
#[test]
fn gateway_reports_ready_feeds_the_watchdog_and_a_frozen_node_is_detected() {
    check_supervised_node(
        "gateway",
        &[
            "node",
            "gateway",
            "--robot",
            "turtlebot3_360",
            "--ros-domain-id",
            "31",
        ],
        true,
    );
}

/// Starts `aifnav ARGS --prefix <unique>` as systemd would (a NOTIFY_SOCKET, a watchdog;
/// `{dir}` in ARGS is a fresh temporary folder), with `netns` in a network namespace of
/// its own, and checks READY=1, the watchdog fed while idle, no feed while frozen, fed
/// again when thawed, STOPPING=1 on SIGTERM and exit status 0.
fn check_supervised_node(name: &str, args: &[&str], netns: bool) {
    let dir = tempfile::tempdir().unwrap();
    let sock_path = dir.path().join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    let prefix = format!("aifnav_readiness_{name}_{}/", std::process::id());
    let folder = dir.path().to_str().unwrap();
    let args: Vec<String> = args.iter().map(|a| a.replace("{dir}", folder)).collect();
    let exe = env!("CARGO_BIN_EXE_aifnav");
    let mut cmd = if netns {
        // `unshare` and `sh` exec the node: the PID signalled below is the node's.
        aifnav_gateway::netns::command_in_own_netns(exe)
    } else {
        Command::new(exe)
    };
    let log = std::fs::File::create(dir.path().join("node.log")).unwrap();
    let mut node = Node(
        cmd.args(&args)
            .args(["--prefix", &prefix])
            .env("NOTIFY_SOCKET", &sock_path)
            .env("WATCHDOG_USEC", WATCHDOG.as_micros().to_string())
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap(),
    );
    let pid = node.0.id();
    let log_tail = || {
        let text = std::fs::read_to_string(dir.path().join("node.log")).unwrap_or_default();
        text[text.len().saturating_sub(3000)..].to_owned()
    };

    // Ready within a generous start-up time, then fed while idle (no goal, no sensor).
    let start = wait_for(&sock, "READY=1", Duration::from_secs(30));
    assert!(
        has(&start, "READY=1"),
        "{name}: no READY=1 from the node: {start:?}\n{}",
        log_tail()
    );
    let msgs = receive_until(&sock, Instant::now() + 4 * WATCHDOG);
    let feeds: Vec<Instant> = msgs
        .iter()
        .filter(|(_, m)| m.lines().any(|l| l == "WATCHDOG=1"))
        .map(|(t, _)| *t)
        .collect();
    assert!(
        feeds.len() >= 3,
        "{name}: an idle node feeds the watchdog at least every half period: {msgs:?}"
    );

    // Frozen: nothing comes for several periods: the watchdog would fire.
    signal(pid, libc::SIGSTOP);
    let _ = receive_until(&sock, Instant::now() + WATCHDOG / 4); // in flight
    let frozen = receive_until(&sock, Instant::now() + 3 * WATCHDOG);
    assert!(
        !has(&frozen, "WATCHDOG=1"),
        "{name}: a frozen node must not feed the watchdog: {frozen:?}"
    );
    // Thawed, it feeds again; on SIGTERM it says it is stopping.
    signal(pid, libc::SIGCONT);
    let thawed = receive_until(&sock, Instant::now() + 3 * WATCHDOG);
    assert!(
        has(&thawed, "WATCHDOG=1"),
        "{name}: fed again after SIGCONT: {thawed:?}"
    );
    signal(pid, libc::SIGTERM);
    let bye = wait_for(&sock, "STOPPING=1", Duration::from_secs(10));
    assert!(
        has(&bye, "STOPPING=1"),
        "{name}: STOPPING=1 on SIGTERM: {bye:?}\n{}",
        log_tail()
    );
    // And then it exits, cleanly.
    let status = stack::wait_for("the node to exit", Duration::from_secs(20), || {
        node.0.try_wait().unwrap()
    });
    assert!(
        status.success(),
        "{name}: exit {status} after SIGTERM\n{}",
        log_tail()
    );
}

/// Datagrams until one holds `line`, or `timeout` passes.
fn wait_for(sock: &UnixDatagram, line: &str, timeout: Duration) -> Vec<(Instant, String)> {
    let deadline = Instant::now() + timeout;
    let mut v = Vec::new();
    let mut buf = [0u8; 4096];
    while Instant::now() < deadline {
        sock.set_read_timeout(Some(deadline - Instant::now()))
            .unwrap();
        match sock.recv(&mut buf) {
            Ok(n) => {
                let m = String::from_utf8_lossy(&buf[..n]).into_owned();
                let done = m.lines().any(|l| l == line);
                v.push((Instant::now(), m));
                if done {
                    break;
                }
            }
            Err(_) => break,
        }
    }
    v
}
