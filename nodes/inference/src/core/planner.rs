//! Planning by expected free energy (SPEC §7): Monte-Carlo tree search over actions.
//!
//! Each tree node holds a sparse belief. Arriving at belief `q' = B_a q` earns `−G`, that
//! is the state information gain, plus the parameter information gain (novelty), plus the
//! goal utility, minus the expected collision. The value of a path is the discounted sum
//! of `−G` along it. A leaf is evaluated by a value estimate computed once per step on the
//! part of the map within `lookahead` transitions: the discounted value of the best single
//! place reachable from each state, `V(s) = max P(s'|s,a) γ max(R(s'), V(s'))`, which
//! counts each place's reward once, so back-and-forth loops earn nothing (a preferred place
//! counts its utility for every step spent there).
//!
//! The value estimate covers the whole part of the map connected to the belief (up to
//! `MAX_REGION` states), not only `lookahead` transitions: an imagined state twenty
//! transitions away keeps its discounted value `γ²⁰·R` instead of nothing, so an agent
//! that has mapped its surroundings still heads for the unexplored room at the far end.
//!
//! [`exploration_status`] is the agent's own verdict on exploration: the best expected
//! free energy `G(s) = collision(path to s) − R(s)` over the imagined states reachable
//! from the belief; exploration is complete when no reachable imagined state has
//! `G < 0`. The search also gives the first heading of the cheapest way to the best one
//! ([`ExplorationStatus::way`]): exploring with no goal, a tree that chose STAY (no path
//! within its horizon worth more than 0) while the verdict is not complete would park
//! the agent for good, so the model's decision takes that heading instead.
//!
//! STAY earns the goal utility of where the agent is, never the novelty again.
//!
//! Selection is UCB1 on values normalised over the tree; the decision is the first action
//! of the best path found (ties by visits). Steps into a state already on the path are
//! allowed but earn no reward for it and pay `revisit_penalty`. Deterministic given the
//! seed.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rustc_hash::FxHashMap;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

use aifnav_config::ModelParams;
use nalgebra::Vector2;

use crate::core::action::Action;
use crate::core::belief::Belief;
use crate::core::observation_model::ObservationModel;
use crate::core::state::{Goal, StateId};
use crate::core::successors::Successors;
use crate::core::transition_model::ActionCounts;

/// What the planner reads of the model ([`crate::Model`] lends it one per step): the
/// planner depends on these parts, not on the model module.
pub(crate) struct PlanView<'m> {
    pub params: &'m ModelParams,
    pub seed: u64,
    /// Steps taken so far (seeds each step's search).
    pub steps: u64,
    pub poses: &'m [Vector2<f64>],
    pub visited: &'m [bool],
    pub obs: &'m ObservationModel,
    pub trans: &'m [ActionCounts],
    /// Every state's successors in one record, lent only when fresh (the same as
    /// `trans` gives); `None`: read `trans`.
    pub successors: Option<&'m Successors>,
    pub belief: &'m Belief,
    /// The agent is lost (relocalising).
    pub lost: bool,
    pub goal: Option<Goal>,
    /// Per state: the share of an imagined state's novelty its place is worth, in
    /// `[min_share, 1]` (1 for a state the seen floor never measured; empty, every share 1,
    /// with the seen floor off).
    pub seen_gain: &'m [f32],
    /// This step's free distances per bearing (`n_headings · bearings_per_heading`,
    /// heading `k` along bearing `k · bearings_per_heading`), if the model has a scan.
    pub free_here: Option<&'m [f64]>,
    /// The action the last step decided.
    pub last_action: Option<Action>,
}

impl PlanView<'_> {
    fn n_states(&self) -> usize {
        self.poses.len()
    }

    fn predict_sparse(&self, q: &[(u32, f64)], k: usize) -> Vec<(u32, f64)> {
        self.trans[k].predict_sparse(q)
    }
}

/// Beliefs in the tree keep at most this many states.
const TREE_SUPPORT: usize = 6;
/// Predicted probabilities below this are dropped in the tree.
const TREE_EPS: f64 = 1e-3;
/// Bound on the states of the value-estimate region.
const MAX_REGION: usize = 4096;
/// `P(collision)` is clamped below 1 so a certain collision costs a finite amount.
const MAX_P_COLLISION: f64 = 1.0 - 1e-3;

const NONE: u32 = u32::MAX;

/// A child being created: action, belief, reward, ordering score.
type Child = (Action, Vec<(u32, f64)>, f64, f64);

struct Node {
    belief: Vec<(u32, f64)>,
    /// Most likely state of `belief`.
    main: StateId,
    depth: u32,
    visits: u32,
    value_sum: f64,
    /// `−G` earned by arriving here (from the parent's belief).
    reward: f64,
    /// Children (action, node), created on the first visit; `NONE` node until then.
    children: Vec<(Action, u32)>,
    expanded: bool,
    parent: u32,
    /// Value estimate of the state reached here (the leaf value of its first visit).
    estimate: f64,
}

