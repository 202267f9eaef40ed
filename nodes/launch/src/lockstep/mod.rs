//! The in-process lock-step runtime: the simulator, perception, a planner (inference, or
//! the frontier explorer) and control adapters ([`hosts`]) wired in one thread, on the
//! simulated clock.
//!
//! # Delivery
//! Every published message goes into one first-in first-out queue, once per subscriber
//! ([`hosts::subscribers`]); the runtime delivers the queue's head, queues what that
//! adapter publishes, and repeats. So each adapter sees its inputs in publication order,
//! which is the order its process drains them in lock-step:
//!
//! 1. `start`: the simulator publishes tick 0 (odom, scan, sim_status) and captures.
//! 2. Control holds the scan while it has no goal; perception pairs the panorama with the
//!    scan and odometry of its tick and publishes an observation; inference pairs it with
//!    the odometry of that tick and publishes a belief, then a goal (the frontier
//!    explorer, which has integrated every scan delivered before, a goal, then a belief).
//! 3. Control answers the held scan (and every later one) with a `cmd_vel` carrying its
//!    stamp; the simulator integrates the tick and publishes the next.
//! 4. When the motion ends, control publishes the motion result, then the command of the
//!    same scan; the simulator captures at that tick's pose, then integrates: step 2 again.
//!
//! The outcome does not depend on how the processes' wake-ups interleave (the processes
//! pair by stamp where a later message could overtake), so this one order gives the
//! multi-process trajectory. The run ends when the simulator's [`StopRules`] say so (or
//! `max_sim_time`); what is still queued for the other adapters is then delivered (as
//! their processes would still handle it), nothing more for the simulator.
//!
//! # Clock
//! Time is the simulator's: hop stamps are the simulated time of the current tick
//! ([`hosts::HOP_CLOCK_OFFSET_NS`]); nothing reads the wall clock to decide anything.
//! The wall clock only measures: how long perception took to turn each panorama into an
//! observation and the planner each observation into a decision ([`ComputeRow`]), the
//! nodes' compute without transport, on a trajectory that is the same on every machine,
//! so two builds can be timed on the same work.
//!
//! # Recording
//! With a [`Recorder`], every delivery (adapter, message, simulated time) and the digests
//! of what the adapter published in answer are written, so [`crate::replay`] can check a
//! later run input by input.

pub mod hosts;
pub mod message;
pub mod spec;

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::Instant;

use aifnav_messages::Belief;

use crate::record::{RecordError, Recorder};
pub use hosts::{BuildError, Hosts, PlannerHost, subscribers};
pub use message::{DecodeError, Message, Target};
pub use spec::{RunSpec, SpecError};

/// The checkpoint of the inference model written at the end of a run.
pub const CHECKPOINT_FILE: &str = "model.ckpt";

