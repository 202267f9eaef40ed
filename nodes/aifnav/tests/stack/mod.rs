//! What the `aifnav` tests that start a supervised stack share: the processes of a stack
//! (found through `/proc`), signals to a process or its whole group, and the order in
//! which the nodes logged their stop.

// Each test binary uses its own part of these helpers.
#![allow(dead_code)]

use std::path::Path;
use std::time::{Duration, Instant};

/// `(pid, parent pid, state)` of every process, from `/proc/*/stat`.
pub fn processes() -> Vec<(u32, u32, char)> {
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
pub fn running(pid: u32) -> bool {
    processes()
        .iter()
        .any(|&(p, _, state)| p == pid && state != 'Z' && state != 'X')
}

/// The running node processes of the stack with service prefix `prefix`
/// (`aifnav node NAME … --prefix PREFIX …`).
pub fn node_pids(prefix: &str) -> Vec<u32> {
    let mut pids = Vec::new();
    for (pid, _, state) in processes() {
        if state == 'Z' || state == 'X' {
            continue;
        }
        let Ok(raw) = std::fs::read(format!("/proc/{pid}/cmdline")) else {
            continue;
        };
        let args: Vec<&[u8]> = raw.split(|&b| b == 0).collect();
        let is_node = args.get(1) == Some(&&b"node"[..]);
        let has_prefix = args
            .windows(2)
            .any(|w| w[0] == b"--prefix" && w[1] == prefix.as_bytes());
        if is_node && has_prefix {
            pids.push(pid);
        }
    }
    pids
}

/// Sends `sig` to process `pid`.
pub fn signal(pid: u32, sig: libc::c_int) {
    // SAFETY: kill(2) on the PID of a child this test owns; no memory is touched.
    let r = unsafe { libc::kill(pid as libc::pid_t, sig) };
    assert_eq!(
        r,
        0,
        "kill({pid}, {sig}): {}",
        std::io::Error::last_os_error()
    );
}

/// Sends `sig` to every process of group `pgid`, as a terminal's Ctrl-C sends SIGINT to
/// its foreground group.
pub fn signal_group(pgid: u32, sig: libc::c_int) {
    // SAFETY: kill(2) with a negative PID signals the group this test made (the child
    // it started with `process_group(0)`); no memory is touched.
    let r = unsafe { libc::kill(-(pgid as libc::pid_t), sig) };
    assert_eq!(
        r,
        0,
        "kill(-{pgid}, {sig}): {}",
        std::io::Error::last_os_error()
    );
}

/// Polls `f` every 50 ms until it gives a value; fails after `timeout`.
pub fn wait_for<T>(what: &str, timeout: Duration, mut f: impl FnMut() -> Option<T>) -> T {
    let until = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < until, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The log lines of node `name` in `logs` (`NAME.log`) that end its run: `… node stopped …`
/// (the simulator's `simulator node stopped`).
fn stop_lines(logs: &Path, name: &str) -> Vec<String> {
    let text = std::fs::read_to_string(logs.join(format!("{name}.log"))).unwrap_or_default();
    text.lines()
        .filter(|l| l.contains(" node stopped"))
        .map(str::to_owned)
        .collect()
}

/// Whether every node of `names` has logged that it is ready.
pub fn all_ready(logs: &Path, names: &[&str]) -> bool {
    names.iter().all(|name| {
        std::fs::read_to_string(logs.join(format!("{name}.log")))
            .is_ok_and(|t| t.lines().any(|l| l.contains(" node ready")))
    })
}

/// Checks that each node of `order` stopped once (no restart after the signal), by
/// SIGINT/SIGTERM, and in that order: the timestamps (RFC 3339, UTC, microseconds, so
/// they sort as text) of their `node stopped` log lines rise. The supervisor sends the
/// next SIGTERM only after the node before has exited, and a node logs its stop before it
/// exits, so an ordered stop cannot show another order; nodes that got the signal
/// themselves stop at once, in any order.
pub fn assert_stopped_in_order(logs: &Path, order: &[&str]) {
    let mut stops = Vec::new();
    for name in order {
        let lines = stop_lines(logs, name);
        assert_eq!(
            lines.len(),
            1,
            "{name} must have stopped exactly once (see {}): {lines:?}",
            logs.display()
        );
        let line = &lines[0];
        assert!(
            ["exit=TerminationRequest", "exit=Signal", "reason=Signal"]
                .iter()
                .any(|s| line.contains(s)),
            "{name} did not stop on a signal: {line}"
        );
        let stamp = line
            .split_whitespace()
            .next()
            .unwrap_or_default()
            .to_owned();
        stops.push((stamp, *name));
    }
    for w in stops.windows(2) {
        assert!(
            w[0].0 < w[1].0,
            "{} stopped at {} before {} at {}: not in the order {order:?}",
            w[1].1,
            w[1].0,
            w[0].1,
            w[0].0
        );
    }
}