/// Per-step planning context: rewards and value estimates on the local region.
struct Context<'m> {
    m: &'m PlanView<'m>,
    epistemic_only: bool,
    /// Local index in the value-estimate region of every state (`NONE` outside it).
    local: Vec<u32>,
    /// `R` and `V` of the region's states, by local index.
    reward: Vec<f64>,
    value: Vec<f64>,
}

/// One root action of the last plan: how often the search tried it and what it found.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlanChild {
    pub action: Action,
    pub visits: u32,
    /// Mean discounted return (−G summed along the paths through it).
    pub value: f64,
    /// `−G` of the first step alone.
    pub reward: f64,
}

/// Plans from the model's current belief and returns the chosen action, with the
/// statistics of every root action.
pub(crate) fn plan(m: &PlanView) -> (Action, Vec<PlanChild>) {
    let root_belief = root_belief(m);
    if root_belief.is_empty() {
        return (Action::Stay, Vec::new());
    }
    // Lost: plan to reduce state uncertainty only, until one state holds the confidence
    // threshold; from then on (while it confirms) the agent plans as usual.
    let confident = m
        .belief
        .argmax()
        .is_some_and(|(_, p)| p >= m.params.conf_threshold);
    let mut ctx = Context {
        m,
        epistemic_only: m.lost && !confident,
        local: Vec::new(),
        reward: Vec::new(),
        value: Vec::new(),
    };
    ctx.build_values(&root_belief);
    let mut rng = ChaCha8Rng::seed_from_u64(m.seed ^ m.steps.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let mut tree = Tree::with_root(m, root_belief);
    let gamma = m.params.gamma;
    let mut path_states: Vec<StateId> = Vec::with_capacity(m.params.lookahead as usize + 1);
    for _ in 0..m.params.num_simulations {
        let (node, leaf_value) = tree.select(&ctx, &mut path_states, &mut rng);
        tree.backup(node, leaf_value, gamma);
    }
    let mut children = tree.root_children(gamma);
    value_stay(&mut children, gamma);
    let by_value =
        |x: &&PlanChild, y: &&PlanChild| x.value.total_cmp(&y.value).then(x.visits.cmp(&y.visits));
    // The first action of the best path found (ties by visits).
    let best = if ctx.epistemic_only {
        // Lost and not confident anywhere: staying re-observes the view the belief
        // already holds, so only a move can tell where the robot is, and whether a move
        // is free is what the lidar sees here, not what the map holds at states the
        // robot may not be at. The best move the lidar leaves a whole state spacing
        // open; staying only when none.
        // Nor back the way it came (the place it has just looked at), while another
        // way is open.
        let open = |c: &&PlanChild| match (c.action, m.free_here) {
            (Action::Heading(k), Some(free)) => {
                let per = free.len() / m.trans.len().max(1);
                free.get(k as usize * per)
                    .is_some_and(|&d| d >= m.params.spacing())
            }
            _ => false,
        };
        let n = m.trans.len();
        let back = |c: &&PlanChild| match (c.action, m.last_action) {
            (Action::Heading(k), Some(Action::Heading(j))) => {
                k as usize == (j as usize + n / 2) % n
            }
            _ => false,
        };
        children
            .iter()
            .filter(|c| open(c) && !back(c))
            .max_by(by_value)
            .or_else(|| children.iter().filter(open).max_by(by_value))
            .map_or(Action::Stay, |c| c.action)
    } else {
        children
            .iter()
            .max_by(by_value)
            .map_or(Action::Stay, |c| c.action)
    };
    (best, children)
}

/// The root's belief: the model's, truncated for the tree (wider while lost).
fn root_belief(m: &PlanView) -> Vec<(u32, f64)> {
    let mut b = m.belief.clone();
    b.truncate_top(if m.lost { 64 } else { TREE_SUPPORT });
    b.entries().to_vec()
}

/// Sets STAY's root value to `r + γ·max(best move, staying for good)`.
///
/// STAY leaves the belief as it is, so at the root its value is `r + γ V(root)`: staying
/// one step and then making the best move, or staying for good. Its simulated
/// subtree would only repeat the root's one step later, and its sampling noise could
/// let "stay, then go" outbid "go" step after step (an agent standing still beside a
/// place it means to explore).
fn value_stay(children: &mut [PlanChild], gamma: f64) {
    let best_move = children
        .iter()
        .filter(|c| c.action != Action::Stay)
        .map(|c| c.value)
        .fold(f64::NEG_INFINITY, f64::max);
    if let Some(stay) = children.iter_mut().find(|c| c.action == Action::Stay) {
        let r = stay.reward;
        stay.value = r + gamma * best_move.max(r / (1.0 - gamma));
    }
}

struct Tree {
    nodes: Vec<Node>,
    min_q: f64,
    max_q: f64,
}

impl Tree {
    /// A tree holding only the root, at `root_belief`.
    fn with_root(m: &PlanView, root_belief: Vec<(u32, f64)>) -> Tree {
        let mut tree = Tree {
            nodes: Vec::with_capacity(m.params.num_simulations as usize * 2 + 1),
            min_q: f64::INFINITY,
            max_q: f64::NEG_INFINITY,
        };
        let main = argmax(&root_belief);
        tree.nodes.push(Node {
            belief: root_belief,
            main,
            depth: 0,
            visits: 0,
            value_sum: 0.0,
            reward: 0.0,
            children: Vec::new(),
            expanded: false,
            parent: NONE,
            estimate: 0.0,
        });
        tree
    }

    /// Selection of one simulation: descends from the root (expanding on the way) to a
    /// leaf and returns it with its value; `path_states` gets the states along the path.
    fn select(
        &mut self,
        ctx: &Context,
        path_states: &mut Vec<StateId>,
        rng: &mut ChaCha8Rng,
    ) -> (u32, f64) {
        let depth_limit = ctx.m.params.lookahead;
        let c = ctx.m.params.c_ucb;
        let mut node = 0u32;
        path_states.clear();
        path_states.push(self.nodes[0].main);
        let leaf_value;
        loop {
            if self.nodes[node as usize].depth >= depth_limit {
                leaf_value = 0.0;
                break;
            }
            if !self.nodes[node as usize].expanded {
                self.expand(node, ctx, path_states, rng);
            }
            let n = &self.nodes[node as usize];
            if n.children.is_empty() {
                leaf_value = 0.0;
                break;
            }
            // An unvisited child (the expansion ordered them best first), else UCB.
            let next = n
                .children
                .iter()
                .find(|ch| self.nodes[ch.1 as usize].visits == 0)
                .map(|ch| ch.1);
            if let Some(child) = next {
                node = child;
                let ch = &self.nodes[child as usize];
                leaf_value = ctx.leaf_value(&ch.belief);
                path_states.push(ch.main);
                self.nodes[child as usize].estimate = leaf_value;
                break;
            }
            node = self.ucb_child(node, c);
            path_states.push(self.nodes[node as usize].main);
        }
        (node, leaf_value)
    }

    /// The child of the (fully visited) `node` with the best UCB1 score, values
    /// normalised over the tree.
    fn ucb_child(&self, node: u32, c: f64) -> u32 {
        let n = &self.nodes[node as usize];
        let ln_n = (n.visits.max(1) as f64).ln();
        let span = (self.max_q - self.min_q).max(1e-9);
        let mut best = (NONE, f64::NEG_INFINITY);
        for &(_, ch) in &n.children {
            let cn = &self.nodes[ch as usize];
            let q = (cn.value_sum / cn.visits as f64 - self.min_q) / span;
            let u = q + c * (ln_n / cn.visits as f64).sqrt();
            if u > best.1 {
                best = (ch, u);
            }
        }
        best.0
    }

    /// Backup of the discounted return from `node` (whose leaf value is `leaf_value`)
    /// up to the root.
    fn backup(&mut self, node: u32, leaf_value: f64, gamma: f64) {
        let mut ret = leaf_value;
        let mut cur = node;
        while cur != 0 {
            let n = &mut self.nodes[cur as usize];
            ret = n.reward + gamma * ret;
            n.visits += 1;
            n.value_sum += ret;
            let q = n.value_sum / n.visits as f64;
            self.min_q = self.min_q.min(q);
            self.max_q = self.max_q.max(q);
            cur = n.parent;
        }
        self.nodes[0].visits += 1;
    }

    /// The statistics of every root action (value: the best path found through it).
    fn root_children(&self, gamma: f64) -> Vec<PlanChild> {
        let root = &self.nodes[0];
        root.children
            .iter()
            .map(|&(action, ch)| {
                let n = &self.nodes[ch as usize];
                PlanChild {
                    action,
                    visits: n.visits,
                    value: if n.visits > 0 {
                        self.best_path(ch, gamma)
                    } else {
                        f64::NEG_INFINITY
                    },
                    reward: n.reward,
                }
            })
            .collect()
    }

    /// Discounted return of the best path through the visited part of the subtree.
    fn best_path(&self, node: u32, gamma: f64) -> f64 {
        let n = &self.nodes[node as usize];
        let below = n
            .children
            .iter()
            .filter(|c| self.nodes[c.1 as usize].visits > 0)
            .map(|c| self.best_path(c.1, gamma))
            .fold(f64::NEG_INFINITY, f64::max);
        let below = if below.is_finite() { below } else { n.estimate };
        n.reward + gamma * below
    }

    /// Creates the children of `node`: one per action that can lead somewhere (plus
    /// STAY), each with its belief and reward, ordered by reward + estimated value.
    fn expand(&mut self, node: u32, ctx: &Context, path: &[StateId], rng: &mut ChaCha8Rng) {
        let m = ctx.m;
        let n_h = m.params.n_headings as usize;
        let gamma = m.params.gamma;
        let (belief, depth) = {
            let n = &self.nodes[node as usize];
            (n.belief.clone(), n.depth)
        };
        let mut kids: Vec<Child> = Vec::new();
        for i in 0..=n_h {
            let a = Action::from_index(i, n_h);
            let next = match a {
                Action::Stay => belief.clone(),
                Action::Heading(k) => {
                    let t = &m.trans[k as usize];
                    if !belief.iter().any(|&(s, _)| t.has_exit(s)) {
                        continue;
                    }
                    predict(m, &belief, k as usize)
                }
            };
            let r = ctx.step_reward(&belief, a, &next, path);
            let order = r + gamma * ctx.leaf_value(&next) + rng.random::<f64>() * 1e-9;
            kids.push((a, next, r, order));
        }
        kids.sort_by(|x, y| y.3.total_cmp(&x.3));
        let mut children = Vec::with_capacity(kids.len());
        for (a, b, r, _) in kids {
            let id = self.nodes.len() as u32;
            let main = argmax(&b);
            self.nodes.push(Node {
                belief: b,
                main,
                depth: depth + 1,
                visits: 0,
                value_sum: 0.0,
                reward: r,
                children: Vec::new(),
                expanded: false,
                parent: node,
                estimate: 0.0,
            });
            children.push((a, id));
        }
        let n = &mut self.nodes[node as usize];
        n.children = children;
        n.expanded = true;
    }
}

/// `B_k q`, merged, pruned and truncated for the tree.
fn predict(m: &PlanView, q: &[(u32, f64)], k: usize) -> Vec<(u32, f64)> {
    let mut b = Belief::from_weights(m.predict_sparse(q, k));
    b.prune(TREE_EPS);
    b.truncate_top(TREE_SUPPORT);
    b.entries().to_vec()
}

fn argmax(q: &[(u32, f64)]) -> StateId {
    q.iter()
        .copied()
        .fold((0, f64::NEG_INFINITY), |b, e| if e.1 > b.1 { e } else { b })
        .0
}

impl Context<'_> {
    /// `R(s)`: the parameter information gain of a point belief at `s` plus its utility.
    fn state_reward(&self, s: StateId) -> f64 {
        if let Some(&l) = self.local.get(s as usize)
            && l != NONE
        {
            return self.reward[l as usize];
        }
        state_reward(self.m, s)
    }

    /// `−G` of taking `a` from belief `q` to arrive at `next`.
    fn step_reward(
        &self,
        q: &[(u32, f64)],
        a: Action,
        next: &[(u32, f64)],
        path: &[StateId],
    ) -> f64 {
        let m = self.m;
        let collision = match a {
            Action::Stay => 0.0,
            Action::Heading(k) => {
                let t = &m.trans[k as usize];
                q.iter()
                    .map(|&(s, w)| -w * (1.0 - t.prob(s, s).min(MAX_P_COLLISION)).ln())
                    .sum::<f64>()
            }
        };
        // Staying re-observes the same place: nothing new to learn about where it is.
        let info_states = if a == Action::Stay {
            0.0
        } else {
            m.obs.information_gain(next)
        };
        if self.epistemic_only {
            return info_states - collision;
        }
        let mut gain = 0.0;
        for &(s, w) in next {
            // Rewards are earned once per path. STAY keeps earning the goal utility where
            // it is, but not the novelty: staying adds no new view of a new place (the
            // tree does not consume novelty, so re-earning it every step would make
            // parking beside a known place worth more than driving to an imagined one).
            if a == Action::Stay {
                gain += w * utility(m, s);
            } else if !path.contains(&s) {
                gain += w * self.state_reward(s);
            }
        }
        let revisit = if a != Action::Stay && path.contains(&argmax(next)) {
            m.params.revisit_penalty
        } else {
            0.0
        };
        info_states + gain - collision - revisit
    }

    fn leaf_value(&self, q: &[(u32, f64)]) -> f64 {
        q.iter()
            .map(|&(s, w)| match self.local.get(s as usize) {
                Some(&l) if l != NONE => w * self.value[l as usize],
                _ => 0.0,
            })
            .sum()
    }

    /// The value estimate on the region connected to the belief (breadth first, at most
    /// `MAX_REGION` states).
    fn build_values(&mut self, root: &[(u32, f64)]) {
        if self.epistemic_only {
            return;
        }
        let m = self.m;
        let gamma = m.params.gamma;
        // BFS over successors; `local` maps a state to its index in `region`.
        let mut local = vec![NONE; m.n_states()];
        let mut region: Vec<StateId> = Vec::new();
        for &(s, _) in root {
            if local[s as usize] == NONE {
                local[s as usize] = region.len() as u32;
                region.push(s);
            }
        }
        // One pass over the successors: the region grows breadth first, and each state's
        // successors (global ids for now) are its adjacency. They come from the model's
        // successor cache when it lends one (the same successors and bits as the
        // transition columns, in fewer cache lines), else from the columns.
        let mut adj_ptr = Vec::with_capacity(MAX_REGION + 1);
        let mut adj: Vec<(u32, f64)> = Vec::with_capacity(MAX_REGION * m.trans.len());
        adj_ptr.push(0usize);
        let mut i = 0;
        while i < region.len() {
            let s = region[i];
            let mut visit = |to: u32, p: f64| {
                if local[to as usize] == NONE && region.len() < MAX_REGION {
                    local[to as usize] = region.len() as u32;
                    region.push(to);
                }
                adj.push((to, p * gamma));
            };
            if !m.successors.is_some_and(|c| c.for_each(s, &mut visit)) {
                crate::core::successors::for_each_in_columns(m.trans, s, &mut visit);
            }
            adj_ptr.push(adj.len());
            i += 1;
        }
        // Local indices; successors outside the region are dropped.
        let mut kept = 0usize;
        let mut start = 0usize;
        for k in 0..region.len() {
            let end = adj_ptr[k + 1];
            for j in start..end {
                let (to, pg) = adj[j];
                let l = local[to as usize];
                if l != NONE {
                    adj[kept] = (l, pg);
                    kept += 1;
                }
            }
            start = end;
            adj_ptr[k + 1] = kept;
        }
        adj.truncate(kept);
        // A preferred place is worth staying at: its utility is earned every step there
        // (`u / (1 − γ)`), while novelty is consumed by one visit.
        let goal_horizon = 1.0 / (1.0 - gamma);
        let rewards: Vec<f64> = region
            .iter()
            .map(|&s| {
                let u = utility(m, s);
                state_reward(m, s) - u + u.max(0.0) * goal_horizon
            })
            .collect();
        let v = best_reachable_value(&adj_ptr, &adj, &rewards);
        self.local = local;
        self.reward = rewards;
        self.value = v;
    }
}

