//! Growing the map with imagined states (SPEC §4), and the lidar's predicted transition
//! evidence (SPEC §5, "predicted possible / impossible").

use nalgebra::Vector2;

use crate::core::model::{Model, StateId, StateStatus, StepInput};
use crate::core::transition_model::{VERDICT_BLOCKED, VERDICT_FREE};

/// The expected free energy of adding a state at a candidate place (the paper's
/// `G(A_p)`): information gained by mapping unmapped space, against the expected
/// collision of getting there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExpansionEfe {
    /// `P(c)`: probability that the way to the candidate is obstructed.
    pub p_collision: f64,
    /// Information gain of the new state (0 when a state already covers the place).
    pub info_gain: f64,
    /// `G = −info_gain − ln(1 − P(c))`... as a free energy: `−info_gain + collision`.
    pub g: f64,
}

impl ExpansionEfe {
    /// `P(A_p) = σ(−G)`: expand when above one half.
    pub fn p_expand(&self) -> f64 {
        1.0 / (1.0 + self.g.exp())
    }
}

impl Model {
    /// In how many headings the lidar, measured at `at` (the robot's pose, the frame the
    /// free distances are measured from), contradicts what the map holds around `s`: a
    /// wall short of the end of a passage the map knows as likely (P ≥ 0.8 per hop), or
    /// free space well past the wall the lidar earlier saw where the map knows no
    /// passage. Each is looked at along the bearing from `at` to the map's place, not from
    /// the state's centre along the heading: control stops anywhere within its settle
    /// radius of a state, and growth lays a passage along the freest bearing of its
    /// sector, so the heading's own direction from the state's centre would see the walls
    /// beside a doorway as contradictions of a robot that is where it believes.
    pub(crate) fn lidar_contradictions(
        &self,
        s: StateId,
        at: Vector2<f64>,
        input: &StepInput,
    ) -> u32 {
        let spacing = self.params.spacing();
        let rr = self.params.robot_radius;
        let margin = spacing / 2.0;
        let range = input.sensor_range;
        let mut n = 0;
        for k in 0..self.trans.len() {
            // Follow the map's likely passage in this heading (P ≥ 0.8 per hop).
            let (mut cur, mut hops) = (s, 0usize);
            while hops < self.params.node_lookahead as usize {
                match self.strongest_exit(cur, k) {
                    Some((next, p)) if p >= 0.8 => {
                        cur = next;
                        hops += 1;
                    }
                    _ => break,
                }
            }
            // The map knows the way to `cur` is free: the lidar should see free space up
            // to it and a robot radius past it.
            if hops > 0 && self.wall_short_of(at, cur, input) {
                n += 1;
                continue;
            }
            // The map knows the passage ends at a wall (seen by the lidar), but the lidar
            // sees free space well past it.
            let t = &self.trans[k];
            let ends_at_wall = t.verdict(cur) == VERDICT_BLOCKED
                && self.strongest_exit(cur, k).is_none_or(|e| e.1 < 0.2);
            if ends_at_wall {
                let wall = self.poses[cur as usize] + self.headings.unit(k) * spacing - at;
                let wall_at = wall.norm() + rr;
                if wall.norm() > margin && wall_at + margin < range {
                    let free = free_towards(input, wall).min(range);
                    if free > wall_at + margin {
                        n += 1;
                    }
                }
            }
        }
        n
    }

    /// Lidar evidence on the map's likely passages from `s` (SPEC §5: "for every state in
    /// lidar range up to `node_lookahead` nodes away"), seen from the believed pose: the
    /// first hop of a passage (P ≥ 0.8 per hop) whose end the lidar sees behind a wall
    /// gets the predicted-impossible rate, and a passage end the map holds as a wall that
    /// the lidar sees well past is no longer held as one. These are the contradictions
    /// [`Self::lidar_contradictions`] counts: without this evidence a map that growth laid
    /// along another bearing keeps contradicting the lidar at the same place, and the
    /// agent concludes it was kidnapped there again and again.
    fn weigh_passages(&mut self, s: StateId, input: &StepInput) {
        let spacing = self.params.spacing();
        let rr = self.params.robot_radius;
        let margin = spacing / 2.0;
        let range = input.sensor_range;
        let at = self.pose;
        for k in 0..self.trans.len() {
            let (mut cur, mut hops) = (s, 0usize);
            let mut walled = None;
            while hops < self.params.node_lookahead as usize {
                match self.strongest_exit(cur, k) {
                    Some((next, p)) if p >= 0.8 => {
                        if self.wall_short_of(at, next, input) {
                            walled = Some((cur, next));
                            break;
                        }
                        cur = next;
                        hops += 1;
                    }
                    _ => break,
                }
            }
            if let Some((from, to)) = walled {
                self.predicted_blocked_edge(from, k, to);
                continue;
            }
            let t = &self.trans[k];
            let ends_at_wall = t.verdict(cur) == VERDICT_BLOCKED
                && self.strongest_exit(cur, k).is_none_or(|e| e.1 < 0.2);
            if ends_at_wall {
                let wall = self.poses[cur as usize] + self.headings.unit(k) * spacing - at;
                let wall_at = wall.norm() + rr;
                if wall.norm() > margin
                    && wall_at + margin < range
                    && free_towards(input, wall).min(range) > wall_at + margin
                {
                    // Seen free now: the next sighting either way is new evidence.
                    self.trans[k].set_verdict(cur, VERDICT_FREE);
                }
            }
        }
    }

