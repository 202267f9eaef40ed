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
        let mut switch = None;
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
            switch = Some(SwitchReason::SetAside);
        }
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
        let Some(field) = CostField::new(&self.grid, &self.params, &self.robot, pose.x, pose.y)
        else {
            return Ok(report(
                Decision::Wait(WaitReason::OutsideMap),
                FrontierCounts::default(),
                switch,
            ));
        };
        let here = (pose.x, pose.y);
        let there = self.params.goal_tolerance.max(2.0 * self.params.resolution);
        // Each pass either decides or sets one more goal aside; the list is finite.
        loop {
            let cl = self.classify(&field);
            let goal_of = |k: usize| cl.frontiers[k].goal.map(|(g, _)| g);
            let best = cl
                .cost
                .iter()
                .enumerate()
                .filter_map(|(k, c)| c.map(|c| (k, c)))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            let committed = self.commit.and_then(|c| {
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
            });
            // The frontier to go for, and whether it continues the commitment.
            let (chosen, attempts, reason) = match (committed, best) {
                (Some((k, c)), Some(_)) => {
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
                (None, Some((b, _))) => {
                    self.abandoned = None;
                    let r = if self.commit.is_some() {
                        SwitchReason::Vanished
                    } else {
                        switch.unwrap_or(SwitchReason::First)
                    };
                    (Some(b), 0, Some(r))
                }
                _ => {
                    // No candidate: retry the cheapest frontier whose goal may be retried.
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
            };
            // Candidates and retried frontiers always have a goal point.
            let Some((k, goal)) = chosen.and_then(|k| Some((k, goal_of(k)?))) else {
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

    fn waypoint(
        &self,
        field: &CostField,
        path: &[usize],
        here: (f64, f64),
        target: (f64, f64),
        id: u32,
        cost: Option<f64>,
    ) -> Move {
        let mut best = 0;
        for (k, &c) in path.iter().enumerate().skip(1) {
            if dist(self.point(c), here) > self.params.waypoint_spacing {
                break;
            }
            if !field.line_of_sight(path[0], c) {
                break;
            }
            best = k;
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