/// Why an in-process run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The specification is invalid.
    #[error(transparent)]
    Spec(#[from] SpecError),
    /// The adapters could not be built.
    #[error(transparent)]
    Build(#[from] BuildError),
    /// Writing the recording failed.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// No message is in flight but the run has not ended: the protocol stalled.
    #[error("the run stalled after {inputs} inputs at t = {sim_time_s} s: no message in flight")]
    Stalled { inputs: u64, sim_time_s: f64 },
    /// Writing the simulator's files or the checkpoint failed.
    #[error("writing the results: {0}")]
    Output(#[source] std::io::Error),
    /// Writing the inference checkpoint failed.
    #[error("writing the checkpoint: {0}")]
    Checkpoint(#[source] aifnav_inference::adapter::NodeError),
}

/// One decision's compute in a run in process (wall clock, see the module docs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ComputeRow {
    /// The agent step (the belief's).
    pub step: u64,
    /// States after the step.
    pub states: u32,
    /// Perception: the panorama (with its scan and odometry) to the observation, ns.
    pub perception_ns: u64,
    /// The planner: the observation to the belief and goal, ns.
    pub planner_ns: u64,
}

/// The columns of [`COMPUTE_CSV`].
pub const COMPUTE_CSV_HEADER: &str = "step,states,perception_ms,planner_ms";

/// Where a run in process writes its [`ComputeRow`]s.
pub const COMPUTE_CSV: &str = "compute.csv";

/// What a run did, as the supervisor would have seen it on the belief topic.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunReport {
    /// Messages delivered to adapters.
    pub inputs: u64,
    /// Agent steps (the highest belief step).
    pub steps: u64,
    pub states: u32,
    pub observations: u32,
    /// Times the belief's state count went down.
    pub state_count_drops: u32,
    /// Which rule ended the run (`max_steps`, `max_distance`, `coverage`, `max_sim_time`).
    pub stop_reason: String,
    /// The recording, if one was written.
    pub recording: Option<PathBuf>,
    /// The first step the agent believed to be in each state.
    pub first_visits: crate::render::FirstVisits,
    /// Every decision's compute, in step order.
    pub compute: Vec<ComputeRow>,
}

impl RunReport {
    fn on_belief(&mut self, b: &Belief) {
        self.first_visits.on_belief(b);
        self.steps = self.steps.max(b.step);
        if b.state_count < self.states {
            self.state_count_drops += 1;
        }
        self.states = b.state_count;
        self.observations = b.observation_count;
    }
}

/// The runtime: the adapters, the queue of deliveries, the recorder.
pub struct Runtime {
    hosts: Hosts,
    queue: VecDeque<(Target, Message)>,
    recorder: Option<Recorder>,
    report: RunReport,
    /// Perception's time on the last panorama it answered with an observation, ns.
    last_perception_ns: u64,
}

impl Runtime {
    /// A runtime over fresh adapters.
    pub fn new(hosts: Hosts, recorder: Option<Recorder>) -> Self {
        Self {
            hosts,
            queue: VecDeque::new(),
            recorder,
            report: RunReport::default(),
            last_perception_ns: 0,
        }
    }

    pub fn hosts(&self) -> &Hosts {
        &self.hosts
    }

    /// Delivers one message and queues what the adapter publishes.
    fn deliver(&mut self, target: Target, m: &Message) -> Result<(), RecordError> {
        let now = self.hosts.now_ns();
        let started = Instant::now();
        let out = self.hosts.deliver(target, m, now);
        let took = u64::try_from(started.elapsed().as_nanos()).unwrap_or(u64::MAX);
        self.time(target, m, &out, took);
        if let Some(r) = &mut self.recorder {
            r.input(self.report.inputs, target, m, now, &out)?;
        }
        self.report.inputs += 1;
        for o in out {
            if let Message::Belief(b) = &o {
                self.report.on_belief(b);
            }
            for &t in self.hosts.subscribers(&o) {
                self.queue.push_back((t, o.clone()));
            }
        }
        Ok(())
    }

    /// Keeps what a delivery cost when it made an observation or a decision.
    fn time(&mut self, target: Target, m: &Message, out: &[Message], took: u64) {
        match target {
            Target::Perception if out.iter().any(|o| matches!(o, Message::Observation(_))) => {
                self.last_perception_ns = took;
            }
            Target::Inference | Target::Frontier if matches!(m, Message::Observation(_)) => {
                if let Some(b) = out.iter().find_map(|o| match o {
                    Message::Belief(b) => Some(b),
                    _ => None,
                }) {
                    self.report.compute.push(ComputeRow {
                        step: b.step,
                        states: b.state_count,
                        perception_ns: self.last_perception_ns,
                        planner_ns: took,
                    });
                }
            }
            _ => {}
        }
    }

    /// Runs from the start until the simulator's stop rules end the run, then delivers
    /// what is still queued for the other adapters.
    pub fn run(&mut self) -> Result<&'static str, RunError> {
        self.deliver(Target::Sim, &Message::Start)?;
        let reason = loop {
            if let Some(why) = self.hosts.sim.stopped() {
                break why;
            }
            let Some((t, m)) = self.queue.pop_front() else {
                return Err(RunError::Stalled {
                    inputs: self.report.inputs,
                    sim_time_s: self.hosts.sim.core().sim_time(),
                });
            };
            self.deliver(t, &m)?;
        };
        while let Some((t, m)) = self.queue.pop_front() {
            if t != Target::Sim {
                self.deliver(t, &m)?;
            }
        }
        self.report.stop_reason = reason.to_owned();
        Ok(reason)
    }

    /// Ends the run: the simulator's files (trajectory, coverage, `sim_summary.json`) and
    /// inference's checkpoint (the frontier explorer keeps none) into `out`, the recording
    /// closed.
    pub fn finish(mut self, out: &Path, seed: u64) -> Result<RunReport, RunError> {
        let reason = self.report.stop_reason.clone();
        let core = self.hosts.sim.core_mut();
        core.set_stop_reason(&reason);
        core.finish(seed).map_err(RunError::Output)?;
        write_compute_csv(&out.join(COMPUTE_CSV), &self.report.compute)
            .map_err(RunError::Output)?;
        if let Some(node) = self.hosts.planner.inference_mut() {
            let checkpoint = out.join(CHECKPOINT_FILE);
            node.save_checkpoint(&checkpoint)
                .map_err(RunError::Checkpoint)?;
            // The checkpoint holds the whole run: a step journal left by an earlier
            // multi-process run in the same folder does not follow it.
            let _ = std::fs::remove_file(aifnav_inference::adapter::journal_path(&checkpoint));
        }
        if let Some(r) = self.recorder.take() {
            self.report.recording = Some(r.finish(self.report.inputs, &reason)?);
        }
        Ok(self.report)
    }
}

/// Writes `rows` as [`COMPUTE_CSV_HEADER`] columns (milliseconds).
fn write_compute_csv(path: &Path, rows: &[ComputeRow]) -> std::io::Result<()> {
    use std::fmt::Write as _;
    let mut text = String::with_capacity(32 * (rows.len() + 1));
    text.push_str(COMPUTE_CSV_HEADER);
    text.push('\n');
    for r in rows {
        let _ = writeln!(
            text,
            "{},{},{:.4},{:.4}",
            r.step,
            r.states,
            r.perception_ns as f64 * 1e-6,
            r.planner_ns as f64 * 1e-6
        );
    }
    std::fs::write(path, text)
}

/// Runs `spec` in this process, writing the simulator's files, [`COMPUTE_CSV`] and the
/// checkpoint into `out` and, if `record`, the recording ([`crate::record::RECORDING_FILE`]).
pub fn run(spec: &RunSpec, out: &Path, record: bool) -> Result<RunReport, RunError> {
    let cfg = spec.node_config(Some(out))?;
    let hosts = Hosts::new(&cfg, spec.planner)?;
    let recorder = if record {
        Some(Recorder::create(
            &out.join(crate::record::RECORDING_FILE),
            spec,
        )?)
    } else {
        None
    };
    let mut rt = Runtime::new(hosts, recorder);
    rt.run()?;
    rt.finish(out, spec.seed)
}
