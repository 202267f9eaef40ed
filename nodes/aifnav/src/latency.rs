//! `aifnav latency`: attaches to a running stack and prints, live, the latency of each hop
//! (from the stamp chain every message carries): sensor -> observation (perception),
//! observation -> goal (inference), sensor -> goal (the chain), scan -> cmd_vel (control
//! loop). p50, p99 and max over each report window and over the whole session.

use std::time::{Duration, Instant};

use aifnav_messages::{Belief, CmdVel, Observation};
use aifnav_messages::{ServiceNames, Topic};
use aifnav_transport::{Bus, waitset};
use iceoryx2::prelude::CallbackProgression;

use aifnav_launch::supervisor::LatencyStats;

/// Per-hop samples (ns).
#[derive(Debug, Default, Clone)]
pub struct HopSamples {
    pub perception: Vec<u64>,
    pub inference: Vec<u64>,
    pub chain: Vec<u64>,
    pub control: Vec<u64>,
}

impl HopSamples {
    fn extend(&mut self, o: &HopSamples) {
        self.perception.extend_from_slice(&o.perception);
        self.inference.extend_from_slice(&o.inference);
        self.chain.extend_from_slice(&o.chain);
        self.control.extend_from_slice(&o.control);
    }

    /// One line per hop.
    pub fn report(&self) -> String {
        let row = |name: &str, v: &[u64]| {
            let s = LatencyStats::from_ns(v.to_vec());
            format!(
                "  {name:<28} n={:<6} p50 {:>8.3} ms  p99 {:>8.3} ms  max {:>8.3} ms\n",
                s.samples, s.p50_ms, s.p99_ms, s.max_ms
            )
        };
        row("panorama -> observation", &self.perception)
            + &row("observation -> goal", &self.inference)
            + &row("panorama -> goal (chain)", &self.chain)
            + &row("scan -> cmd_vel (control)", &self.control)
    }
}

fn ns(d: Option<Duration>) -> Option<u64> {
    d.map(|d| d.as_nanos() as u64)
}

/// Runs until Ctrl-C or `duration`.
pub fn run(prefix: &str, duration: Option<f64>, every: f64) -> anyhow::Result<()> {
    anyhow::ensure!(
        every > 0.0 && every.is_finite(),
        "--every {every}: must be a positive number of seconds"
    );
    let names = ServiceNames::new(prefix)?;
    let bus = Bus::new(names, "aifnav_latency")?;
    let belief = bus.subscriber::<Belief>(Topic::Belief)?;
    let obs = bus.subscriber::<Observation>(Topic::Observation)?;
    let cmd = bus.subscriber::<CmdVel>(Topic::CmdVel)?;
    let ws = waitset()?;
    let g_b = ws.attach_notification(belief.listener())?;
    let g_o = ws.attach_notification(obs.listener())?;
    let g_c = ws.attach_notification(cmd.listener())?;
    let tick = ws.attach_interval(Duration::from_secs_f64(every))?;
    let start = Instant::now();
    let mut window = HopSamples::default();
    let mut total = HopSamples::default();
    println!("attached to `{prefix}`: waiting for messages (Ctrl-C to stop)");
    let r = ws.wait_and_process(|id| {
        if id.has_event_from(&g_b) {
            let _ = belief.drain(|b| {
                window
                    .inference
                    .extend(ns(b.stamps.observation_to_decision()));
                window.chain.extend(ns(b.stamps.ingest_to_decision()));
            });
        }
        if id.has_event_from(&g_o) {
            let _ = obs.drain(|o| {
                window
                    .perception
                    .extend(ns(o.stamps.ingest_to_observation()))
            });
        }
        if id.has_event_from(&g_c) {
            let _ = cmd.drain(|c| window.control.extend(ns(c.stamps.total())));
        }
        if id.has_event_from(&tick) {
            println!(
                "[{:>7.1} s] last {every:.1} s:",
                start.elapsed().as_secs_f64()
            );
            print!("{}", window.report());
            total.extend(&window);
            window = HopSamples::default();
            if duration.is_some_and(|d| start.elapsed().as_secs_f64() >= d) {
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    });
    total.extend(&window);
    println!("whole session ({:.1} s):", start.elapsed().as_secs_f64());
    print!("{}", total.report());
    r.map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
    Ok(())
}
