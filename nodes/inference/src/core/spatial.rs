//! Uniform-grid spatial index over state poses: "which state is within r of this point?"
//! in time independent of the number of states.

use nalgebra::Vector2;
use rustc_hash::FxHashMap;

#[derive(Debug, Clone)]
pub(crate) struct SpatialIndex {
    cell: f64,
    cells: FxHashMap<(i32, i32), Vec<u32>>,
}

impl SpatialIndex {
    pub fn new(cell: f64) -> Self {
        Self {
            cell,
            cells: FxHashMap::default(),
        }
    }

    fn key(&self, p: Vector2<f64>) -> (i32, i32) {
        (
            (p.x / self.cell).floor() as i32,
            (p.y / self.cell).floor() as i32,
        )
    }

    /// Adds `id` at `p`. A cell keeps its ids in increasing order (whatever order they
    /// came or moved in), so an index rebuilt from the poses (a restored snapshot) visits
    /// the states in the order the live one does.
    pub fn insert(&mut self, id: u32, p: Vector2<f64>) {
        let k = self.key(p);
        let ids = self.cells.entry(k).or_default();
        if let Err(i) = ids.binary_search(&id) {
            ids.insert(i, id);
        }
    }

    /// Moves `id` from `from` to `to`.
    pub fn relocate(&mut self, id: u32, from: Vector2<f64>, to: Vector2<f64>) {
        let k = self.key(from);
        if let Some(ids) = self.cells.get_mut(&k) {
            ids.retain(|&i| i != id);
            if ids.is_empty() {
                self.cells.remove(&k);
            }
        }
        self.insert(id, to);
    }

    /// Calls `f(id)` for every state in the cells overlapping the disc (a superset of the
    /// states within `r`; the caller checks the distance).
    pub fn for_each_near(&self, p: Vector2<f64>, r: f64, mut f: impl FnMut(u32)) {
        let lo = self.key(p - Vector2::new(r, r));
        let hi = self.key(p + Vector2::new(r, r));
        for cx in lo.0..=hi.0 {
            for cy in lo.1..=hi.1 {
                if let Some(ids) = self.cells.get(&(cx, cy)) {
                    ids.iter().for_each(|&id| f(id));
                }
            }
        }
    }

    /// The nearest state within `r` of `p`, by the given pose lookup.
    pub fn nearest(
        &self,
        p: Vector2<f64>,
        r: f64,
        pose: impl Fn(u32) -> Vector2<f64>,
    ) -> Option<(u32, f64)> {
        let mut best: Option<(u32, f64)> = None;
        self.for_each_near(p, r, |id| {
            let d = (pose(id) - p).norm();
            if d <= r && best.is_none_or(|(bid, bd)| d < bd || (d == bd && id < bid)) {
                best = Some((id, d));
            }
        });
        best
    }

    pub fn heap_bytes(&self) -> usize {
        self.cells.capacity() * (std::mem::size_of::<((i32, i32), Vec<u32>)>() + 1)
            + self.cells.values().map(|v| v.capacity() * 4).sum::<usize>()
    }
}
