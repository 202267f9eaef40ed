//! Pipeline latency over iceoryx2, between processes, measured (never asserted).
//!
//! `cargo run --release -p aifnav-bench --bin pipeline [-- --json]`
//!
//! The binary is the sensor and the final subscriber; it re-executes itself
//! (`std::env::current_exe()`) as the other nodes, which block in a WaitSet on events
//! (no spinning), exactly like the real nodes. Every run uses a fresh service prefix
//! (`aifnav_bench/<pid>_<time>/...`), so runs never share services.
//!
//! 1. **Panorama hop**: a ~1 MiB RGB8 panorama slice (1024 x 341 x 3 bytes) goes to a child
//!    process, which touches its header and first/last bytes and answers with a small
//!    [`Goal`]. Reported: one-way = RTT / 2, the host-clock one-way latency from the
//!    header's `stamps.ingest_ns` (stamped just before the publish call) to the child's
//!    `now_ns()` when it holds the sample, and the duration of the publish call itself.
//!    Variants: `send_with` writing the header and two bytes (what a zero-copy producer
//!    would do), `send_with` filling the whole buffer, and, for comparison, a raw iceoryx2
//!    publisher on the same service that loans the slice *uninitialised* and writes the
//!    header and two bytes only (`send_with` cannot: it loans through iceoryx2's
//!    `loan_slice`, which first writes a default value into every byte).
//! 2. **Pipeline overhead**: sensor (odom + scan + 256 x 64 panorama) -> perception process
//!    -> inference process -> goal back to the sensor process, lock-step (the next step is
//!    published when the goal of the previous one arrived). First with pass-through nodes
//!    (an Observation right away on each panorama, a Goal right away on each Observation),
//!    then with the real `PerceptionNode` and `InferenceNode` (`turtlebot3_waffle`), the
//!    panorama and the 360-beam scan changing a little every step. There is no control
//!    node: the model never hears a motion outcome, so it decides from where it stands.
//!
//! Figures are nearest-rank percentiles of one run, with the sample counts; warm-up steps
//! (connection, page faults of the shared memory) are excluded.

use std::fmt::Debug;
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use aifnav_config::RobotProfile;
use aifnav_inference::adapter::InferenceNode;
use aifnav_messages::{
    Belief, Goal, Observation, Odom, PanoramaHeader, PixelEncoding, Scan, StampChain,
};
use aifnav_messages::{ServiceNames, Topic};
use aifnav_perception::adapter::PerceptionNode;
use aifnav_runtime::now_ns;
use aifnav_transport::{Bus, Service, Sub, waitset};
use anyhow::{Context, anyhow, bail, ensure};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::{
    AllocationStrategy, CallbackProgression, WaitSet, WaitSetGuard, ZeroCopySend,
};
use iceoryx2::waitset::WaitSetRunResult;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// First argument of a child process: `--child <role> <prefix>`.
const CHILD_FLAG: &str = "--child";
/// `stamps.sensor_ns` of the last message of a section: every node forwards it and exits.
const STOP: u64 = u64::MAX;
/// Robot profile of the real nodes.
const PROFILE: &str = "turtlebot3_waffle";
/// How often a child checks that its parent still runs.
const PARENT_CHECK: Duration = Duration::from_millis(500);
/// Longest wait for one answer before the run is declared broken.
const REPLY_TIMEOUT: Duration = Duration::from_secs(10);
/// Longest time the children get to connect.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(20);

/// The 1 MiB panorama of section 1: 1024 x 341 x 3 = 1,047,552 bytes.
const BIG_W: u32 = 1024;
const BIG_H: u32 = 341;
/// The panorama of section 2, the size perception works at.
const SMALL_W: u32 = 256;
const SMALL_H: u32 = 64;
const BEAMS: usize = 360;

/// Targets from the issue (reported against, never asserted).
const TARGET_HOP_P50_US: f64 = 20.0;
const TARGET_CHAIN_P99_US: f64 = 100.0;

fn main() -> ExitCode {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = if args.first().map(String::as_str) == Some(CHILD_FLAG) {
        match (args.get(1), args.get(2)) {
            (Some(role), Some(prefix)) => run_child(role, prefix),
            _ => Err(anyhow!("usage: pipeline {CHILD_FLAG} <role> <prefix>")),
        }
    } else {
        Options::parse(&args).and_then(run)
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("pipeline: {e:#}");
            ExitCode::FAILURE
        }
    }
}

// ------------------------------------------------------------------------------------
// Options and report
// ------------------------------------------------------------------------------------

#[derive(Debug, Clone, Copy)]
struct Options {
    json: bool,
    hop_samples: usize,
    hop_warmup: usize,
    steps: usize,
    real_steps: usize,
    warmup: usize,
}

const USAGE: &str = "\
usage: pipeline [--json] [--hop-samples N] [--steps N] [--real-steps N] [--warmup N]

Pipeline latency over iceoryx2 between processes (see the source for what is measured).
  --json            print one JSON object instead of the table
  --hop-samples N   round trips per panorama-hop variant (default 2000)
  --steps N         pass-through pipeline steps (default 3000)
  --real-steps N    steps with the real perception and inference nodes (default 2000)
  --warmup N        unmeasured steps before each series (default 200, at most 50 with
                    the real nodes)";

