//! The process's state without IPC: the [`Simulator`], the control-tick clock, the
//! messages of a tick, panorama captures, command validation and the output files.
//! [`crate::process`] puts it behind iceoryx2; tests can drive it directly.

use aifnav_messages::{
    CmdVel as CmdVelMsg, MessageError, Odom, PanoramaHeader, PixelEncoding, Scan as ScanMsg,
    SimStatus, StampChain,
};

use crate::config::{MIN_TRAJECTORY_HZ, NodeConfig, StopRules};
use crate::core::lidar::Scan;
use crate::core::robot::CmdVel;
use crate::core::sim::Simulator;
use crate::output::{COVERAGE_FILE, OutputFiles, Summary, TRAJECTORY_FILE};
use crate::resume::{self, Identity, ResumePoint, TickState};

/// Longest time between two syncs of the resume point, wall clock.
const SYNC_EVERY: std::time::Duration = std::time::Duration::from_secs(1);

/// The messages of one control tick; all three carry the same [`StampChain`]
/// (`sensor_ns` = simulated time, `ingest_ns` = host time of publishing).
#[derive(Debug, Clone, Copy)]
pub struct TickMessages {
    pub odom: Odom,
    pub scan: ScanMsg,
    pub status: SimStatus,
}

/// Logs the first occurrence of something, then at most once every few seconds of the
/// caller's clock (`now_ns`: simulated time in the adapter, the host clock in the process
/// loop), with the running count.
#[derive(Debug, Default)]
pub struct Throttle {
    count: u64,
    last_ns: Option<u64>,
}

impl Throttle {
    const EVERY_NS: u64 = 5_000_000_000;

