//! `aifnav goal`: sends a goal to a running stack through the goal service and, with
//! `--wait`, follows the agent's beliefs until it reports the goal reached. A goal
//! picture (`--image`) goes to perception instead ([`Topic::GoalImage`]), which matches
//! it to a view and sends inference that view as the goal.

use std::time::{Duration, Instant};

use aifnav_messages::{
    Belief, GoalReply, GoalRequest, GoalStatus, Mode, PanoramaHeader, PixelEncoding, ServiceNames,
    SimStatus, StampChain, Topic,
};
use aifnav_transport::{Bus, GoalClient, Sub};
use anyhow::{Context, bail};

use clap::Args;

/// `aifnav goal`.
#[derive(Debug, Args)]
pub struct GoalArgs {
    /// Go to `x,y` (metres) in --frame.
    #[arg(long, value_parser = parse_xy, allow_hyphen_values = true, conflicts_with_all = ["view", "clear", "image"])]
    pub pose: Option<[f64; 2]>,
    /// Reached within this distance of the pose, metres.
    #[arg(long, default_value_t = 0.75)]
    pub radius: f64,
    /// Go where perception's view ID is seen (the observation ids of `beliefs.csv`).
    #[arg(long, value_name = "ID", conflicts_with_all = ["clear", "image"])]
    pub view: Option<u32>,
    /// Go where this picture was taken: a 360° panorama (PNG or any format the `image`
    /// crate reads; `aifnav panorama` makes one of any map pose), facing any way.
    /// Perception matches it to a view it stored, or stores it as a place not seen yet.
    #[arg(long, value_name = "FILE", conflicts_with = "clear")]
    pub image: Option<std::path::PathBuf>,
    /// Drop the goal: the agent goes back to exploring.
    #[arg(long)]
    pub clear: bool,
    /// Frame of --pose: `agent` (the agent's own frame, the frame of `beliefs.csv`: the
    /// odometry's, origin at the start pose, as corrected onto the agent's map),
    /// `odometry` (the robot's odometry as it reports it, drift included; inference
    /// carries the pose into its own frame with its latest step) or `map` (the
    /// simulator's map frame, carried into the agent's frame by the start pose the
    /// simulator publishes as its odometry origin: the agent's frame is its own estimate
    /// of the start pose's frame, with its drift corrected, so the pose goes as is).
    #[arg(long, value_enum, default_value_t = GoalFrame::Agent)]
    pub frame: GoalFrame,
    /// Service-name prefix of the running stack.
    #[arg(long, default_value = "aifnav/")]
    pub prefix: String,
    /// Wait until the agent reports the goal reached (exit status 1 if it does not
    /// within --timeout).
    #[arg(long)]
    pub wait: bool,
    /// With --wait: how long to wait, seconds.
    #[arg(long, default_value_t = 300.0)]
    pub timeout: f64,
}

/// `aifnav goal --frame`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum GoalFrame {
    Agent,
    Odometry,
    Map,
}

/// Parses `x,y`.
pub fn parse_xy(s: &str) -> Result<[f64; 2], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("`{s}`: {e} (expected x,y)"))?;
    match v.as_slice() {
        [x, y] if x.is_finite() && y.is_finite() => Ok([*x, *y]),
        [_, _] => Err(format!("`{s}`: expected finite numbers x,y")),
        _ => Err(format!("`{s}`: expected two numbers x,y")),
    }
}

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
    if let Some(path) = &a.image {
        return run_image(a, path, timeout, &bus, &beliefs, &status);
    }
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
        // The goal's map position is known only for a map goal (poses of the agent's
        // and the odometry's frames drift from the map).
        match (a.frame, a.pose) {
            (GoalFrame::Map, Some([gx, gy])) => println!(
                "ground truth: robot at ({:.2}, {:.2}) in the map frame, {:.2} m from the goal",
                s.x,
                s.y,
                (s.x - gx).hypot(s.y - gy)
            ),
            _ => println!(
                "ground truth: robot at ({:.2}, {:.2}) in the map frame",
                s.x, s.y
            ),
        }
    }
    Ok(())
}

