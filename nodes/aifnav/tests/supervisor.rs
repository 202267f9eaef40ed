//! The supervisor leaves nothing behind: its nodes die with it, even when it is killed
//! with SIGKILL, and the iceoryx2 resources it could not clean up are removed by the next
//! start.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// `(pid, parent pid, state)` of every process, from `/proc/*/stat`.
fn processes() -> Vec<(u32, u32, char)> {
    let mut out = Vec::new();
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in dir.flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(e.path().join("stat")) else {
            continue;
        };
        // `pid (comm) state ppid …`; comm may hold spaces and parentheses.
        let Some(rest) = stat.rfind(')').map(|i| &stat[i + 1..]) else {
            continue;
        };
        let mut f = rest.split_whitespace();
        let state = f.next().and_then(|s| s.chars().next()).unwrap_or('?');
        let ppid = f.next().and_then(|s| s.parse().ok()).unwrap_or(0);
        out.push((pid, ppid, state));
    }
    out
}

/// Whether `pid` is a process that still runs (a zombie has finished).
fn running(pid: u32) -> bool {
    processes()
        .iter()
        .any(|&(p, _, state)| p == pid && state != 'Z' && state != 'X')
}

fn wait_for<T>(what: &str, timeout: Duration, mut f: impl FnMut() -> Option<T>) -> T {
    let until = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < until, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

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
