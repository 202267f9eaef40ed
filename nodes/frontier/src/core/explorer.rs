//! The frontier explorer: the grid, the frontiers of each step, the choice of the frontier
//! to drive to, and the next waypoint on the path there.
//!
//! # One step
//!
//! [`Explorer::step`] re-plans from the newest grid at the robot's odometry pose:
//!
//! 1. A failed motion (blocked, aborted) sets the committed goal aside.
//! 2. The cost field from the robot ([`CostField`]) and the frontiers of the grid with
//!    their goal points; each frontier is *too small* (shorter than
//!    `min_frontier_length`), *unreachable* (no goal point has a path), *set aside*
//!    (its goal point lies within `set_aside_radius` of a set-aside goal) or a
//!    *candidate*. A frontier's cost is its goal's path cost (metres, weighted for
//!    clearance) minus `gain_weight` × its length.
//! 3. A candidate whose goal point is where the robot already stands (within
//!    `goal_tolerance`) is one the robot cannot reveal from there: it is set aside.
//! 4. **Commitment**: the committed frontier (the candidate with a cell within
//!    `match_radius` of the committed goal point) is kept unless another candidate is
//!    cheaper by `max(hysteresis_abs, hysteresis_rel × its cost)`; when it vanished, the
//!    cheapest candidate is committed. A frontier left for a cheaper one is not switched
//!    back to for being cheaper while the new commitment lasts (only once it ends). So
//!    the robot does not oscillate between two frontiers.
//! 5. When there is no candidate, the cheapest frontier shadowed by a goal set aside fewer
//!    than `max_attempts` times is retried at once (its backoff waived): exploration is
//!    never declared over while a reachable frontier might still be explored.
//! 6. The waypoint is the farthest cell of the path within `waypoint_spacing` of the robot
//!    (straight-line) reachable in line of sight over passable cells, so the straight
//!    drive of the local planner stays on the planned corridor.
//! 7. With no candidate and nothing to retry, the step is [`Decision::Complete`]; the
//!    report counts the frontiers that remain and why none is worth a visit.
//!
//! # Set-aside goals
//!
//! A goal is set aside when the motion towards it was blocked or aborted, or when the robot
//! stood at it and its frontier remained. It is retried after `backoff_steps · 2^(n−1)`
//! steps (n: its failures) once at least `retry_change_cells` cells around it have become
//! known since (the map changed there), or at once when nothing else is left, until it
//! failed `max_attempts` times.

use super::frontier::{Frontier, assign_goal, disc_offsets, find_frontiers};
use super::grid::{Grid, Pose, ScanError, ScanView};
use super::params::{FrontierParams, ParamsError, RobotGeometry};
use super::planner::CostField;

/// How the motion towards the previous waypoint ended, as control reported it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MotionReport {
    /// The waypoint was reached.
    Reached,
    /// The robot was stopped on the way.
    Blocked,
    /// The motion was cancelled or timed out.
    Aborted,
}

/// Why a goal was set aside.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SetAsideReason {
    /// Control reported the robot blocked on the way.
    Blocked,
    /// Control aborted the motion (timeout).
    Aborted,
    /// The robot stood at the goal and the frontier remained.
    NoProgress,
}

/// Why the committed frontier changed this step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SwitchReason {
    /// Nothing was committed before.
    First,
    /// The committed frontier is gone (explored).
    Vanished,
    /// Another frontier became clearly cheaper.
    Better,
    /// The committed goal was set aside.
    SetAside,
    /// Only set-aside frontiers were left: one is retried.
    Retry,
}

/// The next motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Move {
    /// The waypoint, odometry frame, metres.
    pub waypoint: (f64, f64),
    /// Direction of travel from the robot to the waypoint, radians.
    pub yaw: f64,
    /// The goal point of the committed frontier, odometry frame, metres.
    pub target: (f64, f64),
    /// Identifies the commitment (increases with each new committed frontier).
    pub target_id: u32,
    /// Length of the planned path to the target, metres.
    pub path_length: f64,
    /// Cost of the committed frontier (see the module docs), metres.
    pub cost: f64,
    /// Whether the waypoint is the target itself.
    pub final_leg: bool,
}