/// The fixed point of `V(s) = max_{s→l} pγ(s,l) · max(R(l), V(l))` on a region given as
/// successor lists (`adj[adj_ptr[i]..adj_ptr[i + 1]]` = `(l, pγ)` of state `i`).
///
/// With `W(s) = max(R(s), V(s))`, `W` is the best discounted reward reachable from `s`
/// (itself included), a widest-path problem with factors `pγ ≤ 1`: a Dijkstra from every
/// state at once, best `W` first over the reversed edges, settles each state once, so
/// the cost is `O(E log R)` whatever the shape of the region (sweeping to convergence
/// needs one sweep per transition a value travels). Then `V(s) = max_l pγ · W(l)`.
fn best_reachable_value(adj_ptr: &[usize], adj: &[(u32, f64)], rewards: &[f64]) -> Vec<f64> {
    use std::collections::BinaryHeap;
    let n = rewards.len();
    // Predecessor lists (CSR).
    let mut pred_ptr = vec![0usize; n + 1];
    for &(l, _) in adj {
        pred_ptr[l as usize + 1] += 1;
    }
    for i in 0..n {
        pred_ptr[i + 1] += pred_ptr[i];
    }
    let mut fill = pred_ptr.clone();
    let mut pred = vec![(0u32, 0.0f64); adj.len()];
    for i in 0..n {
        for &(l, pg) in &adj[adj_ptr[i]..adj_ptr[i + 1]] {
            pred[fill[l as usize]] = (i as u32, pg);
            fill[l as usize] += 1;
        }
    }
    // Values are >= 0: order by their bits (a non-negative f64 orders like its bits).
    let mut w: Vec<f64> = rewards.iter().map(|&r| r.max(0.0)).collect();
    let mut heap: BinaryHeap<(u64, u32)> = (0..n)
        .filter(|&i| w[i] > 0.0)
        .map(|i| (w[i].to_bits(), i as u32))
        .collect();
    let mut done = vec![false; n];
    while let Some((bits, i)) = heap.pop() {
        let i = i as usize;
        if done[i] || f64::from_bits(bits) < w[i] {
            continue;
        }
        done[i] = true;
        for &(u, pg) in &pred[pred_ptr[i]..pred_ptr[i + 1]] {
            let c = pg * w[i];
            if c > w[u as usize] + 1e-12 && !done[u as usize] {
                w[u as usize] = c;
                heap.push((c.to_bits(), u));
            }
        }
    }
    (0..n)
        .map(|i| {
            adj[adj_ptr[i]..adj_ptr[i + 1]]
                .iter()
                .map(|&(l, pg)| pg * w[l as usize])
                .fold(0.0, f64::max)
        })
        .collect()
}

