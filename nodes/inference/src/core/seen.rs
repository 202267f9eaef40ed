//! The floor the lidar has seen: a coarse grid of unknown, free and occupied cells painted
//! from each step's free distances in the raw odometry frame, and the edge of the seen floor
//! near a place (free cells beside unknown ones; [`SeenFloorParams`]).
//!
//! An imagined place is worth what visiting it would reveal: a place on floor already
//! seen all round, with no edge of the seen floor near it, shows nothing new of the map.
//!
//! The grid lives in chunks of 16 × 16 cells, created as the lidar reaches them (about
//! 16 bytes per m² of floor seen at 0.25 m cells). A cell holds two saturating counts in one
//! byte, free in the low nibble and occupied in the high one: free wins (a cell once seen
//! free stays free, as a ray's end cell may be a wall seen from one side and floor seen from
//! the other), and a cell with neither count is unknown.
//!
//! [`SeenFloorParams`]: aifnav_config::SeenFloorParams

use nalgebra::Vector2;
use rustc_hash::FxHashMap;

const UNKNOWN: u8 = 0;
const FREE: u8 = 1;
const OCCUPIED: u8 = 2;
/// Cells per chunk side.
const CHUNK: i32 = 16;

/// The farthest a ray is painted, metres.
const MAX_RANGE: f64 = 30.0;
/// Cells in one chunk.
pub(crate) const CHUNK_CELLS: usize = (CHUNK * CHUNK) as usize;
/// Cells of one chunk, row by row.
pub(crate) type ChunkCells = [u8; CHUNK_CELLS];

/// The grid (see the module docs).
#[derive(Debug, Clone)]
pub(crate) struct SeenFloor {
    cell: f64,
    /// Chunk coordinates to their index in `cells`.
    chunks: FxHashMap<(i32, i32), u32>,
    /// Each chunk's key and cells, in the order they were created.
    keys: Vec<(i32, i32)>,
    cells: Vec<ChunkCells>,
    /// The chunk `set` wrote last (key, index).
    last: Option<((i32, i32), u32)>,
}

impl SeenFloor {
    /// An empty grid of cells `cell` metres wide.
    pub(crate) fn new(cell: f64) -> Self {
        Self {
            cell,
            chunks: FxHashMap::default(),
            keys: Vec::new(),
            cells: Vec::new(),
            last: None,
        }
    }

    /// The grid from its chunks, as [`Self::chunks`] lists them (each key once: a
    /// snapshot's are checked before a restore builds from them).
    pub(crate) fn from_chunks(cell: f64, chunks: Vec<((i32, i32), ChunkCells)>) -> Self {
        let mut g = Self::new(cell);
        for (i, (key, cells)) in chunks.into_iter().enumerate() {
            g.chunks.insert(key, i as u32);
            g.keys.push(key);
            g.cells.push(cells);
        }
        g
    }

    /// Every chunk's key and cells, in the order they were created.
    pub(crate) fn chunks(&self) -> impl Iterator<Item = ((i32, i32), &ChunkCells)> {
        self.keys.iter().copied().zip(&self.cells)
    }

    fn index(&self, p: Vector2<f64>) -> (i32, i32) {
        (
            (p.x / self.cell).floor() as i32,
            (p.y / self.cell).floor() as i32,
        )
    }

    /// Unknown, free or occupied, from a cell's two counts.
    fn state(v: u8) -> u8 {
        let (f, o) = (v & 15, v >> 4);
        if f == 0 && o == 0 {
            UNKNOWN
        } else if f > o {
            FREE
        } else {
            OCCUPIED
        }
    }