/// Why the explorer holds still without being done.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WaitReason {
    /// No scan has been integrated yet.
    NoMap,
    /// The robot is outside the mapped area.
    OutsideMap,
}

/// What the robot should do next.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decision {
    /// Drive to the waypoint.
    Move(Move),
    /// Hold position until the map says more.
    Wait(WaitReason),
    /// No reachable frontier is worth a visit: exploration is complete.
    Complete,
}

/// The frontiers of a step, by class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FrontierCounts {
    /// All frontiers.
    pub total: u32,
    /// Candidates: long enough, reachable, not set aside.
    pub reachable: u32,
    /// Shorter than `min_frontier_length`.
    pub too_small: u32,
    /// Long enough but without a path to a goal point.
    pub unreachable: u32,
    /// Shadowed by a set-aside goal (backing off, or failed `max_attempts` times).
    pub set_aside: u32,
}

/// The result of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// Step number, from 1.
    pub step: u64,
    pub decision: Decision,
    /// The frontiers after the decision (set-aside goals of this step included).
    pub counts: FrontierCounts,
    /// Set when the committed frontier changed.
    pub switch: Option<SwitchReason>,
    /// Known free area of the grid, m².
    pub free_area: f64,
}

/// A step the explorer refuses (nothing changes).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    /// The pose is not finite.
    #[error("step: {0}")]
    Pose(#[from] ScanError),
}

/// An explorer that cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NewExplorerError {
    /// A parameter or the robot geometry is invalid.
    #[error(transparent)]
    Params(#[from] ParamsError),
    /// `goal_radius` does not exceed the inflation radius: no goal point could be found
    /// next to a wall.
    #[error(
        "frontier.goal_radius = {goal_radius}: must exceed the inflation radius {inflation} (base.radius + control.safety_distance + frontier.inflation_margin)"
    )]
    GoalRadius { goal_radius: f64, inflation: f64 },
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct SetAside {
    at: (f64, f64),
    reason: SetAsideReason,
    attempts: u32,
    until_step: u64,
    known_then: u32,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Commit {
    id: u32,
    goal: (f64, f64),
    /// Failures of this goal before (when it is a retry).
    attempts: u32,
}

/// Counters over the explorer's life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ExplorerStats {
    pub steps: u64,
    pub scans: u64,
    pub set_aside: u64,
    pub switches_better: u64,
    pub retries: u64,
}

/// The frontier explorer's state.
#[derive(Debug, Clone)]
pub struct Explorer {
    params: FrontierParams,
    robot: RobotGeometry,
    grid: Grid,
    offsets: Vec<(i64, i64)>,
    commit: Option<Commit>,
    /// The goal left by the last switch to a cheaper frontier: not switched back to while
    /// the frontier that replaced it lasts.
    abandoned: Option<(f64, f64)>,
    next_id: u32,
    set_aside: Vec<SetAside>,
    stats: ExplorerStats,
}

struct Classified {
    frontiers: Vec<Frontier>,
    /// Per frontier: `Some(cost)` when a candidate.
    cost: Vec<Option<f64>>,
    /// Per frontier: index of the set-aside entry shadowing it.
    shadow: Vec<Option<usize>>,
    counts: FrontierCounts,
}

impl Explorer {
    /// A fresh explorer with an empty grid.
    pub fn new(params: FrontierParams, robot: RobotGeometry) -> Result<Self, NewExplorerError> {
        params.validate()?;
        robot.validate()?;
        let inflation = robot.inflation_radius(&params);
        if params.goal_radius <= inflation {
            return Err(NewExplorerError::GoalRadius {
                goal_radius: params.goal_radius,
                inflation,
            });
        }
        Ok(Self {
            offsets: disc_offsets(params.goal_radius / params.resolution),
            grid: Grid::new(&params),
            params,
            robot,
            commit: None,
            abandoned: None,
            next_id: 0,
            set_aside: Vec::new(),
            stats: ExplorerStats::default(),
        })
    }

