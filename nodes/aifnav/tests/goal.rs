//! Goal reaching through the goal service, the way a user does it: `aifnav explore --hold`
//! explores a shipped world and holds; `aifnav goal --frame map --pose X,Y --wait` sends a
//! goal to the running stack and returns once the agent reports it reached; the robot's
//! ground-truth pose is then checked against the goal independently. A second test does
//! the same with a goal picture (`aifnav panorama` of the start pose, `aifnav goal
//! --image`).

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use aifnav_messages::{ServiceNames, SimStatus, Topic};
use aifnav_transport::Bus;

fn aifnav() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_aifnav"));
    c.stdin(Stdio::null());
    c
}

/// The simulator's newest status on `prefix`.
fn sim_status(prefix: &str) -> SimStatus {
    let bus = Bus::new(ServiceNames::new(prefix).unwrap(), "goal_test_status").unwrap();
    let sub = bus.subscriber::<SimStatus>(Topic::SimStatus).unwrap();
    for _ in 0..200 {
        if let Ok(Some(s)) = sub.latest() {
            return s;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    panic!("no simulator status on {prefix}");
}

/// A lock-step exploration of the mini warehouse (3.5 m lidar) with `--hold`, on a
/// prefix of its own, returned once the stack says it holds for goals.
struct Held {
    explore: std::process::Child,
    dir: tempfile::TempDir,
    prefix: String,
}

fn explore_and_hold(name: &str) -> Held {
    let dir = tempfile::tempdir().unwrap();
    let prefix = format!("{name}_{}/", std::process::id());
    let mut explore = aifnav()
        .args([
            "explore",
            "--world",
            "mini_warehouse",
            "--robot",
            "turtlebot3_lds",
            "--hold",
            "--timeout",
            "600",
            "--quiet",
            "--prefix",
            &prefix,
            "--out",
        ])
        .arg(dir.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let (tx, rx) = mpsc::channel();
    let stdout = explore.stdout.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    // Lock-step: the exploration itself takes seconds; the agent then holds.
    let holding = loop {
        match rx.recv_timeout(Duration::from_secs(300)) {
            Ok(l) if l.contains("holding for goals") => break l,
            Ok(_) => {}
            Err(e) => {
                let _ = explore.kill();
                panic!(
                    "the stack never said it holds for goals ({e}): did exploration end on a limit?"
                );
            }
        }
    };
    assert!(holding.contains(&prefix), "{holding}");
    Held {
        explore,
        dir,
        prefix,
    }
}

impl Held {
    /// Ctrl-C ends the held run cleanly, with its results written.
    fn stop(mut self) {
        // SAFETY: kill(2) on our own child's pid.
        unsafe { libc::kill(self.explore.id() as i32, libc::SIGINT) };
        let status = self.explore.wait().unwrap();
        assert!(status.success(), "explore exited with {status}");
        assert!(self.dir.path().join("summary.json").exists());
    }
}

#[test]
fn a_goal_sent_to_a_holding_stack_is_reached() {
    let held_run = explore_and_hold("goal_test");
    let prefix = held_run.prefix.clone();

    // Held: nothing moves. Go to whichever of two far-apart aisle ends is farther away.
    let before = sim_status(&prefix);
    let (a, b) = ((3.0, 5.55), (3.0, 0.75));
    let d = |(x, y): (f64, f64)| (before.x - x).hypot(before.y - y);
    let goal = if d(a) >= d(b) { a } else { b };
    assert!(
        d(goal) > 2.0,
        "the robot at ({:.2}, {:.2}) is near both ends",
        before.x,
        before.y
    );

    // A goal inference refuses is answered with its reason and changes nothing.
    let refused = aifnav()
        .args(["goal", "--prefix", &prefix, "--view", "4294967295"])
        .output()
        .unwrap();
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(
        err.contains("inference rejected the goal view 4294967295"),
        "{err}"
    );

    let radius = 0.75;
    let sent = aifnav()
        .args(["goal", "--prefix", &prefix, "--frame", "map", "--pose"])
        .arg(format!("{},{}", goal.0, goal.1))
        .args([
            "--radius",
            &radius.to_string(),
            "--wait",
            "--timeout",
            "240",
        ])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&sent.stdout);
    assert!(
        sent.status.success(),
        "aifnav goal failed: {out}{}",
        String::from_utf8_lossy(&sent.stderr)
    );
    assert!(out.contains("goal reached at step"), "{out}");

    // Independently of the agent's belief: where the robot truly is.
    let after = sim_status(&prefix);
    let miss = (after.x - goal.0).hypot(after.y - goal.1);
    assert!(
        miss <= radius + 0.5,
        "the agent reported the goal ({:.2}, {:.2}) reached, but the robot is at ({:.2}, {:.2}), {miss:.2} m away",
        goal.0,
        goal.1,
        after.x,
        after.y
    );
    assert!(
        after.distance > before.distance + 1.0,
        "the robot did not drive"
    );
    assert_eq!(after.collisions, before.collisions, "collided on the way");

    held_run.stop();
}

#[test]
fn a_goal_picture_sent_to_a_holding_stack_takes_the_robot_to_its_place() {
    let held_run = explore_and_hold("goal_picture_test");
    let prefix = held_run.prefix.clone();

    // Held: nothing moves.
    let held = sim_status(&prefix);
    // A goal picture of the start pose (where the robot captured its first view), made by
    // `aifnav panorama` facing 2 rad away from the start heading (a picture may face any
    // way). Perception matches it to that view; the agent drives back and sees it again.
    // (A picture of a place the robot only passed is matched too, but the agent reports
    // it reached only where its view matches again, within about 0.25 m.)
    let start = (held.origin_x, held.origin_y, held.origin_yaw);
    let far = (held.x - start.0).hypot(held.y - start.1);
    assert!(far > 1.5, "the robot is only {far:.2} m from its start");
    let picture = held_run.dir.path().join("start.png");
    let made = aifnav()
        .args([
            "panorama",
            "--world",
            "mini_warehouse",
            "--robot",
            "turtlebot3_lds",
            "--pose",
        ])
        .arg(format!("{},{},{}", start.0, start.1, start.2 + 2.0))
        .arg("--out")
        .arg(&picture)
        .output()
        .unwrap();
    assert!(
        made.status.success(),
        "aifnav panorama failed: {}",
        String::from_utf8_lossy(&made.stderr)
    );
    let sent = aifnav()
        .args(["goal", "--prefix", &prefix, "--image"])
        .arg(&picture)
        .args(["--wait", "--timeout", "240"])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&sent.stdout);
    assert!(
        sent.status.success(),
        "aifnav goal --image failed: {out}{}",
        String::from_utf8_lossy(&sent.stderr)
    );
    assert!(out.contains("goal reached at step"), "{out}");
    let back = sim_status(&prefix);
    let miss = (back.x - start.0).hypot(back.y - start.1);
    assert!(
        miss <= 0.5,
        "the agent reported the picture's place reached, but the robot is at ({:.2}, {:.2}), {miss:.2} m from where it was taken ({:.2}, {:.2})",
        back.x,
        back.y,
        start.0,
        start.1
    );
    assert_eq!(
        back.collisions, held.collisions,
        "collided on the way to the start"
    );

    held_run.stop();
}