/// `R(s)`: Dirichlet novelty of the state's observation column (an imagined state's
/// scaled by its seen-floor share, [`PlanView::seen_gain`]) plus the goal utility.
pub(crate) fn state_reward(m: &PlanView, s: StateId) -> f64 {
    state_reward_with(m, s, true)
}

/// `R(s)`, with the seen-floor share of an imagined state's novelty (`seen`) or without
/// it (the share is 1 for every state when the seen floor is off).
pub(crate) fn state_reward_with(m: &PlanView, s: StateId, seen: bool) -> f64 {
    let p = &m.params;
    let mut novelty = 1.0 / (2.0 * (m.obs.total(s) + p.alpha0));
    if seen && !m.visited[s as usize] {
        novelty *= f64::from(m.seen_gain.get(s as usize).copied().unwrap_or(1.0));
    }
    novelty + utility(m, s)
}

/// Utility of being at `s` under the goal, relative to a state that predicts nothing.
pub(crate) fn utility(m: &PlanView, s: StateId) -> f64 {
    let Some(goal) = m.goal else {
        return 0.0;
    };
    let p = &m.params;
    let n = m.obs.n_obs() as f64;
    let log_odds = (p.goal_preference / (1.0 - p.goal_preference)).ln();
    let mut u = 0.0;
    // With a pose, the preferred view counts only there: the preference is the view at
    // that place (a lookalike elsewhere is not the goal).
    let near = goal.pose.map_or(1.0, |[x, y, r]| {
        let d2 = (m.poses[s as usize] - nalgebra::Vector2::new(x, y)).norm_squared();
        (-d2 / (2.0 * r * r)).exp()
    });
    if let Some(g) = goal.observation {
        // Σ_o P(o|s) ln C(o), with C(g) = goal_preference and the rest spread evenly,
        // minus the same for a uniform P(o|s).
        let slope = log_odds + (n - 1.0).max(1.0).ln();
        u += (m.obs.likelihood(g, s) - 1.0 / n) * slope * near;
    }
    if let Some([x, y, r]) = goal.pose {
        let d2 = (m.poses[s as usize] - nalgebra::Vector2::new(x, y)).norm_squared();
        u += (log_odds + 2.0 - d2 / (2.0 * r * r)).max(0.0);
    }
    p.utility_weight * u
}