    /// Whether the lidar, measured at `at`, sees a wall short of state `t` (by more than
    /// half the spacing: control stops anywhere within its settle radius of a state), so
    /// a disc could not reach it straight. A state out of the lidar's range, or nearer
    /// than half the spacing, is not judged.
    fn wall_short_of(&self, at: Vector2<f64>, t: StateId, input: &StepInput) -> bool {
        let margin = self.params.spacing() / 2.0;
        let to = self.poses[t as usize] - at;
        let reach = to.norm() + self.params.robot_radius;
        to.norm() > margin
            && reach <= input.sensor_range
            && free_towards(input, to).min(input.sensor_range) + margin < reach
    }

    /// The state spacing and influence radius growth uses here: the profile's
    /// (`spacing`, `influence_radius`) in open space, down to half the spacing where the
    /// lidar sees walls close all round (the influence radius keeps the spacing less
    /// the robot radius). A place is as large as the space the robot
    /// stands in: with 2 m between states a 0.9 m aisle that ends 1.7 m ahead holds no
    /// candidate place (the next is 2 m away, behind the end wall), and its corner,
    /// from which the next aisle is seen, lies within the influence radius of the
    /// state the robot is on, so growth proposes nothing there. The scale is twice the
    /// lower quartile of the free distances (in an aisle or a corridor of width `w`
    /// about `1.1·w`; the profile's spacing in a room more than four spacings across),
    /// never below two robot diameters (`4 · robot_radius`): a place the robot can turn
    /// in beside its neighbour.
    fn local_scale(&self, input: &StepInput) -> (f64, f64) {
        let spacing = self.params.spacing();
        let range = input.sensor_range;
        let mut free: Vec<f64> = input.free_distance.iter().map(|d| d.min(range)).collect();
        let q = if free.is_empty() {
            spacing
        } else {
            let i = free.len() / 4;
            *free.select_nth_unstable_by(i, f64::total_cmp).1
        };
        let floor = (spacing / 2.0)
            .max(4.0 * self.params.robot_radius)
            .min(spacing);
        let local = (2.0 * q).clamp(floor, spacing);
        (local, local - self.params.robot_radius)
    }

    /// The most probable successor of `s` in heading `k` other than itself.
    fn strongest_exit(&self, s: StateId, k: usize) -> Option<(StateId, f64)> {
        let mut best: Option<(StateId, f64)> = None;
        self.trans[k].for_each_successor(s, |to, p| {
            if to != s && best.is_none_or(|b| p > b.1) {
                best = Some((to, p));
            }
        });
        best
    }

    /// EFE of expanding towards a candidate `dist` metres away, given the free distance
    /// `free` measured in that heading, for a place that is `mapped` or not.
    pub fn expansion_efe(&self, dist: f64, free: f64, mapped: bool) -> ExpansionEfe {
        let p = &self.params;
        let p_collision = 1.0 / (1.0 + (-(dist + p.robot_radius - free) / p.collision_tau).exp());
        let info_gain = if mapped { 0.0 } else { p.expansion_gain };
        let collision = -(1.0 - p_collision).max(1e-12).ln();
        ExpansionEfe {
            p_collision,
            info_gain,
            g: collision - info_gain,
        }
    }

    /// The freest bearing of heading `k`'s sector: its unit vector and free distance
    /// (the heading's own direction when several are equally free).
    fn freest_bearing(&self, input: &StepInput, k: usize) -> (Vector2<f64>, f64) {
        let n = self.headings.len();
        let m = input.free_distance.len() / n;
        let nb = (n * m) as i64;
        let mut best = (0i64, f64::NEG_INFINITY);
        // 0, −1, +1, −2, +2, …: a strict improvement is needed to leave the centre.
        for step in 0..m as i64 {
            let o = if step % 2 == 1 {
                -(step + 1) / 2
            } else {
                step / 2
            };
            let i = ((k * m) as i64 + o).rem_euclid(nb) as usize;
            let d = input.free_distance[i];
            if d > best.1 {
                best = (o, d);
            }
        }
        let angle = ((k * m) as i64 + best.0) as f64 * std::f64::consts::TAU / nb as f64;
        (Vector2::new(angle.cos(), angle.sin()), best.1)
    }