impl Options {
    fn parse(args: &[String]) -> anyhow::Result<Self> {
        let mut o = Options {
            json: false,
            hop_samples: 2000,
            hop_warmup: 200,
            steps: 3000,
            real_steps: 2000,
            warmup: 200,
        };
        let mut it = args.iter();
        while let Some(a) = it.next() {
            let mut count = |name: &str| -> anyhow::Result<usize> {
                let v = it
                    .next()
                    .ok_or_else(|| anyhow!("{name} needs a value\n{USAGE}"))?;
                let n: usize = v
                    .parse()
                    .map_err(|_| anyhow!("{name} {v}: not a count\n{USAGE}"))?;
                ensure!(n > 0, "{name} must be at least 1");
                Ok(n)
            };
            match a.as_str() {
                "--json" => o.json = true,
                "--hop-samples" => o.hop_samples = count(a)?,
                "--steps" => o.steps = count(a)?,
                "--real-steps" => o.real_steps = count(a)?,
                "--warmup" => {
                    o.warmup = count(a)?;
                    o.hop_warmup = o.warmup;
                }
                "-h" | "--help" => {
                    println!("{USAGE}");
                    std::process::exit(0);
                }
                other => bail!("unknown argument {other:?}\n{USAGE}"),
            }
        }
        Ok(o)
    }
}

/// Latency distribution of one series, microseconds.
#[derive(Debug, Clone, Copy, Serialize)]
struct Summary {
    samples: usize,
    p50_us: f64,
    p99_us: f64,
    max_us: f64,
    mean_us: f64,
}

impl Summary {
    fn of_ns(mut v: Vec<u64>) -> Self {
        if v.is_empty() {
            return Self {
                samples: 0,
                p50_us: f64::NAN,
                p99_us: f64::NAN,
                max_us: f64::NAN,
                mean_us: f64::NAN,
            };
        }
        v.sort_unstable();
        // Nearest-rank percentile.
        let pct = |p: f64| {
            let i = ((v.len() as f64 * p).ceil() as usize).clamp(1, v.len()) - 1;
            v[i] as f64 / 1e3
        };
        Self {
            samples: v.len(),
            p50_us: pct(0.5),
            p99_us: pct(0.99),
            max_us: v[v.len() - 1] as f64 / 1e3,
            mean_us: v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64 / 1e3,
        }
    }
}

#[derive(Debug, Serialize)]
struct HopVariant {
    name: &'static str,
    description: &'static str,
    /// RTT / 2: publish + wake the child + touch + small reply + wake the parent, halved.
    one_way_rtt_half: Summary,
    /// `now_ns()` in the child holding the sample minus the header's `ingest_ns`.
    one_way_host_clock: Summary,
    /// The publisher's call: loan, fill, send, notify.
    publish_call: Summary,
    round_trip: Summary,
}

#[derive(Debug, Serialize)]
struct HopReport {
    width: u32,
    height: u32,
    payload_bytes: usize,
    target_one_way_p50_us: f64,
    /// Whether `send_with` (header only) meets the target on `one_way_rtt_half.p50_us`
    /// and on `one_way_host_clock.p50_us`.
    send_with_meets_target_rtt_half: bool,
    send_with_meets_target_host_clock: bool,
    variants: Vec<HopVariant>,
}

#[derive(Debug, Serialize)]
struct ChainReport {
    nodes: &'static str,
    steps: usize,
    /// Steps a node rejected (not in the figures).
    rejected: usize,
    panorama: String,
    scan_beams: usize,
    /// Sensor process: `ingest_ns` -> the three publish calls returned. On 2 cores this
    /// can include being preempted by the perception process the panorama woke.
    sensor_publish: Summary,
    /// `ingest_ns` -> `observation_ns` (perception's stamp).
    ingest_to_observation: Summary,
    /// `observation_ns` -> `decision_ns` (inference's stamp).
    observation_to_decision: Summary,
    /// `decision_ns` -> goal received by the sensor process.
    decision_to_goal_received: Summary,
    /// `observation_ns` -> goal received: "decision within X of the observation".
    observation_to_goal_received: Summary,
    /// `ingest_ns` -> goal received by the sensor process.
    sensor_to_goal_received: Summary,
    /// The last Belief of the real inference node: the size of the map it planned on.
    #[serde(skip_serializing_if = "Option::is_none")]
    final_belief: Option<FinalBelief>,
}

#[derive(Debug, Serialize)]
struct FinalBelief {
    step: u64,
    states: u32,
    observation_ids: u32,
    mode: u32,
}

#[derive(Debug, Serialize)]
struct Report {
    command: &'static str,
    cpus: usize,
    /// `/proc/loadavg` (1, 5, 15 min) before and after the run: the machine is shared.
    load_before: Option<[f64; 3]>,
    load_after: Option<[f64; 3]>,
    service_prefix: String,
    panorama_hop: HopReport,
    pipeline_passthrough: ChainReport,
    /// Whether the pass-through chain meets the target on `sensor_to_goal_received.p99_us`.
    passthrough_meets_target: bool,
    target_passthrough_p99_us: f64,
    pipeline_real: ChainReport,
}

fn load_average() -> Option<[f64; 3]> {
    let s = std::fs::read_to_string("/proc/loadavg").ok()?;
    let mut it = s.split_whitespace().map(|v| v.parse::<f64>().ok());
    Some([it.next()??, it.next()??, it.next()??])
}

fn run(o: Options) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let load_before = load_average();
    let base = format!(
        "aifnav_bench/{}_{}/",
        std::process::id(),
        now_ns() % 1_000_000_000_000
    );
    let say = |s: &str| {
        if !o.json {
            eprintln!("{s}");
        }
    };
    say(&format!("pipeline: service prefix {base}"));
    say("pipeline: 1/3 panorama hop ...");
    let hop = bench_hop(&o, &format!("{base}hop/"))?;
    say("pipeline: 2/3 pass-through pipeline ...");
    let pass = bench_chain(&o, &format!("{base}pass/"), false)?;
    say("pipeline: 3/3 pipeline with the real nodes ...");
    let real = bench_chain(&o, &format!("{base}real/"), true)?;
    let report = Report {
        command: "cargo run --release -p aifnav-bench --bin pipeline",
        cpus: std::thread::available_parallelism().map_or(1, |n| n.get()),
        load_before,
        load_after: load_average(),
        service_prefix: base,
        passthrough_meets_target: pass.sensor_to_goal_received.p99_us <= TARGET_CHAIN_P99_US,
        target_passthrough_p99_us: TARGET_CHAIN_P99_US,
        panorama_hop: hop,
        pipeline_passthrough: pass,
        pipeline_real: real,
    };
    if o.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_table(&report);
        println!("\n(run took {:.1} s)", t0.elapsed().as_secs_f64());
    }
    Ok(())
}