/// The agent's own verdict on exploration, with its terms.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExplorationStatus {
    /// Imagined states the search reached from the belief's states (by edges whose
    /// expected collision is finite), before it could stop: no farther state can beat
    /// the best one, or [`MAX_STATUS_SEARCH`] states were settled.
    pub reachable_imagined: u32,
    /// The reachable imagined state of lowest `G`, if any.
    pub best_state: Option<StateId>,
    /// Its `G = collision − information`, nats (`+inf` when there is none).
    pub best_g: f64,
    /// Expected collision along the cheapest way there: `Σ −ln(1 − P(c | u, a))` over its
    /// transitions (the planner's collision term), nats.
    pub collision: f64,
    /// Its information value `R(s)` (the planner's parameter information gain, plus the
    /// goal utility) times the probability that the move into it arrives, nats.
    pub information: f64,
    /// No reachable imagined state is worth its expected free energy (`best_g ≥ 0`), and
    /// the agent is not lost.
    pub complete: bool,
    /// The first heading of the cheapest way to [`Self::best_state`] from the state of
    /// the belief it starts at (`None` when the agent may already be there).
    pub way: Option<usize>,
}

/// States the exploration verdict settles at most per step. A map that has imagined
/// states but none worth its free energy within this many states of the agent is not
/// called complete (the verdict is undecided, so the agent keeps exploring); a map with
/// no imagined state left at all is complete without a search.
pub const MAX_STATUS_SEARCH: usize = MAX_REGION;