    /// The nearest state within `r` of the place `c` that covers it as seen from the
    /// robot: `from` itself, or a state the lidar sees (a disc could travel from the robot
    /// to within two robot radii of it), and in either case only through space the lidar
    /// saw free between the state and `c`. A state behind a wall, in the next aisle or the
    /// next room, is within `r` of places it does not cover: counting it would stop growth
    /// at every shelf or wall thinner than the influence radius (a corridor beside a
    /// room, the aisle beside the one the robot came down).
    fn nearest_in_sight(
        &self,
        c: Vector2<f64>,
        r: f64,
        from: StateId,
        input: &StepInput,
    ) -> Option<StateId> {
        let origin = self.pose;
        let range = input.sensor_range;
        let slack = 2.0 * self.params.robot_radius;
        let mut best: Option<(StateId, f64)> = None;
        self.index.for_each_near(c, r, |e| {
            let p = self.poses[e as usize];
            let d = (p - c).norm();
            if d > r || best.is_some_and(|(bid, bd)| d > bd || (d == bd && e > bid)) {
                return;
            }
            let to = p - origin;
            let in_sight = e == from
                || to.norm() <= slack
                || free_towards(input, to).min(range) + slack >= to.norm();
            if in_sight && seen_free_between(input, origin, p, c) {
                best = Some((e, d));
            }
        });
        best.map(|b| b.0)
    }

    /// Grows the map around state `s` from the step's free distances; returns the number
    /// of states created. Heading `k`'s candidates lie along the freest bearing of its
    /// sector.
    pub(crate) fn grow(&mut self, s: StateId, input: &StepInput) -> u32 {
        let (spacing, r) = self.local_scale(input);
        // As far ahead as at the profile's spacing: a smaller place does not shorten
        // how far the lidar's evidence reaches.
        let lookahead =
            (self.params.node_lookahead as f64 * self.params.spacing() / spacing).round() as usize;
        let budget = self.params.max_new_per_step;
        let origin = self.pose;
        self.weigh_passages(s, input);
        let mut created = 0;
        // Breadth first: distance j for every heading before distance j + 1, so the
        // creation budget goes to the nearest places whatever their heading.
        let n = self.headings.len();
        let mut chain: Vec<Option<StateId>> = vec![Some(s); n];
        let bearings: Vec<(Vector2<f64>, f64)> =
            (0..n).map(|k| self.freest_bearing(input, k)).collect();
        for j in 1..=lookahead {
            let dist = j as f64 * spacing;
            if dist > input.sensor_range {
                break;
            }
            for (k, link) in chain.iter_mut().enumerate() {
                let Some(from) = *link else { continue };
                // Beyond what the lidar can tell: no evidence either way.
                if dist + self.params.robot_radius > input.sensor_range {
                    *link = None;
                    continue;
                }
                let (unit, free) = bearings[k];
                let free = free.min(input.sensor_range);
                let c: Vector2<f64> = origin + unit * dist;
                // The state covering the candidate place, if it lies in this heading's
                // sector as seen from `from`; a place covered by `from` itself or by a
                // state of another heading is not this heading's to map.
                let nearest = self.nearest_in_sight(c, r, from, input);
                let existing = nearest.filter(|&e| {
                    e != from
                        && self
                            .headings
                            .of(self.poses[e as usize] - self.poses[from as usize])
                            == Some(k)
                });
                // Seen free at this distance? (P(c) < 1/2, whatever the map holds.)
                let seen = self.expansion_efe(dist, free, true);
                if seen.p_collision >= 0.5 {
                    // Blocked: predicted-impossible evidence towards the neighbour in
                    // this heading, if there is one and the lidar sees a wall short of
                    // it. The sector's freest bearing is not the edge's direction: the
                    // neighbour may lie along another bearing of the sector, the way the
                    // robot just came (the edge was learnt by driving it).
                    match existing.or_else(|| self.strongest_exit(from, k).map(|e| e.0)) {
                        Some(t) if self.wall_short_of(origin, t, input) => {
                            self.predicted_blocked(from, k, t)
                        }
                        Some(_) => {}
                        None => self.trans[k].set_verdict(from, VERDICT_BLOCKED),
                    }
                    *link = None;
                    continue;
                }
                if nearest.is_some() && existing.is_none() {
                    *link = None;
                    continue;
                }
                let to = match existing {
                    Some(e) => e,
                    None => {
                        let efe = self.expansion_efe(dist, free, false);
                        if created >= budget || efe.p_expand() <= 0.5 {
                            *link = None;
                            continue;
                        }
                        created += 1;
                        self.add_state([c.x, c.y], StateStatus::Imagined)
                    }
                };
                self.predicted_free(from, k, to);
                *link = Some(to);
            }
        }
        created
    }
}

