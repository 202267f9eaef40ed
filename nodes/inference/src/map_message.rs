//! The cognitive map as a message (part of the adapter): [`map_message`] draws a
//! [`CognitiveMap`] from the model, [`MapOutput`] decides when the process publishes one.
//!
//! - **What**: every state (id, believed-frame position, visited or imagined, its dominant
//!   observation) and every transition `s → s'` (`s ≠ s'`) whose probability, the largest
//!   `P(s' | s, heading)` over the headings, is at least `[map] edge_floor`; the believed
//!   state and the step of the belief.
//! - **Bounded**: at most [`MapHeader::MAX_STATES`] states and [`MapHeader::MAX_EDGES`]
//!   edges a message. Beyond that the states nearest the believed state are kept (ties by
//!   id; found through the model's spatial index, so a message costs what it holds, not
//!   the map), then the edges between kept states whose nearer end is nearest; the
//!   header's `total_states` says how many states the map has, `total_edges` how many
//!   edges leave the states sent (the map's when they are all sent), and [`MapStats`]
//!   counts the cut messages.
//! - **When**: after a step, if the map differs from the last one sent (states, edges or
//!   believed state) and `[map] publish_period_s` of the host clock passed since that send
//!   (the clock is injected), or when the agent goes idle (so the final map is sent).
//!
//! Reading the model only, it changes nothing the agent decides.

use aifnav_config::MapParams;
use aifnav_messages::{
    Belief, CognitiveMap, MapEdge, MapFrame, MapHeader, MapState, MapStateStatus,
};

use crate::{Model, StateId, StateStatus};

/// Counters of the map output.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MapStats {
    /// Maps handed out for publishing.
    pub sent: u64,
    /// Of them, maps cut to the message's capacity.
    pub truncated: u64,
    /// Steps whose map was due but had not changed.
    pub unchanged: u64,
}

/// The map of `model` after the step of `belief` (its stamps, step and believed state),
/// with edges of probability `>= edge_floor`, at most `max_states` states and `max_edges`
/// edges (see the module documentation for which are kept).
pub fn map_message(
    model: &Model,
    belief: &Belief,
    edge_floor: f64,
    max_states: usize,
    max_edges: usize,
) -> CognitiveMap {
    let n = model.n_states();
    let floor = edge_floor as f32;
    let believed = belief
        .most_likely()
        .map(|(s, _)| s)
        .filter(|&s| (s as usize) < n);
    let centre = believed.map_or([belief.x, belief.y], |s| model.state_pose(s));
    // Rank of every kept state, nearest the believed state first (ties by id): the
    // model's spatial index finds them, so the cost follows the message, not the map.
    let nearest = model.nearest_states(centre, max_states);
    // (state, rank), by state.
    let mut ranks: Vec<(StateId, usize)> = nearest
        .iter()
        .enumerate()
        .map(|(r, &(_, s))| (s, r))
        .collect();
    ranks.sort_unstable();
    let rank = |s: StateId| {
        ranks
            .binary_search_by_key(&s, |e| e.0)
            .ok()
            .map(|i| ranks[i].1)
    };
    // The largest probability over the headings, per ordered pair leaving a kept state
    // (every state's when the map fits in the message).
    let mut edges: Vec<((StateId, StateId), f32)> = Vec::new();
    for &(s, _) in &ranks {
        let first = edges.len();
        model.for_each_edge(s, |_, to, p| {
            let p = p.min(1.0) as f32;
            if to != s && p >= floor {
                edges.push(((s, to), p));
            }
        });
        edges[first..].sort_unstable_by(|a, b| a.0.cmp(&b.0).then(b.1.total_cmp(&a.1)));
    }
    // Sorted by pair (states in order, each one's targets in order), the largest first.
    edges.dedup_by_key(|e| e.0);

    let states: Vec<MapState> = ranks
        .iter()
        .map(|&(s, _)| {
            let [x, y] = model.state_pose(s);
            let status = match model.state_status(s) {
                StateStatus::Visited => MapStateStatus::Visited,
                StateStatus::Imagined => MapStateStatus::Imagined,
            };
            MapState::new(s, status, model.state_observation(s), x, y)
        })
        .collect();
    let mut out_edges: Vec<(usize, MapEdge)> = edges
        .iter()
        .filter_map(|&((from, to), probability)| {
            let near = rank(from)?.min(rank(to)?);
            Some((near, MapEdge::new(from, to, probability)))
        })
        .collect();
    if out_edges.len() > max_edges {
        out_edges.sort_by_key(|(near, e)| (*near, e.from, e.to));
        out_edges.truncate(max_edges);
        out_edges.sort_by_key(|(_, e)| (e.from, e.to));
    }
    CognitiveMap {
        stamps: belief.stamps,
        step: belief.step,
        believed,
        total_states: u32::try_from(n).unwrap_or(u32::MAX),
        // The edges leaving the states sent: the map's when it fits in the message
        // (counting the whole map's would cost the whole map).
        total_edges: u32::try_from(edges.len()).unwrap_or(u32::MAX),
        frame: MapFrame::Believed,
        edge_floor: floor,
        states,
        edges: out_edges.into_iter().map(|(_, e)| e).collect(),
    }
}