/// An upper bound of `R(s)` over every state: the novelty of a state with no
/// observation counts plus the largest utility the goal can give anywhere.
fn reward_bound(m: &PlanView) -> f64 {
    let p = &m.params;
    let novelty = 1.0 / (2.0 * p.alpha0);
    let Some(goal) = m.goal else {
        return novelty;
    };
    let n = m.obs.n_obs() as f64;
    let log_odds = (p.goal_preference / (1.0 - p.goal_preference)).ln();
    let mut u = 0.0;
    if goal.observation.is_some() {
        // |P(g|s) − 1/n| ≤ 1 and the nearness factor is at most 1.
        u += (log_odds + (n - 1.0).max(1.0).ln()).abs();
    }
    if goal.pose.is_some() {
        u += (log_odds + 2.0).max(0.0);
    }
    novelty + p.utility_weight.abs() * u
}

/// Dijkstra from the states of the belief (state `s` at cost `−ln Q(s)`) over the
/// strongest exit of every heading, edge
/// cost the expected collision of that action; every imagined state reached is scored
/// `G(s) = cost(s) − P(arrive | last move) · R(s)` (its information is gained only if the
/// move into it succeeds: a place behind a wall that every try failed to reach is worth
/// nothing, however novel). Costs only grow along the search and `R` is bounded
/// ([`reward_bound`]), so the search stops as soon as no farther state can have a lower
/// `G` than the best found: its cost stays near the agent's surroundings, not the map.
pub(crate) fn exploration_status(m: &PlanView) -> ExplorationStatus {
    let mut out = ExplorationStatus {
        reachable_imagined: 0,
        best_state: None,
        best_g: f64::INFINITY,
        collision: f64::INFINITY,
        information: 0.0,
        complete: false,
        way: None,
    };
    if m.belief.argmax().is_none() {
        out.complete = !m.lost;
        return out;
    }
    // The search starts from every state the agent may be at, `s` at the cost
    // `−ln Q(s)` of not being there: a belief split between two overlapping places must
    // not hide the ways on from the one that is not the most likely. An imagined state of
    // the belief is a destination (at that cost) and a way on; the most likely state is
    // where the agent is, not a destination (it may believe it stands on a state it has
    // not marked visited yet).
    let (start, _) = m.belief.argmax().unwrap_or((0, 0.0));
    let support: rustc_hash::FxHashSet<StateId> = m.belief.entries().iter().map(|e| e.0).collect();
    // Nothing imagined anywhere (the agent's own place aside): nothing left to explore.
    let imagined_elsewhere = m
        .visited
        .iter()
        .enumerate()
        .any(|(s, &v)| !v && s != start as usize);
    if !imagined_elsewhere {
        out.complete = !m.lost;
        return out;
    }
    let r_max = reward_bound(m);
    let (mut dist, mut heap) = status_search_start(m);
    let mut settled = 0usize;
    let mut decided = false;
    while let Some(Reverse((bits, u))) = heap.pop() {
        let d = f64::from_bits(bits);
        let Some(&(best, p_in, first)) = dist.get(&u) else {
            continue;
        };
        if d > best {
            continue;
        }
        // Every state left costs at least `d`, so its `G` is at least `d − R_max`.
        if d - r_max >= out.best_g.min(0.0) {
            decided = true;
            break;
        }
        settled += 1;
        if settled > MAX_STATUS_SEARCH {
            break;
        }
        if u != start && !m.visited[u as usize] {
            out.reachable_imagined += 1;
            let r = state_reward_with(m, u, m.params.seen_floor.verdict_scaled) * p_in;
            let g = d - r;
            if g < out.best_g {
                (out.best_state, out.best_g, out.collision, out.information) = (Some(u), g, d, r);
                out.way = (first != NO_HEADING).then_some(usize::from(first));
            }
            // An imagined state is a destination: the way on is not known yet (unless
            // the agent may be there).
            if !support.contains(&u) {
                continue;
            }
        }
        relax_exits(m, u, d, first, &mut dist, &mut heap);
    }
    // An exhausted heap is decided too: every reachable state was scored.
    decided |= heap.is_empty();
    out.complete = !m.lost && out.best_g >= 0.0 && decided;
    out
}

