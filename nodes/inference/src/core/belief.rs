//! A sparse probability vector over states.

/// Sparse belief: `(state, probability)` pairs sorted by state, summing to 1.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Belief {
    entries: Vec<(u32, f64)>,
}

impl Belief {
    /// All mass on one state.
    pub fn point(s: u32) -> Self {
        Self {
            entries: vec![(s, 1.0)],
        }
    }

    /// From unsorted, possibly repeated, unnormalised weights. Non-finite and
    /// non-positive weights are dropped; returns an empty belief if nothing is left.
    pub fn from_weights(mut w: Vec<(u32, f64)>) -> Self {
        w.retain(|&(_, p)| p.is_finite() && p > 0.0);
        w.sort_unstable_by_key(|&(s, _)| s);
        let mut entries: Vec<(u32, f64)> = Vec::with_capacity(w.len());
        for (s, p) in w {
            match entries.last_mut() {
                Some((ls, lp)) if *ls == s => *lp += p,
                _ => entries.push((s, p)),
            }
        }
        let mut b = Self { entries };
        b.normalise();
        b
    }

    pub(crate) fn from_sorted_unchecked(entries: Vec<(u32, f64)>) -> Self {
        Self { entries }
    }

    /// Rescales to sum 1 (no-op on an empty belief).
    pub fn normalise(&mut self) {
        let z: f64 = self.entries.iter().map(|e| e.1).sum();
        if z > 0.0 && z.is_finite() {
            self.entries.iter_mut().for_each(|e| e.1 /= z);
        } else {
            self.entries.clear();
        }
    }

    /// Drops entries below `eps` and renormalises.
    pub fn prune(&mut self, eps: f64) {
        if self.entries.len() > 1 {
            self.entries.retain(|e| e.1 >= eps);
            self.normalise();
        }
    }

    /// Keeps at most `k` largest entries (ties by lower state id) and renormalises.
    pub fn truncate_top(&mut self, k: usize) {
        if self.entries.len() > k {
            self.entries
                .sort_unstable_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
            self.entries.truncate(k);
            self.entries.sort_unstable_by_key(|e| e.0);
            self.normalise();
        }
    }

    pub fn entries(&self) -> &[(u32, f64)] {
        &self.entries
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Probability of state `s`.
    pub fn get(&self, s: u32) -> f64 {
        self.entries
            .binary_search_by_key(&s, |e| e.0)
            .map(|i| self.entries[i].1)
            .unwrap_or(0.0)
    }

    /// Most likely state and its probability (ties by lower id).
    pub fn argmax(&self) -> Option<(u32, f64)> {
        self.entries
            .iter()
            .copied()
            .fold(None, |best: Option<(u32, f64)>, e| match best {
                Some(b) if b.1 >= e.1 => Some(b),
                _ => Some(e),
            })
    }

    /// The `k` most likely states, most likely first.
    pub fn top(&self, k: usize) -> Vec<(u32, f64)> {
        let mut v = self.entries.clone();
        v.sort_unstable_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        v.truncate(k);
        v
    }

    /// Sum of the probabilities (1 unless empty).
    pub fn total(&self) -> f64 {
        self.entries.iter().map(|e| e.1).sum()
    }
}