    /// Counts one occurrence at `now_ns`; true when it should be logged.
    pub fn hit(&mut self, now_ns: u64) -> bool {
        self.count += 1;
        let due = self
            .last_ns
            .is_none_or(|t| now_ns.saturating_sub(t) >= Self::EVERY_NS);
        if due {
            self.last_ns = Some(now_ns);
        }
        due
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    /// A throttle that has counted `count` occurrences (a resumed run's).
    pub fn with_count(count: u64) -> Self {
        Self {
            count,
            last_ns: None,
        }
    }
}

/// The simulator with its control-tick clock and bookkeeping.
pub struct SimCore {
    sim: Simulator,
    substeps: u32,
    camera_mount_yaw: f64,
    panorama: (u32, u32),
    /// Trajectory row on every physics step (ticks slower than 10 Hz) or every tick.
    trajectory_every_step: bool,
    scan: Scan,
    ticks: u64,
    /// Raw odometry's position error (map frame, metres): at the last tick, largest.
    odom_error: (f64, f64),
    captures: u64,
    rejected_cmd: Throttle,
    last_coverage: Option<(f64, f64)>,
    events_logged: usize,
    out: Option<OutputFiles>,
    io_errors: Throttle,
    world: String,
    robot: String,
    mode: String,
    stop_reason: String,
    /// The first step whose belief said exploration is complete ([`Self::note_belief`]).
    complete_at_step: Option<u64>,
    /// The sequence number of the last motion result captured for.
    last_motion_seq: Option<u64>,
    /// The resume point kept (`--resume`).
    resume: Option<ResumePoint>,
    /// When the resume point was last made durable.
    last_sync: std::time::Instant,
    /// The run was resumed: the state it was resumed from.
    resumed: Option<TickState>,
}

impl SimCore {
    /// The simulator at the configured start, time 0, with the scenario scheduled and the
    /// output files (if any) created, the first trajectory row written.
    ///
    /// With `cfg.resume`, a resume point that exists is continued from instead (see
    /// [`crate::resume`]): the simulator, the counters and the output files as they were
    /// at its newest tick; a damaged one, or one of another run, is refused. Either way a
    /// new snapshot is written, and every tick is journaled from then on
    /// ([`Self::persist_tick`]).
    pub fn new(cfg: &NodeConfig) -> anyhow::Result<Self> {
        use anyhow::Context;
        let mut sim = Simulator::new(cfg.world.clone(), cfg.params.clone(), cfg.seed)
            .with_context(|| format!("world {}", cfg.world.name))?;
        sim.schedule_all(cfg.scenario.iter().cloned());
        let identity = Identity::of(cfg);
        let cells = cfg.world.grid.len();
        let loaded = match &cfg.resume {
            Some(p) => resume::load(p, &identity, cells)?.map(|l| (p, l)),
            None => None,
        };
        let mut restored = None;
        let out = match (&cfg.out_dir, &loaded) {
            (Some(d), None) => Some(
                OutputFiles::create(d)
                    .with_context(|| format!("cannot create output files in {}", d.display()))?,
            ),
            (None, None) => None,
            (dir, Some((path, l))) => {
                let len = |name: &str| {
                    dir.as_ref()
                        .map(|d| std::fs::metadata(d.join(name)).map_or(0, |m| m.len()))
                };
                let (traj, cov) = (len(TRAJECTORY_FILE), len(COVERAGE_FILE));
                let fits = |s: &TickState| {
                    traj.is_none_or(|t| s.trajectory.bytes <= t)
                        && cov.is_none_or(|c| s.coverage.bytes <= c)
                };
                let (state, seen, left) = l.newest(fits).ok_or_else(|| {
                    resume::ResumeError::Outputs {
                        path: path.to_path_buf(),
                        reason: format!(
                            "its snapshot needs {} bytes of {TRAJECTORY_FILE} and {} of {COVERAGE_FILE}, the files have {traj:?} and {cov:?} (not this run's files)",
                            l.snapshot.0.trajectory.bytes, l.snapshot.0.coverage.bytes
                        ),
                    }
                })?;
                if let Some(d) = &l.dropped {
                    tracing::warn!("resume journal: a torn or corrupt end dropped: {d}");
                }
                if l.stale_journal {
                    tracing::warn!(
                        "resume journal of an older snapshot ignored (a crash inside a compaction)"
                    );
                }
                if left > 0 {
                    tracing::warn!(
                        records = left,
                        "resume journal: the newest records' output rows are missing (lost with a power cut?): resuming before them"
                    );
                }
                sim.restore(&state.sim, &seen)
                    .with_context(|| format!("resume point {}: refused", path.display()))?;
                let out = match dir {
                    Some(d) => Some(
                        OutputFiles::resume(d, state.trajectory, state.coverage).with_context(
                            || format!("resume point {}: the output files", path.display()),
                        )?,
                    ),
                    None => None,
                };
                restored = Some((l.epoch, state));
                out
            }
        };
        let mut core = Self {
            sim,
            substeps: cfg.substeps.max(1),
            camera_mount_yaw: cfg.camera_mount_yaw,
            panorama: cfg.panorama_size(),
            trajectory_every_step: cfg.control_rate_hz() < MIN_TRAJECTORY_HZ,
            scan: Scan::default(),
            ticks: 0,
            odom_error: (0.0, 0.0),
            captures: 0,
            rejected_cmd: Throttle::default(),
            last_coverage: None,
            events_logged: 0,
            out,
            io_errors: Throttle::default(),
            world: cfg.world.name.clone(),
            robot: cfg.profile.name.clone(),
            mode: cfg.mode.as_str().to_owned(),
            stop_reason: String::new(),
            complete_at_step: None,
            last_motion_seq: None,
            resume: None,
            last_sync: std::time::Instant::now(),
            resumed: None,
        };
        let epoch = match restored {
            Some((epoch, s)) => {
                core.ticks = s.ticks;
                core.captures = s.captures;
                core.odom_error = s.odom_error;
                core.rejected_cmd = Throttle::with_count(s.rejected_cmd);
                core.last_coverage = s.last_coverage;
                core.complete_at_step = s.complete_at_step;
                core.last_motion_seq = s.last_motion_seq;
                // Fired before the resume point: logged by the process that fired them.
                core.events_logged = core.sim.event_log().len();
                let gt = core.sim.ground_truth();
                tracing::info!(
                    tick = s.ticks,
                    sim_time = core.sim.time(),
                    distance = core.sim.distance_travelled(),
                    covered_m2 = core.sim.coverage().seen_m2,
                    pose = %format!("{:.3},{:.3},{:.3}", gt.x, gt.y, gt.yaw),
                    "resumed the world from its resume point"
                );
                core.resumed = Some(s);
                epoch
            }
            None => {
                core.record_trajectory();
                0
            }
        };
        if let Some(path) = &cfg.resume {
            core.sim.track_new_coverage(true);
            if let Some(out) = &mut core.out {
                out.sync()?;
            }
            let state = core.tick_state();
            let seen = core.sim.coverage_tracker().seen_cells();
            core.resume = Some(ResumePoint::start(
                path,
                identity,
                cells,
                epoch,
                &state,
                &seen,
                cfg.resume_policy,
            )?);
        }
        Ok(core)
    }

