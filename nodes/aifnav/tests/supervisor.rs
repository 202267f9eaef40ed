//! The supervisor leaves nothing behind: its nodes die with it, even when it is killed
//! with SIGKILL, and the iceoryx2 resources it could not clean up are removed by the next
//! start. A terminal's Ctrl-C (SIGINT to the whole foreground process group) reaches only
//! the supervisor, which stops the nodes in its order.

mod stack;

use std::os::unix::process::CommandExt;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use stack::{processes, running, wait_for};

/// `aifnav explore` in real time on the mini warehouse under its own prefix.
fn explore(prefix: &str, out: &std::path::Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_aifnav"));
    c.args([
        "explore",
        "--world",
        "mini_warehouse",
        "--robot",
        "turtlebot3_lds",
        "--realtime",
        "--quiet",
        "--prefix",
        prefix,
        "--out",
    ])
    .arg(out)
    .stdin(Stdio::null());
    c
}

#[test]
fn killing_the_supervisor_stops_every_node_and_the_next_start_cleans_up() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = format!("supervisor_kill_{}/", std::process::id());
    // Real time, so the run is still going when it is killed.
    let mut sup = explore(&prefix, dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let sup_pid = sup.id();
    let node_name = aifnav_launch::supervisor::supervisor_node_name(sup_pid);

    // The four nodes are up, and so is the supervisor's own iceoryx2 node.
    let nodes: Vec<u32> = wait_for("the four nodes", Duration::from_secs(60), || {
        let kids: Vec<u32> = processes()
            .into_iter()
            .filter(|&(_, ppid, state)| ppid == sup_pid && state != 'Z')
            .map(|(pid, _, _)| pid)
            .collect();
        (kids.len() == 4).then_some(kids)
    });
    wait_for(
        "the supervisor's iceoryx2 node",
        Duration::from_secs(30),
        || {
            let c = aifnav_transport::count_nodes_named(&node_name).unwrap();
            (c.alive == 1).then_some(())
        },
    );
    // Let the stack run a little (nodes connected, motion going on).
    std::thread::sleep(Duration::from_secs(2));
    assert!(
        nodes.iter().all(|&p| running(p)),
        "a node ended before the supervisor was killed (see the logs in {})",
        dir.path().display()
    );

    sup.kill().unwrap(); // SIGKILL: no destructor, no signal handler runs.
    sup.wait().unwrap();

    let survivors = wait_for("the nodes to stop", Duration::from_secs(30), || {
        let left: Vec<u32> = nodes.iter().copied().filter(|&p| running(p)).collect();
        left.is_empty().then_some(left)
    });
    assert!(survivors.is_empty());

    // The supervisor had no chance to remove its iceoryx2 node; a new start does.
    let before = aifnav_transport::count_nodes_named(&node_name).unwrap();
    assert_eq!(before.alive, 0, "a killed process cannot own a live node");
    let cleanup = aifnav_transport::remove_dead_nodes().unwrap();
    let after = aifnav_transport::count_nodes_named(&node_name).unwrap();
    assert_eq!(
        after,
        aifnav_transport::NodeCount::default(),
        "the dead supervisor's node is still listed after {cleanup:?}"
    );
}

#[test]
fn a_supervisor_that_fails_stops_the_nodes_it_started() {
    // The nodes start, then one keeps failing (the simulator gets a scenario whose
    // teleport lands in a wall of the world, which it refuses at start, every time) and
    // the supervisor gives up.
    let dir = tempfile::tempdir().unwrap();
    let prefix = format!("supervisor_fail_{}/", std::process::id());
    let scenario = dir.path().join("into_the_wall.yaml");
    std::fs::write(
        &scenario,
        "- at: {time: 1.0}\n  event: {type: teleport, pose: {x: -0.3, y: -0.3, yaw: 0}}\n",
    )
    .unwrap();
    let out = explore(&prefix, dir.path())
        .arg("--scenario")
        .arg(&scenario)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "the run should fail: {err}");
    assert!(err.contains("keeps failing"), "{err}");
    // No process started by that supervisor survives it (their parent pid would be the
    // supervisor's, or the reaper's after it ended; search by the unique prefix).
    let left: Vec<u32> = processes()
        .into_iter()
        .filter(|&(pid, _, state)| {
            state != 'Z'
                && std::fs::read(format!("/proc/{pid}/cmdline"))
                    .is_ok_and(|c| String::from_utf8_lossy(&c).contains(&prefix))
        })
        .map(|(pid, _, _)| pid)
        .collect();
    assert!(
        left.is_empty(),
        "nodes survived a failed run: {left:?} ({err})"
    );
}

/// What a terminal's Ctrl-C does: SIGINT to every process of the foreground group. The
/// nodes are in groups of their own, so only the supervisor gets it, and it stops them
/// in its order (control, perception, inference, the simulator): each stops once, on the
/// supervisor's SIGTERM, after the one before it has exited; the run exits 0 and leaves
/// the checkpoint, and no node is left. Without groups of their own the nodes would get
/// the SIGINT themselves and stop at once in any order, and the supervisor could restart
/// one it saw die first.
#[test]
fn ctrl_c_to_the_process_group_stops_the_nodes_in_order() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let prefix = format!("supervisor_ctrl_c_{}/", std::process::id());
    // Real time, so the run is still going at the Ctrl-C; in a process group of its own
    // (as a shell runs a foreground job), so the group's SIGINT does not reach this test.
    let mut sup = explore(&prefix, &out)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()
        .unwrap();
    let pgid = sup.id();
    let logs = out.join("logs");
    let order = ["control", "perception", "inference", "sim"];
    wait_for("every node ready", Duration::from_secs(60), || {
        stack::all_ready(&logs, &order).then_some(())
    });
    // Steps go on (goals, motion, a checkpoint to write).
    std::thread::sleep(Duration::from_secs(2));
    let nodes = stack::node_pids(&prefix);
    assert_eq!(
        nodes.len(),
        4,
        "control, perception, inference, sim: {nodes:?}"
    );

    stack::signal_group(pgid, libc::SIGINT);
    let t = Instant::now();
    let status = wait_for("the supervisor to exit", Duration::from_secs(60), || {
        sup.try_wait().unwrap()
    });
    let mut stdout = String::new();
    std::io::Read::read_to_string(&mut sup.stdout.take().unwrap(), &mut stdout).unwrap();
    assert!(
        status.success(),
        "exit {status} {:?} after the Ctrl-C:\n{stdout}",
        t.elapsed()
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["stop_reason"], "interrupted", "{summary}");
    assert_eq!(summary["restarts"], 0, "{summary}");
    let ckpt = out.join("model.ckpt");
    let len = std::fs::metadata(&ckpt).map(|m| m.len()).unwrap_or(0);
    assert!(len > 0, "no checkpoint at {}", ckpt.display());
    let left = stack::node_pids(&prefix);
    assert!(left.is_empty(), "node processes left: {left:?}");
    stack::assert_stopped_in_order(&logs, &order);
}