fn print_table(r: &Report) {
    let row = |label: &str, metric: &str, s: &Summary| {
        println!(
            "  {label:<30} {metric:<34} {:>6} {:>9.1} {:>9.1} {:>9.1}",
            s.samples, s.p50_us, s.p99_us, s.max_us
        );
    };
    let head = || {
        println!(
            "  {:<30} {:<34} {:>6} {:>9} {:>9} {:>9}",
            "", "", "n", "p50 us", "p99 us", "max us"
        );
    };
    let h = &r.panorama_hop;
    let load = |l: Option<[f64; 3]>| l.map_or("?".into(), |l| format!("{:.2}", l[0]));
    println!(
        "aifnav pipeline latency over iceoryx2 ({} CPUs, load {} -> {}, release, blocking WaitSets)",
        r.cpus,
        load(r.load_before),
        load(r.load_after)
    );
    println!(
        "\n1. Panorama hop, {} x {} RGB8 = {} bytes, to a child process and a small reply back",
        h.width, h.height, h.payload_bytes
    );
    head();
    for v in &h.variants {
        row(v.name, "one-way = RTT / 2", &v.one_way_rtt_half);
        row(
            "",
            "one-way, ingest_ns -> child now_ns",
            &v.one_way_host_clock,
        );
        row("", "publish call (loan..notify)", &v.publish_call);
    }
    let met = |m: bool| if m { "met" } else { "NOT met" };
    println!(
        "  target: one-way p50 <= {} us with send_with: RTT / 2 {} ({:.1} us), host clock {} \
         ({:.1} us)",
        h.target_one_way_p50_us,
        met(h.send_with_meets_target_rtt_half),
        h.variants[0].one_way_rtt_half.p50_us,
        met(h.send_with_meets_target_host_clock),
        h.variants[0].one_way_host_clock.p50_us,
    );
    for (n, c) in [(2, &r.pipeline_passthrough), (3, &r.pipeline_real)] {
        println!(
            "\n{n}. Pipeline, {} nodes: sensor -> perception -> inference -> goal back, {} steps \
             ({} rejected), panorama {}, {}-beam scan",
            c.nodes, c.steps, c.rejected, c.panorama, c.scan_beams
        );
        head();
        row(
            "sensor publish",
            "ingest -> odom+scan+pano sent",
            &c.sensor_publish,
        );
        row(
            "perception hop",
            "ingest -> observation_ns",
            &c.ingest_to_observation,
        );
        row(
            "inference hop",
            "observation_ns -> decision_ns",
            &c.observation_to_decision,
        );
        row(
            "goal hop",
            "decision_ns -> goal received",
            &c.decision_to_goal_received,
        );
        row(
            "decision",
            "observation_ns -> goal received",
            &c.observation_to_goal_received,
        );
        row(
            "chain",
            "ingest_ns -> goal received",
            &c.sensor_to_goal_received,
        );
        if let Some(b) = &c.final_belief {
            println!(
                "  model after {} steps: {} states, {} observation ids, mode code {}",
                b.step, b.states, b.observation_ids, b.mode
            );
        }
    }
    let p = &r.pipeline_passthrough.sensor_to_goal_received;
    println!(
        "  target: pass-through chain p99 <= {} us: {} ({:.1} us)",
        r.target_passthrough_p99_us,
        if r.passthrough_meets_target {
            "met"
        } else {
            "NOT met"
        },
        p.p99_us
    );
    let d = &r.pipeline_real.observation_to_goal_received;
    println!(
        "  real nodes: decision within {:.2} ms (p50) / {:.2} ms (p99) of the observation",
        d.p50_us / 1e3,
        d.p99_us / 1e3
    );
}

// ------------------------------------------------------------------------------------
// Child processes
// ------------------------------------------------------------------------------------

/// The children of one section, stopped (or killed, by handle) when dropped.
#[derive(Default)]
struct Children {
    list: Vec<(String, Child)>,
}

impl Children {
    fn spawn(&mut self, role: &str, prefix: &str) -> anyhow::Result<()> {
        let exe = std::env::current_exe().context("locating the benchmark binary")?;
        let child = Command::new(exe)
            .args([CHILD_FLAG, role, prefix])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .with_context(|| format!("spawning the {role} process"))?;
        self.list.push((role.to_string(), child));
        Ok(())
    }

    /// Fails if a child has exited.
    fn check_alive(&mut self) -> anyhow::Result<()> {
        for (role, c) in &mut self.list {
            if let Some(status) = c.try_wait()? {
                bail!("the {role} process exited early ({status})");
            }
        }
        Ok(())
    }