    /// For each centre, the edge cells within `r` (as [`Self::edge_near`] counts them),
    /// from one window of the grid around all the centres: the cells copied chunk by
    /// chunk, the edge marked once per cell, then row prefix sums.
    pub(crate) fn edge_counts(&self, centres: &[Vector2<f64>], r: f64) -> Vec<u32> {
        if centres.is_empty() {
            return Vec::new();
        }
        let k = (r / self.cell).ceil() as i32;
        let k2 = (r / self.cell).powi(2);
        let idx: Vec<(i32, i32)> = centres.iter().map(|&c| self.index(c)).collect();
        let x0 = idx.iter().map(|c| c.0).min().unwrap() - k - 1;
        let x1 = idx.iter().map(|c| c.0).max().unwrap() + k + 1;
        let y0 = idx.iter().map(|c| c.1).min().unwrap() - k - 1;
        let y1 = idx.iter().map(|c| c.1).max().unwrap() + k + 1;
        let (w, h) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
        let mut st = vec![UNKNOWN; w * h];
        for cy in y0.div_euclid(CHUNK)..=y1.div_euclid(CHUNK) {
            for cx in x0.div_euclid(CHUNK)..=x1.div_euclid(CHUNK) {
                let Some(&c) = self.chunks.get(&(cx, cy)) else {
                    continue;
                };
                let chunk = &self.cells[c as usize];
                for ly in 0..CHUNK {
                    let y = cy * CHUNK + ly;
                    if y < y0 || y > y1 {
                        continue;
                    }
                    for lx in 0..CHUNK {
                        let x = cx * CHUNK + lx;
                        if x < x0 || x > x1 {
                            continue;
                        }
                        st[(y - y0) as usize * w + (x - x0) as usize] =
                            Self::state(chunk[(ly * CHUNK + lx) as usize]);
                    }
                }
            }
        }
        // Row prefix sums of the edge: pre[y][x + 1] = edges in row y up to x.
        let mut pre = vec![0u32; (w + 1) * h];
        for y in 0..h {
            for x in 0..w {
                let at = |xx: i64, yy: i64| -> u8 {
                    if xx < 0 || yy < 0 || xx >= w as i64 || yy >= h as i64 {
                        UNKNOWN
                    } else {
                        st[yy as usize * w + xx as usize]
                    }
                };
                let (xi, yi) = (x as i64, y as i64);
                let e = st[y * w + x] == FREE
                    && (at(xi + 1, yi) == UNKNOWN
                        || at(xi - 1, yi) == UNKNOWN
                        || at(xi, yi + 1) == UNKNOWN
                        || at(xi, yi - 1) == UNKNOWN);
                pre[y * (w + 1) + x + 1] = pre[y * (w + 1) + x] + u32::from(e);
            }
        }
        // The disc's half-width per row, as `edge_near` tests membership.
        let half: Vec<i32> = (-k..=k)
            .map(|dy| {
                let mut dx = k;
                while dx >= 0 && f64::from(dx * dx + dy * dy) > k2 {
                    dx -= 1;
                }
                dx
            })
            .collect();
        idx.iter()
            .map(|&(cx, cy)| {
                let mut n = 0;
                for (i, dy) in (-k..=k).enumerate() {
                    let hw = half[i];
                    if hw < 0 {
                        continue;
                    }
                    let y = (cy + dy - y0) as usize;
                    let (a, b) = ((cx - hw - x0) as usize, (cx + hw - x0) as usize);
                    n += pre[y * (w + 1) + b + 1] - pre[y * (w + 1) + a];
                }
                n
            })
            .collect()
    }

    #[cfg(test)]
    fn get(&self, ix: i32, iy: i32) -> u8 {
        let key = (ix.div_euclid(CHUNK), iy.div_euclid(CHUNK));
        match self.chunks.get(&key) {
            Some(&c) => Self::state(
                self.cells[c as usize]
                    [(iy.rem_euclid(CHUNK) * CHUNK + ix.rem_euclid(CHUNK)) as usize],
            ),
            None => UNKNOWN,
        }
    }