/// `--image`: publishes the picture to perception and follows the beliefs until the
/// agent takes a view goal (and, with `--wait`, reaches it).
fn run_image(
    a: &GoalArgs,
    path: &std::path::Path,
    timeout: Duration,
    bus: &Bus,
    beliefs: &Sub<Belief>,
    status: &Sub<SimStatus>,
) -> anyhow::Result<()> {
    let img = image::open(path)
        .with_context(|| format!("--image {}", path.display()))?
        .to_rgb8();
    let (w, h) = img.dimensions();
    let header = PanoramaHeader::new(
        StampChain::ingest(0, aifnav_runtime::now_ns()),
        0.0,
        w,
        h,
        PixelEncoding::Rgb8,
    )
    .with_context(|| format!("--image {} ({w}×{h})", path.display()))?;
    let pixels = img.into_raw();
    let publisher = bus.goal_image_publisher(pixels.len())?;
    let end = Instant::now() + Duration::from_secs(5);
    while publisher.connections().subscribers.is_empty() {
        if Instant::now() >= end {
            bail!(
                "no perception node takes goal images on `{}` (is a stack running with --prefix {}? `aifnav explore` prints its prefix)",
                publisher.service(),
                a.prefix
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    // The beliefs so far (the history may hold one of an earlier goal, even reached):
    // only a step after them can show this goal taken.
    let mut before = 0;
    beliefs.drain(|b| before = before.max(b.step))?;
    publisher.send_with(header, pixels.len(), |buf| {
        for (d, &s) in buf.iter_mut().zip(&pixels) {
            d.write(s);
        }
    })?;
    // Perception matches the picture, then asks inference: the first belief of a goal not
    // yet reached is the agent taking it. A held stack hands its last belief (perhaps of
    // an earlier goal, reached) to this subscriber only with its next one, so a reached
    // goal says nothing here; a picture of where the robot already stands is therefore
    // only seen taken at the timeout.
    let taken = wait_belief(beliefs, timeout, |b| {
        b.step > before && b.mode() == Ok(Mode::Goal) && !b.goal_reached()
    })
    .with_context(|| format!("the goal picture {} was not taken", path.display()))?;
    println!(
        "goal taken at step {}: the place of the picture {} ({w}×{h})",
        taken.step,
        path.display()
    );
    if !a.wait {
        return Ok(());
    }
    let reached = wait_reached(beliefs, taken.step, timeout)?;
    println!(
        "goal reached at step {}: believed pose ({:.2}, {:.2}) in the agent's frame, state {}",
        reached.step, reached.x, reached.y, reached.state
    );
    if let Some(s) = latest_status(status) {
        println!(
            "ground truth: robot at ({:.2}, {:.2}, {:.2}) in the map frame",
            s.x, s.y, s.yaw
        );
    }
    Ok(())
}

/// The first valid belief that `pred` accepts, within `timeout`.
fn wait_belief(
    beliefs: &Sub<Belief>,
    timeout: Duration,
    mut pred: impl FnMut(&Belief) -> bool,
) -> anyhow::Result<Belief> {
    let end = Instant::now() + timeout;
    loop {
        let mut found = None;
        beliefs.drain(|b| {
            if found.is_none() && b.validate().is_ok() && pred(&b) {
                found = Some(b);
            }
        })?;
        if let Some(b) = found {
            return Ok(b);
        }
        if Instant::now() >= end {
            bail!("no such belief within {:.0} s", timeout.as_secs_f64());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The request `a` asks for: a pose of the agent's frame as it is, one of the odometry
/// frame for inference to carry into its own, a map-frame pose carried into the agent's
/// frame by the simulator's odometry origin (the start pose).
fn request_of(a: &GoalArgs, sim: Option<&SimStatus>) -> anyhow::Result<GoalRequest> {
    let request = if a.clear {
        GoalRequest::clear()
    } else if let Some(v) = a.view {
        GoalRequest::view(v)
    } else if let Some([x, y]) = a.pose {
        match a.frame {
            GoalFrame::Agent => GoalRequest::pose(x, y, a.radius),
            GoalFrame::Odometry => GoalRequest::odometry_pose(x, y, a.radius),
            GoalFrame::Map => {
                let Some(s) = sim else {
                    bail!(
                        "--frame map needs the simulator's odometry origin, and no simulator publishes on `{}`: give the pose in the odometry frame (--frame odometry) or the agent's (--frame agent)",
                        a.prefix
                    );
                };
                let (x, y) = s.map_to_odometry(x, y);
                GoalRequest::pose(x, y, a.radius)
            }
        }
    } else {
        bail!("give one of --pose x,y, --view ID, --image FILE or --clear");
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
        Ok(aifnav_messages::GoalCommand::OdometryPose) => format!(
            "pose ({:.2}, {:.2}) within {:.2} m (odometry frame)",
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