    /// Waits for every child to exit (after the STOP message), killing stragglers.
    fn join(&mut self, grace: Duration) -> anyhow::Result<()> {
        let deadline = Instant::now() + grace;
        let mut failed = Vec::new();
        while !self.list.is_empty() {
            let mut i = 0;
            while i < self.list.len() {
                if let Some(status) = self.list[i].1.try_wait()? {
                    let (role, _) = self.list.swap_remove(i);
                    if !status.success() {
                        failed.push(format!("{role}: {status}"));
                    }
                } else {
                    i += 1;
                }
            }
            if Instant::now() > deadline {
                for (role, c) in &mut self.list {
                    let _ = c.kill();
                    let _ = c.wait();
                    failed.push(format!("{role}: did not stop, killed"));
                }
                self.list.clear();
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        ensure!(failed.is_empty(), "child processes: {}", failed.join(", "));
        Ok(())
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        for (_, c) in &mut self.list {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn run_child(role: &str, prefix: &str) -> anyhow::Result<()> {
    let names = ServiceNames::new(prefix)?;
    match role {
        "hop-echo" => child_hop_echo(names),
        "perception-pass" => child_perception(names, false),
        "perception-real" => child_perception(names, true),
        "inference-pass" => child_inference(names, false),
        "inference-real" => child_inference(names, true),
        other => bail!("unknown child role {other:?}"),
    }
}

/// Stops a child's loop when its parent is gone (it would otherwise block forever).
struct ParentWatch(u32);

impl ParentWatch {
    fn new() -> Self {
        Self(std::os::unix::process::parent_id())
    }
    fn parent_gone(&self) -> bool {
        std::os::unix::process::parent_id() != self.0
    }
}

fn finish(
    r: Result<WaitSetRunResult, impl Debug>,
    failure: Option<anyhow::Error>,
) -> anyhow::Result<()> {
    if let Some(e) = failure {
        return Err(e);
    }
    r.map_err(|e| anyhow!("waitset: {e:?}"))?;
    Ok(())
}

/// Section 1's child: touches each panorama and answers with a Goal carrying the
/// header's stamps, `observation_ns` = when it held the sample.
fn child_hop_echo(names: ServiceNames) -> anyhow::Result<()> {
    let bus = Bus::new(names, "bench_hop_echo")?;
    let pano = bus.panorama_subscriber()?;
    let reply = bus.publisher::<Goal>(Topic::Goal)?;
    let ws = waitset()?;
    let pano_g = ws.attach_notification(pano.listener())?;
    let tick = ws.attach_interval(PARENT_CHECK)?;
    let parent = ParentWatch::new();
    let mut pending: Vec<(StampChain, u64, (u8, u8))> = Vec::with_capacity(8);
    let mut failure = None;
    let r = ws.wait_and_process(|id| {
        if id.has_event_from(&tick) && parent.parent_gone() {
            return CallbackProgression::Stop;
        }
        if !id.has_event_from(&pano_g) {
            return CallbackProgression::Continue;
        }
        let drained = pano.drain(|h, px| {
            let t = now_ns();
            let first = px.first().copied().unwrap_or(0);
            let last = px.last().copied().unwrap_or(0);
            std::hint::black_box((h.width, h.height, h.heading));
            pending.push((h.stamps, t, (first, last)));
        });
        if let Err(e) = drained {
            failure = Some(e.into());
            return CallbackProgression::Stop;
        }
        let mut stop = false;
        for (stamps, t, (first, last)) in pending.drain(..) {
            let goal = Goal {
                stamps: StampChain {
                    observation_ns: t,
                    ..stamps
                },
                seq: stamps.sensor_ns,
                target_state: u32::from(first) << 8 | u32::from(last),
                ..Goal::default()
            };
            if let Err(e) = reply.send(goal) {
                failure = Some(e.into());
                return CallbackProgression::Stop;
            }
            stop |= stamps.sensor_ns == STOP;
        }
        if stop {
            CallbackProgression::Stop
        } else {
            CallbackProgression::Continue
        }
    });
    finish(r, failure)
}

/// Perception: on each panorama, the latest scan and odometry (as the real node reads
/// them), then an Observation: the real node's, or a fixed one (pass-through).
fn child_perception(names: ServiceNames, real: bool) -> anyhow::Result<()> {
    let profile = RobotProfile::builtin(PROFILE)?;
    let mut node = if real {
        Some(PerceptionNode::new(&profile)?)
    } else {
        None
    };
    let template = Observation::new(
        StampChain::default(),
        0,
        false,
        1.0,
        &vec![1.0; profile.model.n_headings as usize],
        (0.0, 0.0, 0.0),
        profile.lidar.range_max,
    )?;
    let bus = Bus::new(names, "bench_perception")?;
    let pano_sub = bus.panorama_subscriber()?;
    let scan_sub = bus.subscriber::<Scan>(Topic::Scan)?;
    let odom_sub = bus.subscriber::<Odom>(Topic::Odom)?;
    let belief_sub = bus.subscriber::<Belief>(Topic::Belief)?;
    let obs_pub = bus.publisher::<Observation>(Topic::Observation)?;
    let ws = waitset()?;
    let pano_g = ws.attach_notification(pano_sub.listener())?;
    let belief_g = ws.attach_notification(belief_sub.listener())?;
    let tick = ws.attach_interval(PARENT_CHECK)?;
    let parent = ParentWatch::new();
    let (mut scan, mut odom): (Option<Scan>, Option<Odom>) = (None, None);
    let mut pending: Vec<Observation> = Vec::with_capacity(8);
    let mut failure: Option<anyhow::Error> = None;
    let r = ws.wait_and_process(|id| {
        if id.has_event_from(&tick) && parent.parent_gone() {
            return CallbackProgression::Stop;
        }
        if id.has_event_from(&belief_g) {
            let r = belief_sub.drain(|b| {
                if let Some(n) = node.as_mut() {
                    n.on_belief(&b);
                }
            });
            if let Err(e) = r {
                failure = Some(e.into());
                return CallbackProgression::Stop;
            }
        }
        if !id.has_event_from(&pano_g) {
            return CallbackProgression::Continue;
        }
        let drained = pano_sub.drain(|h, px| {
            if let Ok(Some(s)) = scan_sub.latest() {
                scan = Some(s);
            }
            if let Ok(Some(o)) = odom_sub.latest() {
                odom = Some(o);
            }
            let stamps = h.stamps;
            let obs = match (node.as_mut(), scan.as_ref(), odom.as_ref()) {
                (Some(n), Some(s), Some(o)) if stamps.sensor_ns != STOP => {
                    // A rejected input goes on as an invalid observation, so that
                    // inference answers (with a rejection) and the sensor counts it.
                    n.on_panorama(h, px, s, o, now_ns()).unwrap_or_else(|_| {
                        with_stamps(&template, stamps.observed(now_ns()), false)
                    })
                }
                (Some(_), ..) if stamps.sensor_ns != STOP => {
                    with_stamps(&template, stamps.observed(now_ns()), false)
                }
                _ => {
                    std::hint::black_box((h.width, px.first(), px.last()));
                    with_stamps(&template, stamps.observed(now_ns()), true)
                }
            };
            pending.push(obs);
        });
        if let Err(e) = drained {
            failure = Some(e.into());
            return CallbackProgression::Stop;
        }
        let mut stop = false;
        for mut obs in pending.drain(..) {
            // Stamped when published, as the perception process does.
            obs.stamps = obs.stamps.observed(now_ns());
            if let Err(e) = obs_pub.send(obs) {
                failure = Some(e.into());
                return CallbackProgression::Stop;
            }
            stop |= obs.stamps.sensor_ns == STOP;
        }
        if stop {
            CallbackProgression::Stop
        } else {
            CallbackProgression::Continue
        }
    });
    finish(r, failure)
}

/// `template` with other stamps; `valid == false` makes it fail validation (no headings).
// A function rather than `Observation { stamps, ..template }` in the closure above: that
// form crashes rustc 1.95 (broken MIR on the const-length array field).
fn with_stamps(template: &Observation, stamps: StampChain, valid: bool) -> Observation {
    let mut o = *template;
    o.stamps = stamps;
    if !valid {
        o.n_headings = 0;
    }
    o
}

/// Inference: on each Observation (carrying its odometry), a Goal: the real node's
/// (and its Belief), or one built right away (pass-through). A rejected step answers
/// with `seq = 0`.
fn child_inference(names: ServiceNames, real: bool) -> anyhow::Result<()> {
    let profile = RobotProfile::builtin(PROFILE)?;
    let mut node = if real {
        Some(InferenceNode::new(&profile, 1)?)
    } else {
        None
    };
    let bus = Bus::new(names, "bench_inference")?;
    let obs_sub = bus.subscriber::<Observation>(Topic::Observation)?;
    let goal_pub = bus.publisher::<Goal>(Topic::Goal)?;
    let belief_pub = bus.publisher::<Belief>(Topic::Belief)?;
    let ws = waitset()?;
    let obs_g = ws.attach_notification(obs_sub.listener())?;
    let tick = ws.attach_interval(PARENT_CHECK)?;
    let parent = ParentWatch::new();
    let mut pending: Vec<Observation> = Vec::with_capacity(8);
    let mut failure: Option<anyhow::Error> = None;
    let r = ws.wait_and_process(|id| {
        if id.has_event_from(&tick) && parent.parent_gone() {
            return CallbackProgression::Stop;
        }
        if !id.has_event_from(&obs_g) {
            return CallbackProgression::Continue;
        }
        let mut step = || -> anyhow::Result<bool> {
            obs_sub.drain(|o| pending.push(o))?;
            let mut stop = false;
            for obs in pending.drain(..) {
                let rejected = Goal {
                    stamps: obs.stamps.decided(now_ns()),
                    seq: 0,
                    ..Goal::default()
                };
                if obs.stamps.sensor_ns == STOP {
                    goal_pub.send(Goal {
                        seq: STOP,
                        ..rejected
                    })?;
                    stop = true;
                    continue;
                }
                match node.as_mut() {
                    Some(n) => match n.on_observation(&obs, now_ns()) {
                        Ok((goal, belief)) => {
                            goal_pub.send(goal)?;
                            belief_pub.send(belief)?;
                        }
                        Err(_) => goal_pub.send(rejected)?,
                    },
                    None => goal_pub.send(Goal {
                        stamps: obs.stamps.decided(now_ns()),
                        seq: obs.stamps.sensor_ns,
                        ..Goal::default()
                    })?,
                }
            }
            Ok(stop)
        };
        match step() {
            Ok(false) => CallbackProgression::Continue,
            Ok(true) => CallbackProgression::Stop,
            Err(e) => {
                failure = Some(e);
                CallbackProgression::Stop
            }
        }
    });
    finish(r, failure)
}

// ------------------------------------------------------------------------------------
// The parent: waiting for answers
// ------------------------------------------------------------------------------------

/// Blocks in the WaitSet until a message on `sub` satisfies `want`, or `timeout`.
/// Returns it with the host time it was taken from the queue.
fn wait_for<T: Debug + Copy + ZeroCopySend + 'static>(
    ws: &WaitSet<Service>,
    guard: &WaitSetGuard<'_, '_, Service>,
    sub: &Sub<T>,
    timeout: Duration,
    mut want: impl FnMut(&T) -> bool,
) -> anyhow::Result<Option<(T, u64)>> {
    let deadline = Instant::now() + timeout;
    loop {
        let mut found = None;
        let mut failure = None;
        let left = deadline.saturating_duration_since(Instant::now());
        let r = ws
            .wait_and_process_once_with_timeout(
                |id| {
                    if id.has_event_from(guard) {
                        let r = sub.drain(|m| {
                            if found.is_none() && want(&m) {
                                found = Some((m, now_ns()));
                            }
                        });
                        if let Err(e) = r {
                            failure = Some(e);
                        }
                    }
                    CallbackProgression::Continue
                },
                left,
            )
            .map_err(|e| anyhow!("waitset: {e:?}"))?;
        if let Some(e) = failure {
            return Err(e.into());
        }
        if matches!(
            r,
            WaitSetRunResult::Interrupt | WaitSetRunResult::TerminationRequest
        ) {
            bail!("interrupted");
        }
        if found.is_some() {
            return Ok(found);
        }
        if Instant::now() >= deadline {
            return Ok(None);
        }
    }
}

/// Publishes probes (`publish(seq)`) until an answer to one of them comes back: then
/// every port is connected. Returns the next free sequence number.
fn connect(
    ws: &WaitSet<Service>,
    guard: &WaitSetGuard<'_, '_, Service>,
    sub: &Sub<Goal>,
    children: &mut Children,
    mut seq: u64,
    mut publish: impl FnMut(u64) -> anyhow::Result<()>,
) -> anyhow::Result<u64> {
    let first = seq;
    let deadline = Instant::now() + CONNECT_TIMEOUT;
    loop {
        children.check_alive()?;
        ensure!(
            Instant::now() < deadline,
            "no answer from the child processes within {CONNECT_TIMEOUT:?}"
        );
        publish(seq)?;
        seq += 1;
        let got = wait_for(ws, guard, sub, Duration::from_millis(20), |g| {
            (first..seq).contains(&g.stamps.sensor_ns)
        })?;
        if got.is_some() {
            // Let late answers to earlier probes arrive and drop them.
            let _ = wait_for(ws, guard, sub, Duration::from_millis(50), |_| false)?;
            return Ok(seq);
        }
    }
}

// ------------------------------------------------------------------------------------
// Section 1: the panorama hop
// ------------------------------------------------------------------------------------

fn service_name(name: &str) -> anyhow::Result<iceoryx2::prelude::ServiceName> {
    iceoryx2::prelude::ServiceName::new(name).map_err(|e| anyhow!("service name {name}: {e:?}"))
}

/// A publisher on the stack's panorama service that loans the slice uninitialised:
/// what `PanoramaPub::send_with` would be without its implicit memset.
struct UninitPanoramaPublisher {
    publisher: Publisher<Service, [u8], PanoramaHeader>,
    notifier: Notifier<Service>,
}

impl UninitPanoramaPublisher {
    /// Opens the services `bus.panorama_publisher()` created (same settings).
    fn open(bus: &Bus, max_len: usize) -> anyhow::Result<Self> {
        let names = bus.names();
        let svc = bus
            .node()
            .service_builder(&service_name(&names.data(Topic::Panorama))?)
            .publish_subscribe::<[u8]>()
            .user_header::<PanoramaHeader>()
            .open()
            .map_err(|e| anyhow!("opening the panorama service: {e:?}"))?;
        let publisher = svc
            .publisher_builder()
            .initial_max_slice_len(max_len)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| anyhow!("creating the raw panorama publisher: {e:?}"))?;
        let event = bus
            .node()
            .service_builder(&service_name(&names.event(Topic::Panorama))?)
            .event()
            .open()
            .map_err(|e| anyhow!("opening the panorama event service: {e:?}"))?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| anyhow!("creating the panorama notifier: {e:?}"))?;
        Ok(Self {
            publisher,
            notifier,
        })
    }

    /// Writes the header and the first and last byte only, sends, notifies.
    fn send_header_only(&self, header: PanoramaHeader, len: usize, mark: u8) -> anyhow::Result<()> {
        let mut sample = self
            .publisher
            .loan_slice_uninit(len)
            .map_err(|e| anyhow!("loan: {e:?}"))?;
        *sample.user_header_mut() = header;
        let payload = sample.payload_mut();
        payload[0].write(mark);
        payload[len - 1].write(mark);
        // SAFETY: this is the benchmark of a producer that writes only part of a buffer.
        // The payload lives in shared memory that was zeroed by the kernel when mapped or
        // holds an earlier sample, so every byte has a value; this process never reads
        // them, and the subscriber reads only the two bytes written above.
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(|e| anyhow!("send: {e:?}"))?;
        self.notifier
            .notify()
            .map_err(|e| anyhow!("notify: {e:?}"))?;
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum HopKind {
    SendWithHeaderOnly,
    SendWithFullFill,
    UninitHeaderOnly,
}

impl HopKind {
    const ALL: [HopKind; 3] = [
        HopKind::SendWithHeaderOnly,
        HopKind::SendWithFullFill,
        HopKind::UninitHeaderOnly,
    ];

    fn name(self) -> &'static str {
        match self {
            HopKind::SendWithHeaderOnly => "send_with, header + 2 bytes",
            HopKind::SendWithFullFill => "send_with, whole buffer filled",
            HopKind::UninitHeaderOnly => "raw uninit loan, header + 2 B",
        }
    }

    fn description(self) -> &'static str {
        match self {
            HopKind::SendWithHeaderOnly => {
                "PanoramaPub::send_with whose fill closure writes the first and last byte \
                 (loan_slice still writes all 1 MiB with zeros before the closure runs)"
            }
            HopKind::SendWithFullFill => {
                "PanoramaPub::send_with whose fill closure writes every byte (a renderer)"
            }
            HopKind::UninitHeaderOnly => {
                "iceoryx2 loan_slice_uninit on the same service, header and first/last byte \
                 written: the transport cost alone (not possible through aifnav_transport)"
            }
        }
    }
}

fn bench_hop(o: &Options, prefix: &str) -> anyhow::Result<HopReport> {
    let names = ServiceNames::new(prefix)?;
    let bus = Bus::new(names.clone(), "bench_sensor")?;
    let template = PanoramaHeader::new(
        StampChain::default(),
        0.0,
        BIG_W,
        BIG_H,
        PixelEncoding::Rgb8,
    )?;
    let len = template.payload_len().expect("valid header");
    let pano = bus.panorama_publisher(len)?;
    let raw = UninitPanoramaPublisher::open(&bus, len)?;
    let replies = bus.subscriber::<Goal>(Topic::Goal)?;
    let ws = waitset()?;
    let guard = ws.attach_notification(replies.listener())?;
    let mut children = Children::default();
    children.spawn("hop-echo", names.prefix())?;

    let publish = |kind: HopKind, seq: u64| -> anyhow::Result<()> {
        let header = PanoramaHeader {
            stamps: StampChain::ingest(seq, now_ns()),
            ..template
        };
        let mark = seq as u8;
        match kind {
            HopKind::SendWithHeaderOnly => pano.send_with(header, len, |b| {
                b[0].write(mark);
                b[len - 1].write(mark);
            })?,
            HopKind::SendWithFullFill => pano.send_with(header, len, |b| {
                b.iter_mut().for_each(|x| {
                    x.write(mark);
                })
            })?,
            HopKind::UninitHeaderOnly => raw.send_header_only(header, len, mark)?,
        }
        Ok(())
    };
    let mut seq = connect(&ws, &guard, &replies, &mut children, 1, |s| {
        publish(HopKind::SendWithHeaderOnly, s)
    })?;

    // The variants take turns, round trip by round trip, so that they share the same
    // background load (the machine is shared).
    let mut samples: [[Vec<u64>; 3]; 3] = Default::default();
    for i in 0..o.hop_warmup + o.hop_samples {
        for (k, kind) in HopKind::ALL.into_iter().enumerate() {
            let t0 = Instant::now();
            publish(kind, seq)?;
            let t_pub = t0.elapsed();
            let want = seq;
            let got = wait_for(&ws, &guard, &replies, REPLY_TIMEOUT, |g| g.seq == want)?;
            let t_rtt = t0.elapsed();
            let Some((g, _)) = got else {
                children.check_alive()?;
                bail!("panorama hop: no reply to {seq} within {REPLY_TIMEOUT:?}");
            };
            let mark = u32::from(seq as u8);
            ensure!(
                g.target_state == mark << 8 | mark,
                "panorama hop: the child read other first/last bytes than were written"
            );
            seq += 1;
            if i >= o.hop_warmup {
                let [rtt, host, call] = &mut samples[k];
                rtt.push(t_rtt.as_nanos() as u64);
                host.push(g.stamps.observation_ns.saturating_sub(g.stamps.ingest_ns));
                call.push(t_pub.as_nanos() as u64);
            }
        }
    }
    let variants: Vec<HopVariant> = HopKind::ALL
        .into_iter()
        .zip(samples)
        .map(|(kind, [rtt, host, call])| HopVariant {
            name: kind.name(),
            description: kind.description(),
            one_way_rtt_half: Summary::of_ns(rtt.iter().map(|&r| r / 2).collect()),
            one_way_host_clock: Summary::of_ns(host),
            publish_call: Summary::of_ns(call),
            round_trip: Summary::of_ns(rtt),
        })
        .collect();
    pano.send_with(
        PanoramaHeader {
            stamps: StampChain::ingest(STOP, now_ns()),
            ..template
        },
        len,
        |_| {},
    )?;
    children.join(Duration::from_secs(5))?;
    Ok(HopReport {
        width: BIG_W,
        height: BIG_H,
        payload_bytes: len,
        target_one_way_p50_us: TARGET_HOP_P50_US,
        send_with_meets_target_rtt_half: variants[0].one_way_rtt_half.p50_us <= TARGET_HOP_P50_US,
        send_with_meets_target_host_clock: variants[0].one_way_host_clock.p50_us
            <= TARGET_HOP_P50_US,
        variants,
    })
}

// ------------------------------------------------------------------------------------
// Section 2: the pipeline
// ------------------------------------------------------------------------------------

/// Synthetic sensors: a 256 x 64 panorama (sky, floor, coloured shelves) and a 360-beam
/// scan, both with a little noise every step; the robot stands still.
struct Sensors {
    rng: ChaCha8Rng,
    base: Vec<u8>,
    pixels: Vec<u8>,
    base_ranges: Vec<f32>,
    ranges: Vec<f32>,
    scan: Scan,
    odom: Odom,
    header: PanoramaHeader,
}

impl Sensors {
    fn new(seed: u64) -> anyhow::Result<Self> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (w, h) = (SMALL_W as usize, SMALL_H as usize);
        let mut base = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                let v = if y < h / 2 {
                    [120 + y as u8, 150 + y as u8, 200]
                } else {
                    let t = ((x / 8 + y / 4) % 2) as u8 * 30;
                    [70 + t, 60 + t, 50 + t]
                };
                base[(y * w + x) * 3..][..3].copy_from_slice(&v);
            }
        }
        for _ in 0..24 {
            let x0 = rng.random_range(0..w);
            let bw = rng.random_range(4..24);
            let top = rng.random_range(4..h / 2);
            let bottom = rng.random_range(h / 2..h - 4);
            let c: [u8; 3] = [rng.random(), rng.random(), rng.random()];
            for y in top..bottom {
                for x in x0..x0 + bw {
                    base[(y * w + x % w) * 3..][..3].copy_from_slice(&c);
                }
            }
        }
        let base_ranges: Vec<f32> = (0..BEAMS)
            .map(|i| {
                let a = i as f32 * std::f32::consts::TAU / BEAMS as f32;
                2.5 + 1.5 * (3.0 * a).cos() + 0.5 * (7.0 * a).sin()
            })
            .collect();
        let scan = Scan::full_circle(StampChain::default(), 0.12, 12.0, &base_ranges)?;
        Ok(Self {
            rng,
            pixels: base.clone(),
            base,
            ranges: base_ranges.clone(),
            base_ranges,
            scan,
            odom: Odom::new(StampChain::default(), 0.0, 0.0, 0.0, 0.0, 0.0),
            header: PanoramaHeader::new(
                StampChain::default(),
                0.0,
                SMALL_W,
                SMALL_H,
                PixelEncoding::Rgb8,
            )?,
        })
    }

    /// The next step's data (outside the timed region): noise on 2 % of the pixels, on
    /// every beam (1 cm) and on the odometry (1 mm).
    fn advance(&mut self) -> anyhow::Result<()> {
        self.pixels.copy_from_slice(&self.base);
        let n = self.pixels.len();
        for _ in 0..n / 50 {
            let i = self.rng.random_range(0..n);
            self.pixels[i] = self.pixels[i].saturating_add(self.rng.random_range(0..6));
        }
        for (r, b) in self.ranges.iter_mut().zip(&self.base_ranges) {
            *r = b + self.rng.random_range(-0.01..0.01);
        }
        self.scan.set_ranges(&self.ranges)?;
        self.odom.x = self.rng.random_range(-0.001..0.001);
        self.odom.y = self.rng.random_range(-0.001..0.001);
        Ok(())
    }
}