    fn set(&mut self, ix: i32, iy: i32, v: u8) {
        let key = (ix.div_euclid(CHUNK), iy.div_euclid(CHUNK));
        let c = match self.last {
            Some((k, c)) if k == key => c,
            _ => {
                let next = self.cells.len() as u32;
                let c = *self.chunks.entry(key).or_insert(next);
                if c == next {
                    self.keys.push(key);
                    self.cells.push([UNKNOWN; (CHUNK * CHUNK) as usize]);
                }
                self.last = Some((key, c));
                c
            }
        };
        let cell = &mut self.cells[c as usize]
            [(iy.rem_euclid(CHUNK) * CHUNK + ix.rem_euclid(CHUNK)) as usize];
        let (mut f, mut o) = (*cell & 15, *cell >> 4);
        if v == FREE {
            f = (f + 1).min(15);
        } else {
            o = (o + 2).min(15);
        }
        // Free wins.
        if f > 0 {
            o = 0;
        }
        *cell = f | (o << 4);
    }

    /// Paints the rays of one step from `origin`: bearing `i` at `yaw + i·2π/n` (the
    /// grid's frame), free up to its free distance `free[i]` (at most `range`; the free
    /// distance is the clearance of a disc of radius `h`, so the disc's swept band is
    /// painted free), and a band `wall` deep beyond its end occupied when it is short of
    /// `range`; between two bearings, rays at the shorter of their two distances fill the
    /// gap.
    pub(crate) fn observe(
        &mut self,
        origin: Vector2<f64>,
        yaw: f64,
        free: &[f64],
        range: f64,
        h: f64,
        wall: f64,
    ) {
        let n = free.len();
        if n == 0 || !range.is_finite() || range <= 0.0 {
            return;
        }
        // A ray paints at most `MAX_RANGE` (a sensor claiming more would make a step's
        // painting unbounded); longer ones end there as if at the range, with no wall.
        let range = range.min(MAX_RANGE);
        let gap = std::f64::consts::TAU / n as f64 * range;
        let sub = ((gap / (2.0 * h).max(self.cell)).ceil() as usize).clamp(1, 16);
        let step = self.cell * 0.5;
        let lat: Vec<f64> = {
            let k = (h / step).floor() as i32;
            (-k..=k).map(|i| f64::from(i) * step).collect()
        };
        for i in 0..n {
            let d_i = free[i].min(range);
            let d_next = free[(i + 1) % n].min(range);
            for j in 0..sub {
                let d = if j == 0 { d_i } else { d_i.min(d_next) };
                let a = yaw + (i as f64 + j as f64 / sub as f64) * std::f64::consts::TAU / n as f64;
                let u = Vector2::new(a.cos(), a.sin());
                let v = Vector2::new(-u.y, u.x);
                // The disc swept free along the bearing: its centre to `d − h`.
                let mut t = 0.0;
                while t <= (d - h).max(0.0) {
                    for &l in &lat {
                        let (ix, iy) = self.index(origin + u * t + v * l);
                        self.set(ix, iy, FREE);
                    }
                    t += step;
                }
                let mut t = (d - h).max(0.0);
                while t <= d {
                    let (ix, iy) = self.index(origin + u * t);
                    self.set(ix, iy, FREE);
                    t += step;
                }
                if d < range - self.cell {
                    let mut t = d + step;
                    while t <= d + wall {
                        for &l in &lat {
                            let (ix, iy) = self.index(origin + u * t + v * l);
                            self.set(ix, iy, OCCUPIED);
                        }
                        t += step;
                    }
                }
            }
        }
    }