/// When the process publishes the map: changed, and rate-limited.
#[derive(Debug, Clone)]
pub struct MapOutput {
    params: MapParams,
    /// Host time and map of the last send.
    last: Option<(u64, CognitiveMap)>,
    stats: MapStats,
}

impl MapOutput {
    /// Nothing sent yet.
    pub fn new(params: MapParams) -> Self {
        Self {
            params,
            last: None,
            stats: MapStats::default(),
        }
    }

    pub fn stats(&self) -> MapStats {
        self.stats
    }

    /// The map to publish after the step of `belief` at host time `now_ns`, if any: due
    /// (the period passed since the last send, the clock went back, or `idle`: the agent
    /// takes no step for a while) and different from the last map sent.
    pub fn after_step(
        &mut self,
        model: &Model,
        belief: &Belief,
        now_ns: u64,
        idle: bool,
    ) -> Option<CognitiveMap> {
        let due = match &self.last {
            None => true,
            Some((at, _)) => idle || now_ns < *at || now_ns - at >= self.params.publish_period_ns(),
        };
        if !due || model.n_states() == 0 {
            return None;
        }
        let map = map_message(
            model,
            belief,
            self.params.edge_floor,
            MapHeader::MAX_STATES,
            MapHeader::MAX_EDGES,
        );
        if let Some((_, last)) = &self.last
            && same_map(last, &map)
        {
            self.stats.unchanged += 1;
            return None;
        }
        self.stats.sent += 1;
        if map.states.len() < map.total_states as usize
            || map.edges.len() < map.total_edges as usize
        {
            self.stats.truncated += 1;
        }
        self.last = Some((now_ns, map.clone()));
        Some(map)
    }
}

/// The same states, edges and believed state (stamps and step aside).
fn same_map(a: &CognitiveMap, b: &CognitiveMap) -> bool {
    a.believed == b.believed
        && a.total_states == b.total_states
        && a.total_edges == b.total_edges
        && a.states == b.states
        && a.edges == b.edges
}

#[cfg(test)]
mod tests {
    use super::*;
    use aifnav_config::ModelParams;
    use std::collections::BTreeMap;

    use crate::{MotionOutcome, StepInput};