    /// The state a resume point keeps now (see [`TickState`]).
    fn tick_state(&self) -> TickState {
        let (trajectory, coverage) = self
            .out
            .as_ref()
            .map(OutputFiles::positions)
            .unwrap_or_default();
        TickState {
            ticks: self.ticks,
            sim: self.sim.state(),
            captures: self.captures,
            odom_error: self.odom_error,
            rejected_cmd: self.rejected_cmd.count(),
            last_coverage: self.last_coverage,
            complete_at_step: self.complete_at_step,
            last_motion_seq: self.last_motion_seq,
            trajectory,
            coverage,
        }
    }

    /// With a resume point: journals the tick just integrated (call after
    /// [`Self::integrate`], before publishing the tick): the output files are flushed to
    /// the OS, the record appended, and every second made durable; now and then a new
    /// snapshot ([`resume::CompactPolicy`]). An error means the tick must not be
    /// published (a restart would not find it).
    pub fn persist_tick(&mut self) -> anyhow::Result<()> {
        if self.resume.is_none() {
            return Ok(());
        }
        if let Some(out) = &mut self.out {
            out.flush()?;
        }
        let state = self.tick_state();
        let new = self.sim.take_new_coverage();
        let Some(rp) = self.resume.as_mut() else {
            return Ok(());
        };
        rp.append(&state, &new)?;
        if rp.due(self.ticks) {
            if let Some(out) = &mut self.out {
                out.sync()?;
            }
            let seen = self.sim.coverage_tracker().seen_cells();
            if let Some(rp) = self.resume.as_mut() {
                rp.compact(&state, &seen)?;
            }
            self.last_sync = std::time::Instant::now();
        } else if self.last_sync.elapsed() >= SYNC_EVERY {
            self.make_durable()?;
        }
        Ok(())
    }

    /// With a resume point: makes the output files and every journaled tick durable
    /// (call before a capture: what the agent learns from it is never ahead of the
    /// world after a power cut).
    pub fn make_durable(&mut self) -> anyhow::Result<()> {
        let Some(rp) = self.resume.as_mut() else {
            return Ok(());
        };
        if let Some(out) = &mut self.out {
            out.sync()?;
        }
        rp.sync()?;
        self.last_sync = std::time::Instant::now();
        Ok(())
    }

    /// The state the run was resumed from, if it was.
    pub fn resumed(&self) -> Option<&TickState> {
        self.resumed.as_ref()
    }

    /// Notes the sequence number of the motion result captured for (kept by the resume
    /// point).
    pub fn set_last_motion_seq(&mut self, seq: Option<u64>) {
        self.last_motion_seq = seq;
    }

    /// The resume point kept, if any.
    pub fn resume_point(&self) -> Option<&ResumePoint> {
        self.resume.as_ref()
    }

    pub fn simulator(&self) -> &Simulator {
        &self.sim
    }

    /// Simulated time of the current tick, ns: the stamp of its messages.
    pub fn stamp_ns(&self) -> u64 {
        self.sim.time_ns()
    }

    /// Simulated time, seconds.
    pub fn sim_time(&self) -> f64 {
        self.sim.time()
    }

    /// Control ticks integrated so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    pub fn captures(&self) -> u64 {
        self.captures
    }

    /// Commands rejected by validation.
    pub fn rejected_commands(&self) -> u64 {
        self.rejected_cmd.count()
    }

    /// Bytes of one panorama.
    pub fn panorama_len(&self) -> usize {
        self.sim.panorama_len()
    }

    /// Whether `max` simulated seconds have passed.
    pub fn reached(&self, max: Option<f64>) -> bool {
        max.is_some_and(|m| self.sim.time() + 0.25 * self.sim.dt() >= m)
    }

