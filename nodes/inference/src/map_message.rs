//! The cognitive map as a message (part of the adapter): [`map_message`] draws a
//! [`CognitiveMap`] from the model, [`MapOutput`] decides when the process publishes one.
//!
//! - **What**: every state (id, believed-frame position, visited or imagined, its dominant
//!   observation) and every transition `s → s'` (`s ≠ s'`) whose probability, the largest
//!   `P(s' | s, heading)` over the headings, is at least `[map] edge_floor`; the believed
//!   state and the step of the belief.
//! - **Bounded**: at most [`MapHeader::MAX_STATES`] states and [`MapHeader::MAX_EDGES`]
//!   edges a message. Beyond that the states nearest the believed state are kept (ties by
//!   id), then the edges between kept states whose nearer end is nearest; the header's
//!   totals say how much the map has and [`MapStats`] counts the cut messages.
//! - **When**: after a step, if the map differs from the last one sent (states, edges or
//!   believed state) and `[map] publish_period_s` of the host clock passed since that send
//!   (the clock is injected), or when the agent goes idle (so the final map is sent).
//!
//! Reading the model only, it changes nothing the agent decides.

use std::collections::BTreeMap;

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
    // The largest probability over the headings, per ordered pair.
    let mut edges: BTreeMap<(StateId, StateId), f32> = BTreeMap::new();
    for s in 0..n as StateId {
        model.for_each_edge(s, |_, to, p| {
            let p = p.min(1.0) as f32;
            if to != s && p >= floor {
                let e = edges.entry((s, to)).or_insert(p);
                *e = e.max(p);
            }
        });
    }
    let believed = belief
        .most_likely()
        .map(|(s, _)| s)
        .filter(|&s| (s as usize) < n);
    let centre = believed.map_or([belief.x, belief.y], |s| model.state_pose(s));
    let distance = |s: StateId| {
        let p = model.state_pose(s);
        (p[0] - centre[0]).hypot(p[1] - centre[1])
    };
    // Rank of every state, nearest the believed state first.
    let mut order: Vec<(f64, StateId)> = (0..n as StateId).map(|s| (distance(s), s)).collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut rank = vec![usize::MAX; n];
    for (r, &(_, s)) in order.iter().take(max_states).enumerate() {
        rank[s as usize] = r;
    }
    let kept = |s: StateId| rank[s as usize] != usize::MAX;

    let mut states: Vec<MapState> = (0..n as StateId)
        .filter(|&s| kept(s))
        .map(|s| {
            let [x, y] = model.state_pose(s);
            let status = match model.state_status(s) {
                StateStatus::Visited => MapStateStatus::Visited,
                StateStatus::Imagined => MapStateStatus::Imagined,
            };
            MapState::new(s, status, model.state_observation(s), x, y)
        })
        .collect();
    states.sort_by_key(|s| s.id);
    let mut out_edges: Vec<(usize, MapEdge)> = edges
        .iter()
        .filter(|((a, b), _)| kept(*a) && kept(*b))
        .map(|(&(from, to), &probability)| {
            let near = rank[from as usize].min(rank[to as usize]);
            (near, MapEdge::new(from, to, probability))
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
