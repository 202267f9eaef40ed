//! The transition model B: Dirichlet counts `b_a[s', s]`, one sparse column-major matrix
//! per heading (STAY is the identity and is never stored).
//!
//! Each action's counts live in faer's CSC layout with per-column slack (`col_ptr` +
//! `col_nnz`): a column holds only its candidate successors (the neighbour(s) in that
//! heading and the state itself, "blocked"), kept sorted. Updating a count is in place;
//! adding a state appends a column; linking a new neighbour fills a free slot, and only a
//! column without one triggers a rebuild of that action's arrays. An empty column means
//! "no known successor": `P(s | s, a) = 1`. The arrays are borrowed as a
//! [`faer::sparse::SparseColMatRef`] for dense products (global relocalisation).

use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use serde::{Deserialize, Serialize};

/// What the lidar last said about a column (growth applies predicted evidence only when
/// this changes, so seeing the same corridor a hundred times is not a hundred pieces of
/// evidence, and a block the lidar cannot see is not erased by it).
pub(crate) const VERDICT_UNKNOWN: u8 = 0;
pub(crate) const VERDICT_FREE: u8 = 1;
pub(crate) const VERDICT_BLOCKED: u8 = 2;

/// Slots reserved in a new column (neighbour + self).
const INITIAL_CAPACITY: u32 = 2;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct ActionCounts {
    col_ptr: Vec<u32>,
    col_nnz: Vec<u32>,
    row_idx: Vec<u32>,
    val: Vec<f64>,
    #[serde(skip)]
    col_sum: Vec<f64>,
    pub verdict: Vec<u8>,
    /// Columns whose successors or probabilities changed since the last
    /// [`Self::take_touched`] (for the model's successor cache).
    #[serde(skip)]
    touched: Touched,
}

/// Columns changed since they were last taken: bookkeeping for a derived cache, not part
/// of the counts, so two `ActionCounts` with the same counts are equal whatever they hold.
#[derive(Debug, Clone, Default)]
struct Touched(Vec<u32>);

impl PartialEq for Touched {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl ActionCounts {
    pub fn new() -> Self {
        Self {
            col_ptr: vec![0],
            col_nnz: Vec::new(),
            row_idx: Vec::new(),
            val: Vec::new(),
            col_sum: Vec::new(),
            verdict: Vec::new(),
            touched: Touched::default(),
        }
    }

    pub fn ncols(&self) -> usize {
        self.col_nnz.len()
    }

    /// Recomputes the cached column sums (after deserialisation); a column whose sum
    /// changes (in its last bits: the kept sum is updated entry by entry) is touched.
    pub fn recompute_sums(&mut self) {
        let n = self.ncols();
        self.col_sum.resize(n, f64::NAN);
        for j in 0..n {
            let sum: f64 = self.column(j as u32).1.iter().sum();
            if sum.to_bits() != self.col_sum[j].to_bits() {
                self.col_sum[j] = sum;
                self.touched.0.push(j as u32);
            }
        }
    }

    /// The columns changed (counts, successors or sums) since the last call, in the
    /// order they changed, perhaps repeated; `into` is cleared first.
    pub fn take_touched(&mut self, into: &mut Vec<u32>) {
        into.clear();
        std::mem::swap(into, &mut self.touched.0);
    }

    /// Whether no column changed since the last [`Self::take_touched`].
    pub fn untouched(&self) -> bool {
        self.touched.0.is_empty()
    }

    /// Checks the structural invariants (for restored snapshots).
    pub fn check(&self, n: usize, b_min: f64) -> Result<(), String> {
        if self.col_nnz.len() != n || self.col_ptr.len() != n + 1 || self.verdict.len() != n {
            return Err(format!("column count differs from the {n} states"));
        }
        if self.row_idx.len() != self.val.len()
            || *self.col_ptr.last().unwrap() as usize > self.row_idx.len()
        {
            return Err("array lengths disagree".into());
        }
        for j in 0..n {
            let (a, b) = (self.col_ptr[j], self.col_ptr[j + 1]);
            if a > b || self.col_nnz[j] > b - a {
                return Err(format!("column {j} overflows its slots"));
            }
            let (rows, vals) = self.column(j as u32);
            if rows.windows(2).any(|w| w[0] >= w[1]) || rows.iter().any(|&r| r as usize >= n) {
                return Err(format!("column {j} has unsorted or out-of-range rows"));
            }
            if vals.iter().any(|v| !v.is_finite() || *v < b_min * 0.999) {
                return Err(format!(
                    "column {j} has a count below the floor or not finite"
                ));
            }
        }
        Ok(())
    }

    /// The sum of each column's counts (kept up to date; see [`Self::recompute_sums`]).
    #[cfg(test)]
    pub fn col_sums(&self) -> &[f64] {
        &self.col_sum
    }

    /// Room for `columns` more columns of the initial capacity.
    pub fn reserve(&mut self, columns: usize) {
        let entries = columns * INITIAL_CAPACITY as usize;
        self.col_ptr.reserve(columns);
        self.col_nnz.reserve(columns);
        self.row_idx.reserve(entries);
        self.val.reserve(entries);
        self.col_sum.reserve(columns);
        self.verdict.reserve(columns);
    }