    /// Reads the sensors at the current tick (the lidar scan also updates the coverage)
    /// and returns the tick's messages, ingested at host time `now_ns`; writes a coverage
    /// row if distance or coverage changed.
    pub fn sense(&mut self, now_ns: u64) -> Result<TickMessages, MessageError> {
        let stamps = StampChain::ingest(self.sim.time_ns(), now_ns);
        self.sim.scan_into(&mut self.scan);
        // The library turns the beams by the mount yaw (its angle_min); the message is in
        // the sensor frame, beam 0 along the sensor's forward axis.
        let scan = ScanMsg::from_ranges(
            stamps,
            0.0,
            self.scan.angle_increment,
            self.scan.range_min,
            self.scan.range_max,
            &self.scan.ranges,
        )?;
        let o = self.sim.odometry();
        let odom = Odom::new(stamps, o.pose.x, o.pose.y, o.pose.yaw, o.linear, o.angular);
        let gt = self.sim.ground_truth();
        let cov = self.sim.coverage();
        let distance = self.sim.distance_travelled();
        let status = SimStatus {
            stamps,
            x: gt.x,
            y: gt.y,
            yaw: gt.yaw,
            distance,
            covered_m2: cov.seen_m2,
            reachable_m2: cov.reachable_m2,
            sim_time: self.sim.time(),
            collisions: u32::try_from(self.sim.collisions()).unwrap_or(u32::MAX),
            captures: u32::try_from(self.captures).unwrap_or(u32::MAX),
            origin_x: self.sim.odom_origin().x,
            origin_y: self.sim.odom_origin().y,
            origin_yaw: self.sim.odom_origin().yaw,
        };
        if self.last_coverage != Some((distance, cov.seen_m2)) {
            self.last_coverage = Some((distance, cov.seen_m2));
            if let Some(out) = &mut self.out {
                let r = out.coverage(distance, cov.seen_m2);
                self.io_result(r);
            }
        }
        Ok(TickMessages { odom, scan, status })
    }

    /// Validates a command: a bad one (NaN, infinite) is counted, logged now and then,
    /// and replaced by a stop.
    pub fn accept_command(&mut self, c: &CmdVelMsg) -> CmdVel {
        match c.validate() {
            Ok(()) => CmdVel::new(c.linear, c.angular),
            Err(e) => {
                if self.rejected_cmd.hit(self.sim.time_ns()) {
                    tracing::warn!(
                        rejected = self.rejected_cmd.count(),
                        "rejected cmd_vel ({e}); treated as stop"
                    );
                }
                CmdVel::STOP
            }
        }
    }

    /// Integrates one control tick with `cmd` held (the configured physics steps).
    pub fn integrate(&mut self, cmd: CmdVel) {
        for i in 0..self.substeps {
            self.sim.step_once(cmd);
            if self.trajectory_every_step || i + 1 == self.substeps {
                self.record_trajectory();
            }
        }
        self.ticks += 1;
        let odom = self.sim.odom_origin().compose(&self.sim.odometry().pose);
        let truth = self.sim.ground_truth();
        let e = (odom.x - truth.x).hypot(odom.y - truth.y);
        self.odom_error = (e, self.odom_error.1.max(e));
        self.log_events();
        if let Some(out) = &mut self.out {
            let r = out.maybe_flush();
            self.io_result(r);
        }
    }

    /// The header of a panorama captured at the current tick, ingested at host time
    /// `now_ns`: heading = odometry yaw + camera mount yaw.
    pub fn panorama_header(&self, now_ns: u64) -> Result<PanoramaHeader, MessageError> {
        let heading = self.sim.odometry().pose.yaw + self.camera_mount_yaw;
        PanoramaHeader::new(
            StampChain::ingest(self.sim.time_ns(), now_ns),
            heading,
            self.panorama.0,
            self.panorama.1,
            PixelEncoding::Rgb8,
        )
    }

    /// Renders the panorama at the current true pose into `buf`
    /// ([`SimCore::panorama_len`] bytes, e.g. a loaned shared-memory slice).
    pub fn render_panorama<O: aifnav_messages::ByteSink + ?Sized>(
        &self,
        buf: &mut O,
    ) -> Result<(), crate::SimError> {
        self.sim
            .panorama_into_slice(self.camera_mount_yaw, buf)
            .map(|_| ())
    }