    /// A model after two steps through an open corridor along +x: visited states, imagined
    /// ones ahead, transitions between them.
    fn explored() -> (Model, Belief) {
        let params = ModelParams {
            n_headings: 4,
            ..ModelParams::default()
        };
        let mut model = Model::new(params, 7).unwrap();
        let free = [5.0, 0.1, 5.0, 0.1];
        let mut delta = [0.0, 0.0];
        let mut belief = Belief::default();
        for observation in 0..2 {
            let d = model
                .update(&StepInput {
                    observation,
                    free_distance: &free,
                    sensor_range: 5.0,
                    odometry_delta: delta,
                    heading_offset: 0.0,
                    heading_error: None,
                    motion: if observation == 0 {
                        MotionOutcome::None
                    } else {
                        MotionOutcome::Reached
                    },
                })
                .unwrap();
            delta = [d.target_pose[0] - d.pose[0], d.target_pose[1] - d.pose[1]];
            belief = Belief {
                step: u64::from(observation) + 1,
                x: d.pose[0],
                y: d.pose[1],
                state_count: model.n_states() as u32,
                ..Belief::default()
            };
            belief.set_top(
                model
                    .belief()
                    .top(Belief::TOP_K)
                    .into_iter()
                    .map(|(s, p)| (s, p as f32)),
            );
        }
        (model, belief)
    }

    #[test]
    fn a_model_with_visited_and_imagined_states_gives_them_and_their_edges() {
        let (model, belief) = explored();
        let map = map_message(
            &model,
            &belief,
            0.05,
            MapHeader::MAX_STATES,
            MapHeader::MAX_EDGES,
        );
        map.validate().unwrap();
        assert_eq!(map.states.len(), model.n_states());
        assert_eq!(map.total_states as usize, model.n_states());
        let status = |st: MapStateStatus| {
            map.states
                .iter()
                .filter(|s| s.status().unwrap() == st)
                .count()
        };
        assert!(status(MapStateStatus::Visited) >= 1, "{map:#?}");
        assert!(status(MapStateStatus::Imagined) >= 1, "{map:#?}");
        for s in &map.states {
            assert_eq!([s.x, s.y], model.state_pose(s.id));
            assert_eq!(s.observation(), model.state_observation(s.id));
            assert_eq!(
                s.status().unwrap() == MapStateStatus::Visited,
                model.state_status(s.id) == StateStatus::Visited
            );
        }
        assert!(!map.edges.is_empty(), "{map:#?}");
        assert_eq!(map.edges.len(), map.total_edges as usize);
        for e in &map.edges {
            let mut best = 0.0f64;
            model.for_each_edge(e.from, |_, to, p| {
                if to == e.to {
                    best = best.max(p);
                }
            });
            assert_eq!(e.probability, best as f32);
            assert!(e.probability >= 0.05 && e.from != e.to);
        }
        assert_eq!(map.believed, Some(belief.state));
        assert_eq!((map.step, map.frame), (2, MapFrame::Believed));
        // What travels decodes to the same map.
        let back = CognitiveMap::decode(&map.header(), &map.payload()).unwrap();
        assert_eq!(back, map);
    }

    #[test]
    fn a_large_map_keeps_the_states_nearest_the_believed_one() {
        let (model, belief) = explored();
        let n = model.n_states();
        assert!(n > 3, "{n} states");
        let map = map_message(&model, &belief, 0.0, 3, 2);
        map.validate().unwrap();
        assert_eq!((map.states.len(), map.total_states as usize), (3, n));
        assert!(map.edges.len() <= 2 && map.total_edges as usize > map.edges.len());
        let centre = model.state_pose(belief.state);
        let d = |s: StateId| {
            let p = model.state_pose(s);
            (p[0] - centre[0]).hypot(p[1] - centre[1])
        };
        let farthest_kept = map.states.iter().map(|s| d(s.id)).fold(0.0, f64::max);
        for s in 0..n as StateId {
            if !map.states.iter().any(|k| k.id == s) {
                assert!(d(s) >= farthest_kept, "state {s} is nearer than a kept one");
            }
        }
        assert!(map.states.iter().any(|s| s.id == belief.state));
    }