    /// Appends an empty column for a new state.
    pub fn push_column(&mut self) {
        let end = *self.col_ptr.last().unwrap();
        self.col_ptr.push(end + INITIAL_CAPACITY);
        self.row_idx.resize((end + INITIAL_CAPACITY) as usize, 0);
        self.val.resize((end + INITIAL_CAPACITY) as usize, 0.0);
        self.col_nnz.push(0);
        self.col_sum.push(0.0);
        self.verdict.push(VERDICT_UNKNOWN);
        self.touched.0.push(self.col_nnz.len() as u32 - 1);
    }

    /// Rows and counts of column `s`.
    pub fn column(&self, s: u32) -> (&[u32], &[f64]) {
        let j = s as usize;
        let a = self.col_ptr[j] as usize;
        let e = a + self.col_nnz[j] as usize;
        (&self.row_idx[a..e], &self.val[a..e])
    }

    /// `P(s' | s, a)`.
    pub fn prob(&self, s: u32, to: u32) -> f64 {
        let (rows, vals) = self.column(s);
        if rows.is_empty() {
            return if to == s { 1.0 } else { 0.0 };
        }
        match rows.binary_search(&to) {
            Ok(i) => vals[i] / self.col_sum[s as usize],
            Err(_) => 0.0,
        }
    }

    /// Calls `f(s', P(s'|s,a))` for every successor of `s`, the state itself included.
    #[inline]
    pub fn for_each_successor(&self, s: u32, mut f: impl FnMut(u32, f64)) {
        let (rows, vals) = self.column(s);
        if rows.is_empty() {
            f(s, 1.0);
            return;
        }
        let z = self.col_sum[s as usize];
        for (&r, &v) in rows.iter().zip(vals) {
            f(r, v / z);
        }
    }

    /// `B_a q` for a sparse belief `q`: every successor `s'` of every `(s, q(s))` with
    /// weight `q(s)·P(s'|s,a)`, in order, not merged.
    pub fn predict_sparse(&self, q: &[(u32, f64)]) -> Vec<(u32, f64)> {
        let mut out = Vec::with_capacity(q.len() * 3);
        for &(s, p) in q {
            self.for_each_successor(s, |to, pt| out.push((to, p * pt)));
        }
        out
    }

    /// True if `s` has any successor other than itself.
    pub fn has_exit(&self, s: u32) -> bool {
        self.column(s).0.iter().any(|&r| r != s)
    }

    fn slot(&self, s: u32, to: u32) -> Result<usize, usize> {
        let j = s as usize;
        let a = self.col_ptr[j] as usize;
        let (rows, _) = self.column(s);
        rows.binary_search(&to).map(|i| a + i).map_err(|i| a + i)
    }

    /// Inserts `(to, count)` in column `s` if absent; returns whether it was inserted.
    fn insert(&mut self, s: u32, to: u32, count: f64) -> bool {
        let pos = match self.slot(s, to) {
            Ok(_) => return false,
            Err(p) => p,
        };
        let j = s as usize;
        let cap = self.col_ptr[j + 1] - self.col_ptr[j];
        if self.col_nnz[j] == cap {
            self.grow_column(j, cap.max(1) * 2);
            return self.insert(s, to, count);
        }
        let end = (self.col_ptr[j] + self.col_nnz[j]) as usize;
        self.row_idx.copy_within(pos..end, pos + 1);
        self.val.copy_within(pos..end, pos + 1);
        self.row_idx[pos] = to;
        self.val[pos] = count;
        self.col_nnz[j] += 1;
        self.col_sum[j] += count;
        true
    }

    /// Rebuilds the arrays with column `j` given `new_cap` slots.
    fn grow_column(&mut self, j: usize, new_cap: u32) {
        let n = self.ncols();
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::with_capacity(self.row_idx.len() + new_cap as usize);
        let mut val = Vec::with_capacity(row_idx.capacity());
        col_ptr.push(0u32);
        for c in 0..n {
            let cap = if c == j {
                new_cap
            } else {
                self.col_ptr[c + 1] - self.col_ptr[c]
            };
            let (rows, vals) = self.column(c as u32);
            row_idx.extend_from_slice(rows);
            val.extend_from_slice(vals);
            let pad = cap as usize - rows.len();
            row_idx.extend(std::iter::repeat_n(0, pad));
            val.extend(std::iter::repeat_n(0.0, pad));
            col_ptr.push(row_idx.len() as u32);
        }
        self.col_ptr = col_ptr;
        self.row_idx = row_idx;
        self.val = val;
    }

    /// Makes `to` a candidate successor of `s` with the prior counts (neighbour `pn`,
    /// self `ps`); existing entries are left as they are.
    pub fn link(&mut self, s: u32, to: u32, pn: f64, ps: f64) {
        self.touched.0.push(s);
        if to != s {
            self.insert(s, to, pn);
        }
        self.insert(s, s, ps);
    }