    /// The edge of the seen floor within `r` of `c`: free cells with an unknown
    /// neighbour (4-connected), cell by cell (what [`Self::edge_counts`] computes at once
    /// for many centres; the tests compare the two).
    #[cfg(test)]
    pub(crate) fn edge_near(&self, c: Vector2<f64>, r: f64) -> u32 {
        let (cx, cy) = self.index(c);
        let k = (r / self.cell).ceil() as i32;
        let k2 = (r / self.cell).powi(2);
        let mut count = 0;
        for dy in -k..=k {
            for dx in -k..=k {
                if f64::from(dx * dx + dy * dy) > k2 {
                    continue;
                }
                let (x, y) = (cx + dx, cy + dy);
                if self.get(x, y) != FREE {
                    continue;
                }
                if self.get(x + 1, y) == UNKNOWN
                    || self.get(x - 1, y) == UNKNOWN
                    || self.get(x, y + 1) == UNKNOWN
                    || self.get(x, y - 1) == UNKNOWN
                {
                    count += 1;
                }
            }
        }
        count
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const N: usize = 60;

    fn at(g: &SeenFloor, p: Vector2<f64>) -> u8 {
        let (x, y) = g.index(p);
        g.get(x, y)
    }

    /// A closed room: the floor within the rays is free, the band beyond them occupied,
    /// what lies behind the walls unknown; and no edge of the seen floor is left inside.
    #[test]
    fn a_closed_room_is_painted_free_inside_walls_with_no_edge() {
        let mut g = SeenFloor::new(0.25);
        g.observe(Vector2::zeros(), 0.0, &[1.5; N], 3.5, 0.15, 0.4);
        for a in [0.0f64, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0] {
            let u = Vector2::new(a.cos(), a.sin());
            assert_eq!(at(&g, u * 0.5), FREE, "at 0.5 m, bearing {a}");
            assert_eq!(at(&g, u * 1.75), OCCUPIED, "at 1.75 m, bearing {a}");
            assert_eq!(at(&g, u * 3.0), UNKNOWN, "at 3 m, bearing {a}");
        }
        assert_eq!(g.edge_counts(&[Vector2::zeros()], 3.0), vec![0]);
    }

    /// Open floor to the sensor's range: the rim of what it saw is edge (no wall painted),
    /// and a place out at the rim sees more edge than one well inside.
    #[test]
    fn open_floor_leaves_an_edge_at_the_rim_of_the_range() {
        let mut g = SeenFloor::new(0.25);
        g.observe(Vector2::zeros(), 0.3, &[f64::INFINITY; N], 3.5, 0.15, 0.4);
        assert_eq!(at(&g, Vector2::new(3.0, 0.0)), FREE);
        assert_eq!(at(&g, Vector2::new(4.5, 0.0)), UNKNOWN);
        let counts = g.edge_counts(&[Vector2::zeros(), Vector2::new(3.0, 0.0)], 2.0);
        assert_eq!(counts[0], 0, "the centre is 3.5 m from the rim");
        assert!(
            counts[1] >= 8,
            "the rim place sees {} edge cells",
            counts[1]
        );
    }

    /// A cell seen free stays free when a later ray ends in it (free wins).
    #[test]
    fn a_cell_seen_free_is_not_turned_into_wall() {
        let mut g = SeenFloor::new(0.25);
        g.observe(Vector2::zeros(), 0.0, &[3.0; N], 3.5, 0.15, 0.4);
        let p = Vector2::new(1.9, 0.0);
        assert_eq!(at(&g, p), FREE);
        g.observe(Vector2::new(0.0, 0.0), 0.0, &[1.5; N], 3.5, 0.15, 0.4);
        assert_eq!(at(&g, p), FREE);
        assert_eq!(at(&g, Vector2::new(3.3, 0.0)), OCCUPIED);
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 48,
            rng_seed: proptest::test_runner::RngSeed::Fixed(0x5ee0_0001),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]

        /// The windowed count with row prefix sums is the cell-by-cell count, on grids
        /// painted from random poses and free distances, at random centres.
        #[test]
        fn windowed_edge_counts_are_the_cell_by_cell_counts(
            scans in proptest::collection::vec(
                ((-6.0f64..6.0, -6.0f64..6.0, -3.2f64..3.2),
                 proptest::collection::vec(0.0f64..5.0, N)),
                1..5),
            centres in proptest::collection::vec((-10.0f64..10.0, -10.0f64..10.0), 1..12),
            r in 0.3f64..4.0,
        ) {
            let mut g = SeenFloor::new(0.25);
            for ((x, y, yaw), free) in &scans {
                g.observe(Vector2::new(*x, *y), *yaw, free, 3.5, 0.15, 0.4);
            }
            let c: Vec<Vector2<f64>> = centres.iter().map(|&(x, y)| Vector2::new(x, y)).collect();
            let exact: Vec<u32> = c.iter().map(|&q| g.edge_near(q, r)).collect();
            prop_assert_eq!(g.edge_counts(&c, r), exact);
        }
    }
}