/// Per state: the cost of the cheapest way there, the probability that the last move
/// of that way arrives (an imagined state's information is gained only if the move into
/// it succeeds; 1 for the belief's own states), and the way's first heading
/// ([`NO_HEADING`] for the belief's own states).
type StatusDist = FxHashMap<StateId, (f64, f64, u8)>;
/// The first heading of a way that has no move yet.
const NO_HEADING: u8 = u8::MAX;
/// The search's queue: costs are >= 0, ordered by their bits (a non-negative f64 orders
/// like its bits).
type StatusHeap = BinaryHeap<Reverse<(u64, StateId)>>;

/// The status search's start: every state of the belief, `s` at the cost `−ln Q(s)`.
fn status_search_start(m: &PlanView) -> (StatusDist, StatusHeap) {
    let mut dist: StatusDist = FxHashMap::default();
    let mut heap = BinaryHeap::new();
    for &(s, q) in m.belief.entries() {
        let d = (-q.max(1e-300).ln()).max(0.0);
        dist.insert(s, (d, 1.0, NO_HEADING));
        heap.push(Reverse((d.to_bits(), s)));
    }
    (dist, heap)
}

/// Relaxes the strongest exit of every heading from `u` (reached at cost `d` by a way
/// whose first heading is `first`), edge cost the expected collision of that action.
fn relax_exits(
    m: &PlanView,
    u: StateId,
    d: f64,
    first: u8,
    dist: &mut StatusDist,
    heap: &mut StatusHeap,
) {
    for (k, t) in m.trans.iter().enumerate() {
        let mut best: Option<(StateId, f64)> = None;
        t.for_each_successor(u, |to, p| {
            if to != u && best.is_none_or(|b| p > b.1) {
                best = Some((to, p));
            }
        });
        let Some((to, _)) = best else { continue };
        let p_arrive = 1.0 - t.prob(u, u).min(MAX_P_COLLISION);
        let nd = d - p_arrive.ln();
        if dist.get(&to).is_none_or(|&(old, _, _)| nd < old) {
            let first = if first == NO_HEADING { k as u8 } else { first };
            dist.insert(to, (nd, p_arrive, first));
            heap.push(Reverse((nd.to_bits(), to)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The definition: Gauss–Seidel sweeps of `V(s) = max pγ · max(R(l), V(l))` until
    /// nothing changes.
    fn swept(adj_ptr: &[usize], adj: &[(u32, f64)], rewards: &[f64]) -> Vec<f64> {
        let n = rewards.len();
        let mut v = vec![0.0f64; n];
        loop {
            let mut changed = false;
            for i in 0..n {
                for &(l, pg) in &adj[adj_ptr[i]..adj_ptr[i + 1]] {
                    let c = pg * rewards[l as usize].max(v[l as usize]);
                    if c > v[i] + 1e-12 {
                        v[i] = c;
                        changed = true;
                    }
                }
            }
            if !changed {
                return v;
            }
        }
    }

    fn graph() -> impl Strategy<Value = (Vec<usize>, Vec<(u32, f64)>, Vec<f64>)> {
        (1usize..40).prop_flat_map(|n| {
            (
                proptest::collection::vec(
                    proptest::collection::vec((0..n as u32, 0.05f64..0.99), 0..5),
                    n,
                ),
                proptest::collection::vec(-1.0f64..5.0, n),
            )
                .prop_map(|(lists, rewards)| {
                    let mut ptr = vec![0usize];
                    let mut adj = Vec::new();
                    for (i, l) in lists.into_iter().enumerate() {
                        adj.extend(l.into_iter().filter(|&(to, _)| to as usize != i));
                        ptr.push(adj.len());
                    }
                    (ptr, adj, rewards)
                })
        })
    }

    proptest! {
        #[test]
        fn best_reachable_value_is_the_swept_fixed_point((ptr, adj, rewards) in graph()) {
            let fast = best_reachable_value(&ptr, &adj, &rewards);
            let slow = swept(&ptr, &adj, &rewards);
            for (i, (a, b)) in fast.iter().zip(&slow).enumerate() {
                prop_assert!((a - b).abs() <= 1e-9, "state {}: {} vs {}", i, a, b);
            }
        }
    }

    /// At the root STAY is worth `r + γ V(root)`: with an imagined state ahead and no
    /// goal the agent goes, and STAY is reported at exactly `γ` times the best move's value
    /// (its own simulated subtree, "stay, then go", carries sampling noise that let it
    /// outbid going); with nothing left to gain anywhere it stays.
    #[test]
    fn stay_is_worth_the_discounted_best_move_and_chosen_only_when_nothing_is_worth_more() {
        use crate::core::model::{Model, StateStatus};
        let mut m = Model::new(aifnav_config::ModelParams::default(), 3).unwrap();
        let a = m.add_state([0.0, 0.0], StateStatus::Visited);
        m.observe(a, 0, 5.0);
        let b = m.add_state([1.0, 0.0], StateStatus::Imagined);
        m.link(a, 0, b, 0.0);
        m.place_at(a);
        let (action, children) = plan(&m.plan_view());
        assert_eq!(action, Action::Heading(0), "{children:?}");
        let go = children
            .iter()
            .find(|c| c.action == Action::Heading(0))
            .unwrap();
        let stay = children.iter().find(|c| c.action == Action::Stay).unwrap();
        assert!(go.value > 0.0, "{children:?}");
        assert!(
            (stay.value - m.params.gamma * go.value).abs() < 1e-12,
            "{children:?}"
        );
        // Nothing imagined, no goal: every move costs its collision risk and gains
        // (almost) nothing, so the agent stays.
        m.mark_visited(b);
        m.observe(b, 1, 50.0);
        m.observe(a, 0, 50.0);
        let (action, children) = plan(&m.plan_view());
        assert_eq!(action, Action::Stay, "{children:?}");
    }

    #[test]
    fn the_verdict_searches_from_every_state_of_a_split_belief() {
        use crate::core::model::{Model, StateStatus};
        let params = aifnav_config::ModelParams::default();
        let mut m = Model::new(params, 1).unwrap();
        // A (visited) and B (imagined, but long believed: its novelty is spent) overlap;
        // the way on from B leads to C (visited) and to D, a fresh imagined place.
        let a = m.add_state([0.0, 0.0], StateStatus::Visited);
        let b = m.add_state([0.2, 0.0], StateStatus::Imagined);
        let c = m.add_state([0.8, 0.0], StateStatus::Visited);
        let d = m.add_state([1.4, 0.0], StateStatus::Imagined);
        m.observe(a, 0, 50.0);
        m.observe(b, 0, 50.0);
        m.observe(c, 1, 50.0);
        m.link(a, 0, b, 5.0);
        m.link(b, 0, c, 5.0);
        m.link(c, 0, d, 5.0);
        m.belief = crate::core::belief::Belief::from_weights(vec![(a, 0.55), (b, 0.45)]);
        let st = exploration_status(&m.plan_view());
        assert!(!st.complete, "{st:?}");
        assert_eq!(st.best_state, Some(d), "{st:?}");
        assert!(st.best_g < -2.0, "{st:?}");
    }

    #[test]
    fn a_chain_discounts_the_far_reward_once_per_transition() {
        // 0 → 1 → 2 → 3, reward 4 at the end; 3 → 0 closes a loop, so 3 sees its own
        // reward again only four transitions later.
        let ptr = [0, 1, 2, 3, 4];
        let adj = [(1, 0.5), (2, 0.5), (3, 0.5), (0, 0.5)];
        let v = best_reachable_value(&ptr, &adj, &[0.0, 0.0, 0.0, 4.0]);
        assert_eq!(v, vec![0.5, 1.0, 2.0, 0.25]);
    }
}
