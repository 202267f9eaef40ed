//! The observation model A_o: sparse Dirichlet counts `a[o, s]`, one short list per state.
//!
//! `P(o | s) = (a[o,s] + α0/n_o) / (Σ_o a[o,s] + α0)`: the prior's total concentration is
//! α0, spread evenly over the `n_o` known observations, so a state never visited is exactly
//! uniform and costs no memory. (A per-id prior of α0 would put α0·n_o pseudo-counts in
//! every column: with thousands of views it drowns the learnt counts and no place is ever
//! recognised; SPEC §2 is followed in spirit, not in that detail.)

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct ObsColumn {
    /// (observation, count), sorted by observation.
    pub entries: Vec<(u32, f32)>,
    pub total: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ObservationModel {
    pub cols: Vec<ObsColumn>,
    /// Number of known observation ids (at least 2).
    n_obs: u32,
    /// Inverted index: observation -> states that have counts for it.
    by_obs: Vec<Vec<u32>>,
    alpha0: f64,
}

impl ObservationModel {
    pub fn new(alpha0: f64) -> Self {
        Self {
            cols: Vec::new(),
            n_obs: 2,
            by_obs: Vec::new(),
            alpha0,
        }
    }

    pub fn from_columns(alpha0: f64, cols: Vec<ObsColumn>, n_obs: u32) -> Self {
        let mut m = Self {
            cols,
            n_obs: n_obs.max(2),
            by_obs: Vec::new(),
            alpha0,
        };
        m.by_obs = vec![Vec::new(); m.n_obs as usize];
        for (s, c) in m.cols.iter().enumerate() {
            for &(o, _) in &c.entries {
                m.by_obs[o as usize].push(s as u32);
            }
        }
        m
    }

    pub fn n_obs(&self) -> u32 {
        self.n_obs
    }

    /// Room for `states` more columns and `observations` more ids.
    pub fn reserve(&mut self, states: usize, observations: usize) {
        self.cols.reserve(states);
        self.by_obs.reserve(observations);
    }

    pub fn push_state(&mut self) {
        self.cols.push(ObsColumn::default());
    }

    /// Makes `o` a known observation id.
    pub fn ensure_obs(&mut self, o: u32) {
        if o + 1 > self.n_obs {
            self.n_obs = o + 1;
        }
        if self.by_obs.len() < self.n_obs as usize {
            self.by_obs.resize(self.n_obs as usize, Vec::new());
        }
    }

    /// `P(o | s)`.
    pub fn likelihood(&self, o: u32, s: u32) -> f64 {
        let c = &self.cols[s as usize];
        let a = c
            .entries
            .binary_search_by_key(&o, |e| e.0)
            .map(|i| c.entries[i].1 as f64)
            .unwrap_or(0.0);
        (a + self.alpha0 / self.n_obs as f64) / (c.total + self.alpha0)
    }

    /// The learnt count total of state `s` (0 for a state never visited).
    pub fn total(&self, s: u32) -> f64 {
        self.cols[s as usize].total
    }

    /// The observation most often seen at `s`, if any.
    pub fn dominant(&self, s: u32) -> Option<u32> {
        self.cols[s as usize]
            .entries
            .iter()
            .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))
            .map(|e| e.0)
    }

    /// States that have counts for `o`.
    pub fn states_with(&self, o: u32) -> &[u32] {
        self.by_obs
            .get(o as usize)
            .map(|v| v.as_slice())
            .unwrap_or(&[])
    }

    /// `a[o, s] += amount`.
    pub fn learn(&mut self, o: u32, s: u32, amount: f64) {
        self.ensure_obs(o);
        let c = &mut self.cols[s as usize];
        match c.entries.binary_search_by_key(&o, |e| e.0) {
            Ok(i) => c.entries[i].1 += amount as f32,
            Err(i) => {
                c.entries.insert(i, (o, amount as f32));
                self.by_obs[o as usize].push(s);
            }
        }
        c.total += amount;
    }

    /// Entropy of `P(· | s)`, nats.
    pub fn entropy(&self, s: u32) -> f64 {
        let c = &self.cols[s as usize];
        let n = self.n_obs as f64;
        let z = c.total + self.alpha0;
        let base = self.alpha0 / n / z;
        let mut h = -(n - c.entries.len() as f64) * xlnx(base);
        for &(_, a) in &c.entries {
            h -= xlnx(a as f64 / z + base);
        }
        h
    }

    /// Mutual information between state and observation under the belief `q`:
    /// `H[Σ q(s) P(o|s)] − Σ q(s) H[P(o|s)]`.
    pub fn information_gain(&self, q: &[(u32, f64)]) -> f64 {
        if q.len() <= 1 {
            return 0.0;
        }
        let n = self.n_obs as f64;
        let mut base = 0.0;
        let mut cond = 0.0;
        let mut explicit: Vec<(u32, f64)> = Vec::new();
        for &(s, w) in q {
            let c = &self.cols[s as usize];
            let z = c.total + self.alpha0;
            base += w * self.alpha0 / n / z;
            cond += w * self.entropy(s);
            for &(o, a) in &c.entries {
                explicit.push((o, w * a as f64 / z));
            }
        }
        explicit.sort_unstable_by_key(|e| e.0);
        let mut h = 0.0;
        let mut k = 0usize;
        let mut i = 0;
        while i < explicit.len() {
            let o = explicit[i].0;
            let mut p = base;
            while i < explicit.len() && explicit[i].0 == o {
                p += explicit[i].1;
                i += 1;
            }
            h -= xlnx(p);
            k += 1;
        }
        h -= (n - k as f64) * xlnx(base);
        (h - cond).max(0.0)
    }

    pub fn heap_bytes(&self) -> usize {
        self.cols.capacity() * std::mem::size_of::<ObsColumn>()
            + self
                .cols
                .iter()
                .map(|c| c.entries.capacity() * 8)
                .sum::<usize>()
            + self
                .by_obs
                .iter()
                .map(|v| v.capacity() * 4 + 24)
                .sum::<usize>()
    }
}

fn xlnx(x: f64) -> f64 {
    if x > 0.0 { x * x.ln() } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn new_state_is_uniform_and_learning_concentrates() {
        let mut m = ObservationModel::new(0.1);
        m.push_state();
        m.ensure_obs(9);
        let sum: f64 = (0..10).map(|o| m.likelihood(o, 0)).sum();
        assert!((sum - 1.0).abs() < 1e-12);
        assert!((m.likelihood(3, 0) - 0.1).abs() < 1e-12);
        assert!((m.entropy(0) - 10f64.ln()).abs() < 1e-9);
        m.learn(3, 0, 5.0);
        let sum: f64 = (0..10).map(|o| m.likelihood(o, 0)).sum();
        assert!((sum - 1.0).abs() < 1e-9);
        assert!(m.likelihood(3, 0) > 0.97);
        assert_eq!(m.states_with(3), &[0]);
        assert!(m.entropy(0) < 0.3);
    }

    #[test]
    fn information_gain_of_a_split_belief() {
        let mut m = ObservationModel::new(0.1);
        m.push_state();
        m.push_state();
        m.learn(0, 0, 5.0);
        m.learn(1, 1, 5.0);
        // Two states that predict different observations: about ln 2 to gain.
        let ig = m.information_gain(&[(0, 0.5), (1, 0.5)]);
        assert!(ig > 0.5 && ig <= 2f64.ln() + 1e-9, "{ig}");
        // A point belief has nothing to gain.
        assert_eq!(m.information_gain(&[(0, 1.0)]), 0.0);
    }
}