    /// The rule that ends the run after this tick's sensing, if any: `max_distance` or
    /// `coverage`.
    pub fn stop_after_tick(&self, rules: &StopRules) -> Option<&'static str> {
        let cov = self.sim.coverage();
        if rules
            .max_distance
            .is_some_and(|d| self.sim.distance_travelled() >= d)
        {
            Some("max_distance")
        } else if rules
            .stop_coverage
            .is_some_and(|c| cov.reachable_m2 > 0.0 && cov.fraction() >= c)
        {
            Some("coverage")
        } else {
            None
        }
    }

    /// `max_steps` if the motion of goal `seq` ends the run, or `complete` if the agent
    /// declared exploration complete at a step up to `seq` (with `on_complete`).
    pub fn stop_at_step(&self, rules: &StopRules, seq: u64) -> Option<&'static str> {
        if rules.max_steps.is_some_and(|n| seq >= n) {
            Some("max_steps")
        } else if rules.on_complete && self.complete_at_step.is_some_and(|k| k <= seq) {
            Some("complete")
        } else {
            None
        }
    }

    /// Reads the planner's belief: remembers the first step whose belief says exploration
    /// is complete (the agent's verdict while exploring, not lost; or the frontier
    /// explorer's mode `Complete`).
    pub fn note_belief(&mut self, b: &aifnav_messages::Belief) {
        let complete = match b.mode() {
            Ok(aifnav_messages::Mode::Explore) => b.exploration_complete(),
            Ok(aifnav_messages::Mode::Complete) => true,
            _ => false,
        };
        if self.complete_at_step.is_none() && complete {
            self.complete_at_step = Some(b.step);
        }
    }

    /// Records why the run ended (written into `sim_summary.json`).
    pub fn set_stop_reason(&mut self, reason: &str) {
        reason.clone_into(&mut self.stop_reason);
    }

    /// Counts a published capture.
    pub fn count_capture(&mut self) {
        self.captures += 1;
    }

    /// The run's totals.
    pub fn summary(&self, seed: u64) -> Summary {
        let cov = self.sim.coverage();
        let start = self.sim.world().start;
        let origin = self.sim.odom_origin();
        Summary {
            sim_time_s: self.sim.time(),
            distance_m: self.sim.distance_travelled(),
            covered_m2: cov.seen_m2,
            reachable_m2: cov.reachable_m2,
            coverage: cov.fraction(),
            collisions: self.sim.collisions(),
            captures: self.captures,
            world: self.world.clone(),
            robot: self.robot.clone(),
            start: [start.x, start.y, start.yaw],
            odom_origin: [origin.x, origin.y, origin.yaw],
            ticks: self.ticks,
            mode: self.mode.clone(),
            seed,
            rejected_cmd_vel: self.rejected_cmd.count(),
            stop_reason: self.stop_reason.clone(),
            odometry_error_end_m: self.odom_error.0,
            odometry_error_max_m: self.odom_error.1,
            events: self
                .sim
                .event_log()
                .iter()
                .map(|r| crate::output::FiredEvent {
                    time: r.time,
                    step: r.step,
                    event: r.event.clone(),
                    error: r.result.as_ref().err().map(ToString::to_string),
                })
                .collect(),
        }
    }

    /// Flushes the CSV files and writes `sim_summary.json` (if `--out` was given).
    pub fn finish(&mut self, seed: u64) -> std::io::Result<()> {
        let summary = self.summary(seed);
        if let Some(out) = &mut self.out {
            out.flush()?;
            out.write_summary(&summary)?;
            let (t, c) = out.rows();
            tracing::info!(
                dir = %out.dir().display(),
                trajectory_rows = t,
                coverage_rows = c,
                "output files written"
            );
        }
        Ok(())
    }

    fn record_trajectory(&mut self) {
        if let Some(out) = &mut self.out {
            let r = out.trajectory(self.sim.time(), &self.sim.ground_truth());
            self.io_result(r);
        }
    }

    fn io_result(&mut self, r: std::io::Result<()>) {
        if let Err(e) = r
            && self.io_errors.hit(self.sim.time_ns())
        {
            tracing::error!(errors = self.io_errors.count(), "writing output files: {e}");
        }
    }

    fn log_events(&mut self) {
        let log = self.sim.event_log();
        for rec in &log[self.events_logged.min(log.len())..] {
            match &rec.result {
                Ok(()) => {
                    tracing::info!(t = rec.time, event = ?rec.event, "scenario event applied")
                }
                Err(e) => {
                    tracing::warn!(t = rec.time, event = ?rec.event, "scenario event rejected: {e}")
                }
            }
        }
        self.events_logged = log.len();
    }
}

#[cfg(test)]
mod throttle_tests {
    use super::Throttle;

    #[test]
    fn a_throttle_logs_the_first_hit_then_once_per_five_seconds_of_its_clock() {
        let mut t = Throttle::default();
        assert!(t.hit(1_000));
        assert!(!t.hit(1_000 + 4_999_999_999));
        assert!(t.hit(1_000 + 5_000_000_000));
        // A clock that went back (a restarted source) does not log at once.
        assert!(!t.hit(0));
        assert_eq!(t.count(), 4);
    }
}