    pub fn grid(&self) -> &Grid {
        &self.grid
    }
    pub fn params(&self) -> &FrontierParams {
        &self.params
    }
    pub fn robot(&self) -> &RobotGeometry {
        &self.robot
    }
    pub fn stats(&self) -> ExplorerStats {
        self.stats
    }

    /// Integrates a scan taken at robot pose `pose` (odometry frame) and clears the
    /// robot's footprint there. On error nothing changes.
    pub fn integrate_scan(&mut self, scan: &ScanView<'_>, pose: Pose) -> Result<usize, ScanError> {
        let used = self.grid.integrate(scan, pose, &self.robot)?;
        self.grid.clear_disc(pose.x, pose.y, self.robot.radius)?;
        self.stats.scans += 1;
        Ok(used)
    }

    fn set_aside_goal(&mut self, at: (f64, f64), reason: SetAsideReason, attempts_before: u32) {
        let attempts = attempts_before + 1;
        let backoff = u64::from(self.params.backoff_steps) << (attempts - 1).min(16);
        self.set_aside.push(SetAside {
            at,
            reason,
            attempts,
            until_step: self.stats.steps + backoff,
            known_then: self
                .grid
                .known_around(at.0, at.1, 2.0 * self.params.goal_radius),
        });
        self.stats.set_aside += 1;
    }

    /// Whether entry `e` still shadows its frontiers (not yet due for a retry).
    fn shadows(&self, e: &SetAside) -> bool {
        if e.attempts >= self.params.max_attempts || self.stats.steps < e.until_step {
            return true;
        }
        let now = self
            .grid
            .known_around(e.at.0, e.at.1, 2.0 * self.params.goal_radius);
        now.saturating_sub(e.known_then) < self.params.retry_change_cells
    }

    fn point(&self, i: usize) -> (f64, f64) {
        let (ix, iy) = self.grid.coords(i);
        self.grid.center(ix, iy)
    }

    fn classify(&self, field: &CostField) -> Classified {
        let mut frontiers = find_frontiers(&self.grid);
        let mut counts = FrontierCounts {
            total: frontiers.len() as u32,
            ..FrontierCounts::default()
        };
        let mut cost = vec![None; frontiers.len()];
        let mut shadow = vec![None; frontiers.len()];
        let shadowing: Vec<bool> = self.set_aside.iter().map(|e| self.shadows(e)).collect();
        for (k, f) in frontiers.iter_mut().enumerate() {
            if f.length < self.params.min_frontier_length {
                counts.too_small += 1;
                continue;
            }
            assign_goal(&self.grid, field, &self.offsets, f);
            let Some((g, c)) = f.goal else {
                counts.unreachable += 1;
                continue;
            };
            let p = self.point(g);
            let near = self
                .set_aside
                .iter()
                .enumerate()
                .filter(|(_, e)| dist(e.at, p) <= self.params.set_aside_radius)
                .min_by(|a, b| dist(a.1.at, p).total_cmp(&dist(b.1.at, p)))
                .map(|(j, _)| j);
            shadow[k] = near;
            if near.is_some_and(|j| shadowing[j]) {
                counts.set_aside += 1;
                continue;
            }
            cost[k] = Some(c - self.params.gain_weight * f.length);
            counts.reachable += 1;
        }
        Classified {
            frontiers,
            cost,
            shadow,
            counts,
        }
    }