fn bench_chain(o: &Options, prefix: &str, real: bool) -> anyhow::Result<ChainReport> {
    let names = ServiceNames::new(prefix)?;
    let bus = Bus::new(names.clone(), "bench_sensor")?;
    let mut sensors = Sensors::new(7)?;
    let len = sensors.header.payload_len().expect("valid header");
    let odom_pub = bus.publisher::<Odom>(Topic::Odom)?;
    let scan_pub = bus.publisher::<Scan>(Topic::Scan)?;
    let pano_pub = bus.panorama_publisher(len)?;
    let goals = bus.subscriber::<Goal>(Topic::Goal)?;
    // Read once at the end (its queue overflows safely meanwhile).
    let beliefs = bus.subscriber::<Belief>(Topic::Belief)?;
    let ws = waitset()?;
    let guard = ws.attach_notification(goals.listener())?;
    let mut children = Children::default();
    let suffix = if real { "real" } else { "pass" };
    children.spawn(&format!("inference-{suffix}"), names.prefix())?;
    children.spawn(&format!("perception-{suffix}"), names.prefix())?;

    // One step: stamp, publish odom, scan and panorama; returns the stamps and the time
    // the last publish returned.
    let publish = |s: &mut Sensors, seq: u64| -> anyhow::Result<(StampChain, u64)> {
        let stamps = StampChain::ingest(seq, now_ns());
        s.odom.stamps = stamps;
        odom_pub.send(s.odom)?;
        s.scan.stamps = stamps;
        scan_pub.send(s.scan)?;
        let header = PanoramaHeader { stamps, ..s.header };
        pano_pub.send_with(header, len, |b| {
            b.write_copy_of_slice(&s.pixels);
        })?;
        Ok((stamps, now_ns()))
    };
    let first = connect(&ws, &guard, &goals, &mut children, 1, |q| {
        publish(&mut sensors, q).map(|_| ())
    })?;

    let steps = if real { o.real_steps } else { o.steps };
    let warmup = if real { o.warmup.min(50) } else { o.warmup };
    let mut rejected = 0;
    let mut series: [Vec<u64>; 6] = Default::default();
    for (i, seq) in (0..warmup + steps).zip(first..) {
        sensors.advance()?;
        let (stamps, published) = publish(&mut sensors, seq)?;
        let want = seq;
        let got = wait_for(&ws, &guard, &goals, REPLY_TIMEOUT, |g| {
            g.stamps.sensor_ns == want
        })?;
        let Some((g, received)) = got else {
            children.check_alive()?;
            bail!("pipeline: no goal for step {seq} within {REPLY_TIMEOUT:?}");
        };
        if i < warmup {
            continue;
        }
        if g.seq == 0 {
            rejected += 1;
            continue;
        }
        let c = g.stamps;
        for (v, (a, b)) in series.iter_mut().zip([
            (stamps.ingest_ns, published),
            (c.ingest_ns, c.observation_ns),
            (c.observation_ns, c.decision_ns),
            (c.decision_ns, received),
            (c.observation_ns, received),
            (c.ingest_ns, received),
        ]) {
            v.push(b.saturating_sub(a));
        }
    }
    let final_belief = beliefs.latest()?.map(|b| FinalBelief {
        step: b.step,
        states: b.state_count,
        observation_ids: b.observation_count,
        mode: b.mode,
    });
    let (stop, _) = publish(&mut sensors, STOP)?;
    let _ = wait_for(&ws, &guard, &goals, REPLY_TIMEOUT, |g| {
        g.stamps.sensor_ns == stop.sensor_ns
    })?;
    children.join(Duration::from_secs(5))?;
    let [publish_s, perception, inference, goal, decision, total] = series.map(Summary::of_ns);
    Ok(ChainReport {
        nodes: if real {
            "real (PerceptionNode, InferenceNode turtlebot3_waffle)"
        } else {
            "pass-through"
        },
        steps,
        rejected,
        panorama: format!("{SMALL_W} x {SMALL_H} RGB8 ({len} bytes)"),
        scan_beams: BEAMS,
        sensor_publish: publish_s,
        ingest_to_observation: perception,
        observation_to_decision: inference,
        decision_to_goal_received: goal,
        observation_to_goal_received: decision,
        sensor_to_goal_received: total,
        final_belief,
    })
}
