//! `aifnav goal`: sends a goal to a running stack through the goal service and, with
//! `--wait`, follows the agent's beliefs until it reports the goal reached.

use std::time::{Duration, Instant};

use aifnav_messages::{Belief, GoalReply, GoalRequest, GoalStatus, ServiceNames, SimStatus, Topic};
use aifnav_transport::{Bus, GoalClient, Sub};
use anyhow::{Context, bail};

use crate::cli::{GoalArgs, GoalFrame};

/// How long to wait for a fresh simulator status (it publishes one every tick while
/// the robot moves; a held stack publishes none, so the history sample is used).
const STATUS_WAIT: Duration = Duration::from_secs(2);

/// Sends the goal of `a`; with `--wait`, returns once it is reached (or fails on the
/// timeout).
pub fn run(a: &GoalArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.timeout.is_finite() && a.timeout > 0.0,
        "--timeout {}: must be a positive number of seconds",
        a.timeout
    );
    let timeout = Duration::from_secs_f64(a.timeout);
    let names = ServiceNames::new(&a.prefix)?;
    let bus = Bus::new(names, &format!("aifnav_goal_{}", std::process::id()))?;
    let client = bus.goal_client()?;
    // Subscribed before the request, so no belief after it is missed.
    let beliefs = bus.subscriber::<Belief>(Topic::Belief)?;
    let status = bus.subscriber::<SimStatus>(Topic::SimStatus)?;
    let sim = latest_status(&status);
    let request = request_of(a, sim.as_ref())?;
    if !client.wait_for_server(Duration::from_secs(5)) {
        bail!(
            "no inference node serves the goal service `{}` (is a stack running with --prefix {}? `aifnav explore` prints its prefix)",
            client.service(),
            a.prefix
        );
    }
    let reply = send(&client, &request)?;
    match (request.command()?, a.frame, sim.as_ref()) {
        (aifnav_messages::GoalCommand::Pose, GoalFrame::Map, Some(_)) => println!(
            "goal taken at step {}: ({:.2}, {:.2}) in the map frame = ({:.2}, {:.2}) in the agent's frame, radius {:.2} m",
            reply.step,
            a.pose.unwrap()[0],
            a.pose.unwrap()[1],
            request.x,
            request.y,
            request.radius
        ),
        _ => println!("goal taken at step {}: {}", reply.step, describe(&request)),
    }
    if !a.wait {
        return Ok(());
    }
    let reached = wait_reached(&beliefs, reply.step, timeout)?;
    println!(
        "goal reached at step {}: believed pose ({:.2}, {:.2}) in the agent's frame, state {}",
        reached.step, reached.x, reached.y, reached.state
    );
    if let Some(s) = latest_status(&status) {
        let (gx, gy) = s.odometry_to_map(request.x, request.y);
        println!(
            "ground truth: robot at ({:.2}, {:.2}) in the map frame, {:.2} m from the goal",
            s.x,
            s.y,
            (s.x - gx).hypot(s.y - gy)
        );
    }
    Ok(())
}

/// The request `a` asks for, a map-frame pose carried into the agent's frame by the
/// simulator's odometry origin.
fn request_of(a: &GoalArgs, sim: Option<&SimStatus>) -> anyhow::Result<GoalRequest> {
    let request = if a.clear {
        GoalRequest::clear()
    } else if let Some(v) = a.view {
        GoalRequest::view(v)
    } else if let Some([x, y]) = a.pose {
        let (x, y) = match a.frame {
            GoalFrame::Agent => (x, y),
            GoalFrame::Map => {
                let Some(s) = sim else {
                    bail!(
                        "--frame map needs the simulator's odometry origin, and no simulator publishes on `{}`: give the pose in the agent's frame (--frame agent; on a robot, the odometry frame)",
                        a.prefix
                    );
                };
                s.map_to_odometry(x, y)
            }
        };
        GoalRequest::pose(x, y, a.radius)
    } else {
        bail!("give one of --pose x,y, --view ID or --clear");
    };
    // The same check inference makes, before anything is sent.
    request
        .validate()
        .with_context(|| format!("invalid goal {}", describe(&request)))?;
    Ok(request)
}

fn send(client: &GoalClient, request: &GoalRequest) -> anyhow::Result<GoalReply> {
    let reply = client
        .request(request, Duration::from_secs(5))
        .with_context(|| format!("goal {}", describe(request)))?;
    match reply.status()? {
        GoalStatus::Accepted => Ok(reply),
        GoalStatus::Rejected => bail!(
            "inference rejected the goal {}: {}",
            describe(request),
            reply.reason()
        ),
    }
}

fn describe(r: &GoalRequest) -> String {
    match r.command() {
        Ok(aifnav_messages::GoalCommand::Pose) => format!(
            "pose ({:.2}, {:.2}) within {:.2} m (agent's frame)",
            r.x, r.y, r.radius
        ),
        Ok(aifnav_messages::GoalCommand::View) => format!("view {}", r.observation),
        Ok(aifnav_messages::GoalCommand::Clear) => "clear".into(),
        Err(e) => e.to_string(),
    }
}

/// The newest simulator status, waiting briefly for one (`None`: no simulator).
fn latest_status(sub: &Sub<SimStatus>) -> Option<SimStatus> {
    let end = Instant::now() + STATUS_WAIT;
    loop {
        if let Ok(Some(s)) = sub.latest()
            && s.validate().is_ok()
        {
            return Some(s);
        }
        if Instant::now() >= end {
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The first belief after step `after` that reports the goal reached.
fn wait_reached(beliefs: &Sub<Belief>, after: u64, timeout: Duration) -> anyhow::Result<Belief> {
    let end = Instant::now() + timeout;
    let mut last: Option<Belief> = None;
    loop {
        let mut found = None;
        beliefs.drain(|b| {
            if b.step > after && b.validate().is_ok() {
                if found.is_none() && b.goal_reached() {
                    found = Some(b);
                }
                last = Some(b);
            }
        })?;
        if let Some(b) = found {
            return Ok(b);
        }
        if Instant::now() >= end {
            bail!(
                "the goal was not reached within {:.0} s{}",
                timeout.as_secs_f64(),
                last.map_or(String::new(), |b| format!(
                    " (last belief: step {}, pose ({:.2}, {:.2}))",
                    b.step, b.x, b.y
                ))
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}