    /// One decision at robot pose `pose` (odometry frame), after `motion` (the outcome of
    /// the previous motion, if one was reported since the last step).
    pub fn step(
        &mut self,
        pose: Pose,
        motion: Option<MotionReport>,
    ) -> Result<StepReport, StepError> {
        pose.validate()?;
        self.stats.steps += 1;
        let step = self.stats.steps;
        let mut switch = self.note_motion(motion);
        let free_area = self.grid.counts().0 as f64 * self.params.resolution.powi(2);
        let report = |decision, counts, switch| StepReport {
            step,
            decision,
            counts,
            switch,
            free_area,
        };
        if self.grid.is_empty() {
            return Ok(report(
                Decision::Wait(WaitReason::NoMap),
                FrontierCounts::default(),
                switch,
            ));
        }
        let Some(mut field) = CostField::new(&self.grid, &self.params, &self.robot, pose.x, pose.y)
        else {
            return Ok(report(
                Decision::Wait(WaitReason::OutsideMap),
                FrontierCounts::default(),
                switch,
            ));
        };
        let here = (pose.x, pose.y);
        let there = self.params.goal_tolerance.max(2.0 * self.params.resolution);
        let mut escaping = false;
        // Each pass either decides or sets one more goal aside; the list is finite.
        loop {
            let cl = self.classify(&field);
            let goal_of = |k: usize| cl.frontiers[k].goal.map(|(g, _)| g);
            let (chosen, attempts, reason) = self.choose_frontier(&cl, switch);
            // Candidates and retried frontiers always have a goal point.
            let Some((k, goal)) = chosen.and_then(|k| Some((k, goal_of(k)?))) else {
                // Frontiers left but none reachable: the robot may stand on an island of
                // traversable cells (the way it came mapped narrower since). Plan once more
                // with an escape zone over the free cells around it before calling the
                // exploration complete.
                if !escaping
                    && cl.counts.unreachable > 0
                    && let Some(f) =
                        CostField::escaping(&self.grid, &self.params, &self.robot, pose.x, pose.y)
                {
                    field = f;
                    escaping = true;
                    continue;
                }
                self.commit = None;
                return Ok(report(Decision::Complete, cl.counts, switch));
            };
            let target = self.point(goal);
            if dist(target, here) <= there {
                // Standing at the goal and the frontier is still there: it cannot be
                // revealed from here.
                self.set_aside_goal(target, SetAsideReason::NoProgress, attempts);
                self.commit = None;
                switch = Some(SwitchReason::SetAside);
                continue;
            }
            let id = self.commit_to(reason, target, attempts);
            if reason.is_some() {
                switch = reason;
            }
            let path = field
                .path(goal)
                .expect("a goal with a finite cost has a path");
            let mut counts = cl.counts;
            if reason == Some(SwitchReason::Retry) {
                counts.set_aside = counts.set_aside.saturating_sub(1);
                counts.reachable += 1;
            }
            let mv = self.waypoint(
                &field,
                &path,
                here,
                target,
                id,
                cl.cost[k].or(cl.frontiers[k].goal.map(|g| g.1)),
            );
            return Ok(report(Decision::Move(mv), counts, switch));
        }
    }