/// Whether the lidar, measured at `origin`, saw the straight way from `a` to `b` free:
/// every point of the segment (sampled every 10 cm) lies within the free distance of
/// its bearing. A state covers a place only through open space: one in the next aisle
/// or room, across a shelf or a wall, lies within the influence radius of places it
/// does not cover.
fn seen_free_between(
    input: &StepInput,
    origin: Vector2<f64>,
    a: Vector2<f64>,
    b: Vector2<f64>,
) -> bool {
    const STEP: f64 = 0.1;
    let range = input.sensor_range;
    let n = ((b - a).norm() / STEP).ceil().max(1.0) as usize;
    (0..=n).all(|i| {
        let p = a + (b - a) * (i as f64 / n as f64) - origin;
        let d = p.norm();
        d <= STEP || d <= free_towards(input, p).min(range)
    })
}

/// The free distance along the bearing nearest to the direction of `dir`.
pub(crate) fn free_towards(input: &StepInput, dir: Vector2<f64>) -> f64 {
    let nb = input.free_distance.len();
    let a = dir.y.atan2(dir.x).rem_euclid(std::f64::consts::TAU);
    let i = (a / std::f64::consts::TAU * nb as f64).round() as usize % nb;
    input.free_distance[i]
}

impl Model {
    /// Lidar evidence that the way `from` → `to` in heading `k` is free, on the edge and
    /// on its reverse.
    fn predicted_free(&mut self, from: StateId, k: usize, to: StateId) {
        let rk = (k + self.headings.len() / 2) % self.headings.len();
        let lr = self.params.learning_rates;
        self.lidar_evidence(from, k, to, VERDICT_FREE, lr.forward.predicted_possible);
        self.lidar_evidence(to, rk, from, VERDICT_FREE, lr.reverse.predicted_possible);
    }

    /// Lidar evidence that the way `from` → `to` in heading `k` is blocked, on the edge and
    /// on its reverse.
    fn predicted_blocked(&mut self, from: StateId, k: usize, to: StateId) {
        let rk = (k + self.headings.len() / 2) % self.headings.len();
        let lr = self.params.learning_rates;
        self.lidar_evidence(
            from,
            k,
            to,
            VERDICT_BLOCKED,
            lr.forward.predicted_impossible,
        );
        self.lidar_evidence(
            to,
            rk,
            from,
            VERDICT_BLOCKED,
            lr.reverse.predicted_impossible,
        );
    }

    /// Predicted-impossible evidence on the edge `from → to` in heading `k` and on its
    /// reverse, whatever the lidar's last verdict on the column (the edge is still likely,
    /// so the evidence is new).
    fn predicted_blocked_edge(&mut self, from: StateId, k: usize, to: StateId) {
        let rk = (k + self.headings.len() / 2) % self.headings.len();
        let lr = self.params.learning_rates;
        let (b_min, b_max) = (self.params.b_min, self.params.b_max);
        for (s, h, t, rate) in [
            (from, k, to, lr.forward.predicted_impossible),
            (to, rk, from, lr.reverse.predicted_impossible),
        ] {
            let tr = &mut self.trans[h];
            if tr.prob(s, t) > 0.0 {
                tr.add(s, t, rate, b_min, b_max);
                tr.add(s, s, -rate, b_min, b_max);
                tr.set_verdict(s, VERDICT_BLOCKED);
            }
        }
    }

    /// Applies `rate` to `s → to` (the self-loop gains what the edge loses) when the
    /// lidar's verdict on column `(s, k)` changes, or the edge is new and seen free.
    fn lidar_evidence(&mut self, s: StateId, k: usize, to: StateId, verdict: u8, rate: f64) {
        let (pn, ps, b_min, b_max) = (
            self.params.prior_neighbour,
            self.params.prior_self,
            self.params.b_min,
            self.params.b_max,
        );
        let t = &mut self.trans[k];
        let fresh = t.prob(s, to) == 0.0;
        if t.verdict(s) == verdict && !(fresh && verdict == VERDICT_FREE) {
            return;
        }
        t.link(s, to, pn, ps);
        t.add(s, to, rate, b_min, b_max);
        if rate < 0.0 {
            t.add(s, s, -rate, b_min, b_max);
        }
        t.set_verdict(s, verdict);
    }
}