    /// On a map of 3,600 states the message keeps what a sort of every state keeps: the
    /// 500 nearest the centre (ties by id: the grid puts many at equal distances) and
    /// every edge between them, found through the spatial index; and from the map's
    /// corners (the disc growing across it), for the message's 2,048 and for one.
    #[test]
    fn a_map_larger_than_the_message_keeps_what_a_full_sort_keeps() {
        let params = ModelParams {
            n_headings: 4,
            ..ModelParams::default()
        };
        let mut model = Model::new(params, 7).unwrap();
        let side = 60u32;
        for i in 0..side * side {
            let (x, y) = (f64::from(i % side) * 0.7, f64::from(i / side) * 0.7);
            model.add_state([x, y], StateStatus::Visited);
        }
        for i in 0..side * side {
            if i % side + 1 < side {
                model.link(i, 0, i + 1, f64::from(i % 3));
            }
            if i / side + 1 < side {
                model.link(i, 1, i + side, 0.0);
            }
        }
        for (state, keep) in [(1830, 500), (0, 500), (61, 2048), (3599, 1)] {
            model.place_at(state);
            let mut belief = Belief {
                state_count: model.n_states() as u32,
                ..Belief::default()
            };
            belief.set_top([(state, 1.0)]);
            let map = map_message(&model, &belief, 0.0, keep, usize::MAX);
            map.validate().unwrap();
            let centre = model.state_pose(state);
            let mut all: Vec<(f64, StateId)> = (0..model.n_states() as StateId)
                .map(|s| {
                    let p = model.state_pose(s);
                    ((p[0] - centre[0]).hypot(p[1] - centre[1]), s)
                })
                .collect();
            all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let mut want: Vec<StateId> = all.iter().take(keep).map(|e| e.1).collect();
            want.sort_unstable();
            let got: Vec<StateId> = map.states.iter().map(|s| s.id).collect();
            assert_eq!(got, want, "centre {state}, {keep} kept");
            let mut want_edges = Vec::new();
            for &s in &want {
                let mut best: BTreeMap<StateId, f32> = BTreeMap::new();
                model.for_each_edge(s, |_, to, p| {
                    if to != s && want.binary_search(&to).is_ok() {
                        let e = best.entry(to).or_insert(p as f32);
                        *e = e.max(p as f32);
                    }
                });
                want_edges.extend(best.into_iter().map(|(to, p)| (s, to, p)));
            }
            let got_edges: Vec<(StateId, StateId, f32)> = map
                .edges
                .iter()
                .map(|e| (e.from, e.to, e.probability))
                .collect();
            assert_eq!(got_edges, want_edges, "centre {state}, {keep} kept");
            assert_eq!(map.total_states as usize, model.n_states());
        }
    }

    #[test]
    fn maps_are_sent_when_changed_and_due() {
        let (model, belief) = explored();
        let mut out = MapOutput::new(MapParams {
            publish_period_s: 1.0,
            edge_floor: 0.05,
        });
        let first = out
            .after_step(&model, &belief, 10, false)
            .expect("the first map");
        assert_eq!(first.step, 2);
        let other = first
            .states
            .iter()
            .find(|s| s.id != belief.state)
            .unwrap()
            .id;
        let mut moved = belief;
        moved.set_top([(other, 0.9)]);
        // (belief, host time, idle, the believed state of the map sent).
        for (i, (b, t, idle, sent)) in [
            (belief, 500_000_000, false, None),      // not due
            (belief, 1_500_000_000, false, None),    // due, unchanged
            (moved, 800_000_000, false, None),       // changed, not due
            (moved, 800_000_001, true, Some(other)), // idle: sent at once
            (belief, 1_000_000_000, false, None),
            (belief, 1_800_000_001, false, Some(belief.state)), // a period after
        ]
        .into_iter()
        .enumerate()
        {
            let m = out.after_step(&model, &b, t, idle);
            assert_eq!(m.map(|m| m.believed.unwrap()), sent, "call {i}");
        }
        assert_eq!(out.stats().unchanged, 1);
        assert_eq!(out.stats().sent, 3);
        assert_eq!(out.stats().truncated, 0);
        // An empty model has no map to send.
        let empty = Model::new(model.params().clone(), 1).unwrap();
        let mut out = MapOutput::new(MapParams::default());
        assert!(
            out.after_step(&empty, &Belief::default(), 0, true)
                .is_none()
        );
    }
}