    /// The frontier to go for, and whether it continues the commitment: chosen
    /// frontier, attempts, reason (`None`: the commitment goes on). `switch` is the
    /// step's reason so far.
    fn choose_frontier(
        &mut self,
        cl: &Classified,
        switch: Option<SwitchReason>,
    ) -> (Option<usize>, u32, Option<SwitchReason>) {
        let best = cl
            .cost
            .iter()
            .enumerate()
            .filter_map(|(k, c)| c.map(|c| (k, c)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let committed = self.committed_frontier(cl);
        match (committed, best) {
            (Some((k, c)), Some(_)) => self.keep_or_switch(cl, k, c),
            (None, Some((b, _))) => {
                self.abandoned = None;
                let r = if self.commit.is_some() {
                    SwitchReason::Vanished
                } else {
                    switch.unwrap_or(SwitchReason::First)
                };
                (Some(b), 0, Some(r))
            }
            // No candidate: retry the cheapest frontier whose goal may be retried.
            _ => self.retry_set_aside(cl),
        }
    }

    /// Commits to the goal point `target` (the same id when the commitment goes on, a
    /// new one on a switch); returns the id.
    fn commit_to(
        &mut self,
        reason: Option<SwitchReason>,
        target: (f64, f64),
        attempts: u32,
    ) -> u32 {
        let id = match (reason, self.commit) {
            (None, Some(c)) => c.id,
            _ => {
                self.next_id += 1;
                self.next_id
            }
        };
        self.commit = Some(Commit {
            id,
            goal: target,
            attempts,
        });
        id
    }

    /// A blocked or aborted motion sets the committed goal aside (and ends the
    /// commitment): the step's switch reason then.
    fn note_motion(&mut self, motion: Option<MotionReport>) -> Option<SwitchReason> {
        if let (Some(MotionReport::Blocked | MotionReport::Aborted), Some(c)) =
            (motion, self.commit)
        {
            let reason = if motion == Some(MotionReport::Blocked) {
                SetAsideReason::Blocked
            } else {
                SetAsideReason::Aborted
            };
            self.set_aside_goal(c.goal, reason, c.attempts);
            self.commit = None;
            return Some(SwitchReason::SetAside);
        }
        None
    }

    /// The candidate frontier that continues the commitment: the nearest within
    /// `match_radius` of the committed goal, with the commitment.
    fn committed_frontier(&self, cl: &Classified) -> Option<(usize, Commit)> {
        self.commit.and_then(|c| {
            cl.frontiers
                .iter()
                .enumerate()
                .filter(|(k, _)| cl.cost[*k].is_some())
                .map(|(k, f)| {
                    let d = f
                        .cells
                        .iter()
                        .map(|&i| dist(self.point(i), c.goal))
                        .fold(f64::INFINITY, f64::min);
                    (k, d)
                })
                .filter(|&(_, d)| d <= self.params.match_radius)
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(k, _)| (k, c))
        })
    }

    /// Keeps the committed frontier `k`, unless another candidate (not the one just
    /// abandoned) is cheaper by the hysteresis margin: chosen frontier, attempts, reason.
    fn keep_or_switch(
        &mut self,
        cl: &Classified,
        k: usize,
        c: Commit,
    ) -> (Option<usize>, u32, Option<SwitchReason>) {
        let kc = cl.cost[k].unwrap_or(f64::INFINITY);
        let margin = self
            .params
            .hysteresis_abs
            .max(self.params.hysteresis_rel * kc);
        // The cheapest other candidate, except the one just abandoned.
        let back = |f: &Frontier| {
            self.abandoned.is_some_and(|a| {
                f.cells
                    .iter()
                    .any(|&i| dist(self.point(i), a) <= self.params.match_radius)
            })
        };
        let other = cl
            .cost
            .iter()
            .enumerate()
            .filter_map(|(j, cj)| cj.map(|cj| (j, cj)))
            .filter(|&(j, _)| j != k && !back(&cl.frontiers[j]))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match other {
            Some((b, bc)) if bc < kc - margin => {
                self.stats.switches_better += 1;
                self.abandoned = Some(c.goal);
                (Some(b), 0, Some(SwitchReason::Better))
            }
            _ => (Some(k), c.attempts, None),
        }
    }

    /// No candidate: retries the cheapest frontier whose set-aside goal may be retried
    /// (taking it off the set-aside list): chosen frontier, attempts, reason.
    fn retry_set_aside(&mut self, cl: &Classified) -> (Option<usize>, u32, Option<SwitchReason>) {
        let retry = cl
            .frontiers
            .iter()
            .enumerate()
            .filter_map(|(k, f)| {
                let j = cl.shadow[k]?;
                let e = self.set_aside[j];
                (e.attempts < self.params.max_attempts).then_some((k, j, f.goal?.1))
            })
            .min_by(|a, b| a.2.total_cmp(&b.2));
        match retry {
            Some((k, j, _)) => {
                let e = self.set_aside.remove(j);
                self.stats.retries += 1;
                (Some(k), e.attempts, Some(SwitchReason::Retry))
            }
            None => (None, 0, None),
        }
    }

    fn waypoint(
        &self,
        field: &CostField,
        path: &[usize],
        here: (f64, f64),
        target: (f64, f64),
        id: u32,
        cost: Option<f64>,
    ) -> Move {
        // A robot too close to a wall stands on a cell the inflated grid does not let it
        // pass through: line of sight from there fails at once, and the waypoint would be
        // where it stands. Sight lines start at the first passable cell of the path (the
        // end of the escape from the wall), which is then the nearest possible waypoint.
        let start = path
            .iter()
            .position(|&c| field.line_of_sight(c, c))
            .unwrap_or(0);
        let mut best = start;
        for (k, &c) in path.iter().enumerate().skip(start + 1) {
            if dist(self.point(c), here) > self.params.waypoint_spacing {
                break;
            }
            if !field.line_of_sight(path[start], c) {
                break;
            }
            best = k;
        }
        // Control calls a goal within its own tolerance (0.1 m on the shipped robots)
        // reached where the robot stands: a waypoint that close would be sent again and
        // again and the robot would not move. Then the waypoint is the first cell of the
        // path beyond `MIN_LEG`: a short chord of the planned corridor.
        const MIN_LEG: f64 = 0.25;
        if dist(self.point(path[best]), here) < MIN_LEG
            && let Some(k) = path
                .iter()
                .position(|&c| dist(self.point(c), here) >= MIN_LEG)
        {
            best = best.max(k);
        }
        let path_length = path
            .windows(2)
            .map(|w| dist(self.point(w[0]), self.point(w[1])))
            .sum();
        let final_leg = best + 1 == path.len();
        let waypoint = if final_leg {
            target
        } else {
            self.point(path[best])
        };
        Move {
            waypoint,
            yaw: (waypoint.1 - here.1).atan2(waypoint.0 - here.0),
            target,
            target_id: id,
            path_length,
            cost: cost.unwrap_or(f64::NAN),
            final_leg,
        }
    }
}

fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot() -> RobotGeometry {
        RobotGeometry {
            radius: 0.2,
            safety_distance: 0.05,
            lidar_x: 0.0,
            lidar_yaw: 0.0,
            n_headings: 12,
        }
    }