    /// `b[to, s] += delta`, floored at `b_min`; a column whose total would exceed
    /// `b_max` is scaled down to it (entries still floored). The entry must exist (see
    /// [`Self::link`]).
    pub fn add(&mut self, s: u32, to: u32, delta: f64, b_min: f64, b_max: f64) {
        if let Ok(i) = self.slot(s, to) {
            self.touched.0.push(s);
            let old = self.val[i];
            let new = (old + delta).max(b_min);
            self.val[i] = new;
            let j = s as usize;
            self.col_sum[j] += new - old;
            if self.col_sum[j] > b_max {
                let f = b_max / self.col_sum[j];
                let a = self.col_ptr[j] as usize;
                let e = a + self.col_nnz[j] as usize;
                let mut sum = 0.0;
                for v in &mut self.val[a..e] {
                    *v = (*v * f).max(b_min);
                    sum += *v;
                }
                self.col_sum[j] = sum;
            }
        }
    }

    /// Borrowed as a faer CSC matrix (`n × n`, counts).
    pub fn as_faer(&self) -> SparseColMatRef<'_, u32, f64> {
        let n = self.ncols();
        let sym = SymbolicSparseColMatRef::new_checked(
            n,
            n,
            &self.col_ptr,
            Some(&self.col_nnz),
            &self.row_idx,
        );
        SparseColMatRef::new(sym, &self.val)
    }

    /// Stored entries (for memory accounting).
    pub fn heap_bytes(&self) -> usize {
        self.col_ptr.capacity() * 4
            + self.col_nnz.capacity() * 4
            + self.row_idx.capacity() * 4
            + self.val.capacity() * 8
            + self.col_sum.capacity() * 8
            + self.verdict.capacity()
    }
}

/// Dense product `y = P_a x` (column-normalised B_a times a dense vector) through faer:
/// `y = B_a (x ⊘ colsum)`, plus `x` itself for the columns without entries.
pub(crate) fn dense_predict(b: &ActionCounts, x: &[f64]) -> Vec<f64> {
    use faer::{Accum, Par};
    let n = b.ncols();
    let mut scaled = faer::Col::<f64>::zeros(n);
    let mut y = faer::Col::<f64>::zeros(n);
    let mut empty_mass = vec![0.0; n];
    for j in 0..n {
        let z = b.col_sum[j];
        if b.col_nnz[j] == 0 || z <= 0.0 {
            empty_mass[j] = x[j];
        } else {
            scaled[j] = x[j] / z;
        }
    }
    faer::sparse::linalg::matmul::sparse_dense_matmul(
        y.as_mat_mut(),
        Accum::Replace,
        b.as_faer(),
        scaled.as_mat(),
        1.0,
        Par::Seq,
    );
    (0..n).map(|i| y[i] + empty_mass[i]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_add_and_overflow_rebuild() {
        let mut b = ActionCounts::new();
        for _ in 0..4 {
            b.push_column();
        }
        assert_eq!(b.prob(0, 0), 1.0);
        b.link(0, 1, 1.0, 1.0);
        assert!((b.prob(0, 1) - 0.5).abs() < 1e-12);
        b.add(0, 1, 7.0, 0.05, 30.0);
        assert!((b.prob(0, 1) - 8.0 / 9.0).abs() < 1e-12);
        // A third entry overflows the two slots and rebuilds the arrays.
        b.link(0, 2, 1.0, 1.0);
        b.link(3, 2, 1.0, 1.0);
        assert!((b.prob(0, 1) - 8.0 / 10.0).abs() < 1e-12);
        assert!((b.prob(0, 2) - 0.1).abs() < 1e-12);
        assert!((b.prob(3, 2) - 0.5).abs() < 1e-12);
        b.add(0, 1, -100.0, 0.05, 30.0);
        assert!((b.prob(0, 1) - 0.05 / 2.05).abs() < 1e-12);
        b.check(4, 0.05).unwrap();
    }

    #[test]
    fn column_total_is_capped() {
        let mut b = ActionCounts::new();
        b.push_column();
        b.push_column();
        b.link(0, 1, 1.0, 1.0);
        for _ in 0..20 {
            b.add(0, 1, 7.0, 0.05, 30.0);
        }
        let (_, vals) = b.column(0);
        let total: f64 = vals.iter().sum();
        assert!((29.9..=30.1).contains(&total), "{total}");
        // Still plastic: four failures turn a near-certain edge below 0.2.
        for _ in 0..4 {
            b.add(0, 1, -7.0, 0.05, 30.0);
            b.add(0, 0, 7.0, 0.05, 30.0);
        }
        assert!(b.prob(0, 1) < 0.2, "{}", b.prob(0, 1));
    }

    #[test]
    fn dense_product_matches_columns() {
        let mut b = ActionCounts::new();
        for _ in 0..3 {
            b.push_column();
        }
        b.link(0, 1, 3.0, 1.0);
        b.link(1, 2, 1.0, 1.0);
        let y = dense_predict(&b, &[0.5, 0.25, 0.25]);
        assert!((y[0] - 0.125).abs() < 1e-12);
        assert!((y[1] - (0.375 + 0.125)).abs() < 1e-12);
        assert!((y[2] - (0.125 + 0.25)).abs() < 1e-12);
        assert!((y.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }
}