    /// A scan from `pose` of a world of walls given by `range(angle)` (odometry frame).
    fn scan_of(ex: &mut Explorer, pose: Pose, range: impl Fn(f64) -> f32) {
        let n = 720;
        let inc = std::f64::consts::TAU / n as f64;
        let ranges: Vec<f32> = (0..n).map(|i| range(pose.yaw + i as f64 * inc)).collect();
        let view = ScanView {
            ranges: &ranges,
            angle_min: 0.0,
            angle_increment: inc,
            range_min: 0.1,
            range_max: 3.5,
        };
        ex.integrate_scan(&view, pose).unwrap();
    }

    /// Range to the walls of a corridor `|y| <= 0.6` open at both ends, from `(x, 0)`.
    fn corridor(x: f64) -> impl Fn(f64) -> f32 {
        move |a: f64| {
            let (s, c) = a.sin_cos();
            let to_wall = if s.abs() < 1e-9 {
                f64::INFINITY
            } else {
                0.6 / s.abs()
            };
            // The corridor is 40 m long: its ends are out of range.
            let to_end = if c.abs() < 1e-9 {
                f64::INFINITY
            } else if c > 0.0 {
                (20.0 - x) / c
            } else {
                (-20.0 - x) / c
            };
            let r = to_wall.min(to_end);
            if r > 3.5 { f32::INFINITY } else { r as f32 }
        }
    }

    fn target(r: &StepReport) -> Move {
        match r.decision {
            Decision::Move(m) => m,
            d => panic!("expected a move, got {d:?}"),
        }
    }

    #[test]
    fn waits_without_a_map_and_refuses_a_bad_pose() {
        let mut ex = Explorer::new(FrontierParams::default(), robot()).unwrap();
        let r = ex.step(Pose::default(), None).unwrap();
        assert_eq!(r.decision, Decision::Wait(WaitReason::NoMap));
        let e = ex
            .step(Pose::new(0.0, f64::INFINITY, 0.0), None)
            .unwrap_err();
        assert!(e.to_string().contains("pose.y = inf"), "{e}");
    }

    #[test]
    fn a_goal_radius_inside_the_inflation_is_refused() {
        let p = FrontierParams {
            goal_radius: 0.2,
            ..FrontierParams::default()
        };
        let e = Explorer::new(p, robot()).unwrap_err();
        assert!(matches!(e, NewExplorerError::GoalRadius { .. }), "{e}");
    }

    #[test]
    fn a_closed_room_seen_whole_is_complete() {
        let mut ex = Explorer::new(FrontierParams::default(), robot()).unwrap();
        // A round room of radius 1.5 m.
        scan_of(&mut ex, Pose::default(), |_| 1.5);
        scan_of(&mut ex, Pose::new(0.3, 0.2, 1.0), |a| {
            // The same wall seen from (0.3, 0.2): solve |p + r·u| = 1.5.
            let (s, c) = a.sin_cos();
            let b = 0.3 * c + 0.2 * s;
            let r = -b + (b * b - (0.13 - 2.25)).sqrt();
            r as f32
        });
        let r = ex.step(Pose::default(), None).unwrap();
        assert_eq!(r.decision, Decision::Complete, "{r:?}");
        assert_eq!(r.counts.reachable, 0);
        assert!(r.free_area > 5.0, "{}", r.free_area);
    }

    #[test]
    fn commits_to_one_end_of_a_corridor_sets_it_aside_when_blocked_and_turns_round() {
        let p = FrontierParams::default();
        let mut ex = Explorer::new(p.clone(), robot()).unwrap();
        let here = Pose::default();
        scan_of(&mut ex, here, corridor(0.0));
        let r1 = ex.step(here, None).unwrap();
        let m1 = target(&r1);
        assert_eq!(r1.switch, Some(SwitchReason::First));
        assert!(r1.counts.reachable >= 2, "{:?}", r1.counts);
        assert!(m1.waypoint.0.hypot(m1.waypoint.1) <= p.waypoint_spacing + 1e-9);
        let side = m1.target.0.signum();
        assert!(m1.target.0.abs() > 2.0, "{m1:?}");
        // A little towards the other end: the other frontier is now a bit cheaper, by less
        // than the hysteresis: the commitment holds.
        let moved = Pose::new(-side * 0.3, 0.0, 0.0);
        scan_of(&mut ex, moved, corridor(moved.x));
        let r2 = ex.step(moved, Some(MotionReport::Reached)).unwrap();
        let m2 = target(&r2);
        assert_eq!(m2.target_id, m1.target_id, "{r2:?}");
        assert_eq!(r2.switch, None);
        assert_eq!(m2.target.0.signum(), side);
        // Blocked on the way: that end is set aside and the robot turns round.
        let r3 = ex.step(moved, Some(MotionReport::Blocked)).unwrap();
        let m3 = target(&r3);
        assert_ne!(m3.target_id, m1.target_id);
        assert_eq!(m3.target.0.signum(), -side, "{r3:?}");
        assert_eq!(r3.switch, Some(SwitchReason::SetAside));
        assert_eq!(r3.counts.set_aside, 1, "{:?}", r3.counts);
        assert_eq!(ex.stats().set_aside, 1);
    }

    #[test]
    fn the_last_frontier_is_retried_before_exploration_is_declared_complete() {
        let p = FrontierParams::default();
        let mut ex = Explorer::new(p.clone(), robot()).unwrap();
        // A dead-end corridor: walls at |y| = 0.6 and at x = -1; open towards +x.
        let dead_end = |a: f64| {
            let r = corridor(0.0)(a);
            let c = a.cos();
            if c < -1e-9 {
                let to_end = -1.0 / c;
                if f64::from(r) > to_end {
                    to_end as f32
                } else {
                    r
                }
            } else {
                r
            }
        };
        scan_of(&mut ex, Pose::default(), dead_end);
        let mut blocked = 0;
        let mut motion = None;
        for _ in 0..20 {
            let r = ex.step(Pose::default(), motion).unwrap();
            match r.decision {
                Decision::Move(m) => {
                    assert!(m.target.0 > 0.0);
                    blocked += 1;
                    motion = Some(MotionReport::Blocked);
                }
                Decision::Complete => {
                    assert_eq!(r.counts.reachable, 0);
                    assert!(r.counts.set_aside >= 1, "{:?}", r.counts);
                    break;
                }
                Decision::Wait(w) => panic!("{w:?}"),
            }
        }
        // Tried, then retried (backoff waived: nothing else is left) up to max_attempts.
        assert_eq!(blocked, p.max_attempts, "{:?}", ex.stats());
        assert_eq!(ex.stats().retries, u64::from(p.max_attempts - 1));
    }
}
