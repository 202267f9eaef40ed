//! Every state's successors over all headings in one record: what the planner's value
//! estimate walks, breadth first, over thousands of states at every step.
//!
//! The transition model keeps one column per heading, each heading in arrays of its own
//! (slot bounds, count total, rows, counts), so reading a state's successors from the
//! columns touches five cache lines per heading: at 100,000 states, with the model's
//! arrays out of cache after perception's global search, the region of 4,096 states cost
//! 1.3 ms. Here a state's first [`INLINE`] successors are one record of two or three
//! lines, in an array indexed by state.
//!
//! A learnt map has more than [`INLINE`] successors at many states (6–7 on average and up
//! to 40 at others: odometry noise spreads a heading over several places; a third of the
//! 100 m run's states have more than 8), and those used to be read from the columns. The
//! successors past the first [`INLINE`] now sit in a pool, in blocks of 4, 8, 16, …
//! entries, the record holding its block's start: a record whose extra successors outgrow
//! their block moves them to a block of the next size and leaves the old block on that
//! size's free list for the next one of that size, so no refresh moves another record's
//! entries. A state within [`INLINE`] reads one record, as before; keeping every
//! successor in the pool instead (a slot per state pointing into it) made `bench step`,
//! on a lattice of 6 successors a state, a third slower at 100,000 states: one more
//! scattered read per state.
//!
//! A derived cache, never persisted: each column the transition model changes is
//! reported ([`ActionCounts::take_touched`]), the model refreshes those states' records
//! at every step before it plans, and the planner uses the cache only when it is fresh
//! ([`crate::Model`] lends it to the planner only then). A record holds exactly what
//! [`ActionCounts::for_each_successor`] gives, in the same order and with the same bits,
//! so the planner's answer is the one it computes from the columns.

use crate::core::transition_model::ActionCounts;

/// Successors a record holds in itself; the others are in the pool.
pub(crate) const INLINE: usize = 8;

/// Entries of the pool's smallest block.
const MIN_BLOCK: usize = 4;

/// `len` of a state whose successors are not cached (more than `u16::MAX - 1`): the
/// planner reads its columns.
const UNCACHED: u16 = u16::MAX;

/// One state's successors other than itself, in heading order then row order, with
/// `P(to | s, heading)`: the first `min(len, INLINE)` here, the rest from `extra` in the
/// pool, in a block of `MIN_BLOCK << class` entries (none when `len <= INLINE`).
#[derive(Debug, Clone, Copy)]
struct Record {
    to: [u32; INLINE],
    p: [f64; INLINE],
    extra: u32,
    len: u16,
    /// The pool block's size class; `NO_BLOCK` when the record has none.
    class: u8,
}

const NO_BLOCK: u8 = u8::MAX;

const EMPTY: Record = Record {
    to: [0; INLINE],
    p: [0.0; INLINE],
    extra: 0,
    len: 0,
    class: NO_BLOCK,
};

/// The block size class that holds `len` entries.
fn class_of(len: usize) -> u8 {
    let blocks = len.div_ceil(MIN_BLOCK).max(1);
    blocks.next_power_of_two().trailing_zeros() as u8
}

fn block_len(class: u8) -> usize {
    MIN_BLOCK << class
}

/// Calls `f(to, P(to | s, heading))` for every successor of `s` other than itself in the
/// transition columns, heading after heading: what a record holds, and what the planner
/// reads for a state without one.
#[inline]
pub(crate) fn for_each_in_columns(trans: &[ActionCounts], s: u32, mut f: impl FnMut(u32, f64)) {
    for t in trans {
        t.for_each_successor(s, |to, p| {
            if to != s {
                f(to, p);
            }
        });
    }
}

/// The records of states `0..len()`.
#[derive(Debug, Clone, Default)]
pub(crate) struct Successors {
    records: Vec<Record>,
    /// The successors past the first [`INLINE`] of each record, in blocks.
    pool: Vec<(u32, f64)>,
    /// Free blocks' starts, by class.
    free: Vec<Vec<u32>>,
    /// Scratch of [`Self::refresh`].
    scratch: Vec<(u32, f64)>,
}

impl Successors {
    /// States with a record.
    pub fn len(&self) -> usize {
        self.records.len()
    }

    /// Room for `states` more records without reallocating.
    pub fn reserve(&mut self, states: usize) {
        self.records.reserve(states);
    }

    /// Forgets every record (they are rebuilt by the next refresh).
    pub fn clear(&mut self) {
        self.records.clear();
        self.pool.clear();
        self.free.clear();
    }

    /// A block of `class`: one from its free list, else new at the pool's end.
    fn alloc(&mut self, class: u8) -> u32 {
        if let Some(start) = self.free.get_mut(class as usize).and_then(Vec::pop) {
            return start;
        }
        let start = self.pool.len();
        self.pool.resize(start + block_len(class), (0, 0.0));
        start as u32
    }

    fn release(&mut self, r: &mut Record) {
        if r.class == NO_BLOCK {
            return;
        }
        let c = r.class as usize;
        if self.free.len() <= c {
            self.free.resize_with(c + 1, Vec::new);
        }
        self.free[c].push(r.extra);
        r.class = NO_BLOCK;
        r.extra = 0;
    }

    /// Recomputes the record of `s` from the columns (records up to `s` are added first,
    /// empty, if it is new).
    pub fn refresh(&mut self, s: u32, trans: &[ActionCounts]) {
        let j = s as usize;
        if j >= self.records.len() {
            self.records.resize(j + 1, EMPTY);
        }
        let mut succ = std::mem::take(&mut self.scratch);
        succ.clear();
        for_each_in_columns(trans, s, |to, p| succ.push((to, p)));
        let mut r = self.records[j];
        let n = succ.len();
        let more = n.saturating_sub(INLINE);
        // Left to the columns: `u16::MAX` successors or more, or extras that would take
        // the pool's offsets past `u32`.
        let cached = n < UNCACHED as usize
            && (more == 0 || u32::try_from(self.pool.len() + block_len(class_of(more))).is_ok());
        if !cached || more == 0 {
            self.release(&mut r);
        } else if r.class == NO_BLOCK || more > block_len(r.class) {
            self.release(&mut r);
            r.class = class_of(more);
            r.extra = self.alloc(r.class);
        }
        if cached {
            r.len = n as u16;
            for (i, &(to, p)) in succ.iter().take(INLINE).enumerate() {
                r.to[i] = to;
                r.p[i] = p;
            }
            let a = r.extra as usize;
            self.pool[a..a + more].copy_from_slice(&succ[INLINE.min(n)..]);
        } else {
            r.len = UNCACHED;
        }
        self.records[j] = r;
        self.scratch = succ;
    }

    /// Calls `f(to, P(to | s, heading))` for every successor of `s` other than itself, as
    /// [`ActionCounts::for_each_successor`] gives them heading after heading; `false`
    /// (and no call) when `s` has no record yet or too many successors to cache: read the
    /// columns.
    #[inline]
    pub fn for_each(&self, s: u32, mut f: impl FnMut(u32, f64)) -> bool {
        let Some(r) = self.records.get(s as usize) else {
            return false;
        };
        if r.len == UNCACHED {
            return false;
        }
        let n = r.len as usize;
        for i in 0..n.min(INLINE) {
            f(r.to[i], r.p[i]);
        }
        if n > INLINE {
            let a = r.extra as usize;
            for &(to, p) in &self.pool[a..a + n - INLINE] {
                f(to, p);
            }
        }
        true
    }

    /// Whether every record up to `n` states holds what the columns give now, bit for
    /// bit, and no two records' blocks overlap each other or a free one (`Err` names the
    /// first that does not).
    #[cfg(test)]
    pub fn check(&self, trans: &[ActionCounts], n: usize) -> Result<(), String> {
        if self.len() != n {
            return Err(format!("{} records for {n} states", self.len()));
        }
        let mut owner = vec![u32::MAX; self.pool.len()];
        for (c, starts) in self.free.iter().enumerate() {
            for &a in starts {
                for e in &mut owner[a as usize..a as usize + block_len(c as u8)] {
                    *e = u32::MAX - 1;
                }
            }
        }
        for s in 0..n as u32 {
            let r = self.records[s as usize];
            let more = (r.len as usize).saturating_sub(INLINE);
            if r.len != UNCACHED && more > 0 {
                if r.class == NO_BLOCK || more > block_len(r.class) {
                    return Err(format!("state {s}: {more} extra successors without room"));
                }
                let a = r.extra as usize;
                for e in &mut owner[a..a + block_len(r.class)] {
                    if *e != u32::MAX {
                        return Err(format!(
                            "state {s}: its block overlaps another's or a free one"
                        ));
                    }
                    *e = s;
                }
            }
            let mut want = Vec::new();
            for_each_in_columns(trans, s, |to, p| want.push((to, p.to_bits())));
            let mut got = Vec::new();
            if self.for_each(s, |to, p| got.push((to, p.to_bits()))) && got != want {
                return Err(format!("state {s}: cached {got:?}, columns {want:?}"));
            }
            if r.len == UNCACHED {
                return Err(format!("state {s}: {} successors not cached", want.len()));
            }
        }
        Ok(())
    }

    pub fn heap_bytes(&self) -> usize {
        self.records.capacity() * std::mem::size_of::<Record>()
            + self.pool.capacity() * std::mem::size_of::<(u32, f64)>()
            + self.free.iter().map(|f| f.capacity() * 4).sum::<usize>()
            + self.scratch.capacity() * std::mem::size_of::<(u32, f64)>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn columns(trans: &[ActionCounts], s: u32) -> Vec<(u32, f64)> {
        let mut v = Vec::new();
        for_each_in_columns(trans, s, |to, p| v.push((to, p)));
        v
    }

    fn cached(succ: &Successors, s: u32) -> Option<Vec<(u32, f64)>> {
        let mut v = Vec::new();
        succ.for_each(s, |to, p| v.push((to, p))).then_some(v)
    }

    #[test]
    fn a_record_is_what_the_columns_give_however_many_there_are() {
        let mut trans: Vec<ActionCounts> = (0..3).map(|_| ActionCounts::new()).collect();
        for t in &mut trans {
            for _ in 0..40 {
                t.push_column();
            }
        }
        // State 0: one successor per heading; state 1: ten, more than a record holds in
        // itself; state 2: none (an empty column is `P(s | s) = 1`).
        for (k, t) in trans.iter_mut().enumerate() {
            t.link(0, 3 + k as u32, 0.7, 0.3);
            t.add(0, 3 + k as u32, 1.25, 0.01, 100.0);
        }
        for to in 2..12 {
            trans[1].link(1, to, 0.5, 0.5);
        }
        let mut succ = Successors::default();
        for s in 0..12 {
            succ.refresh(s, &trans);
        }
        let got = cached(&succ, 0).expect("a record");
        assert_eq!(got, columns(&trans, 0));
        assert_eq!(got.len(), 3);
        for (g, c) in got.iter().zip(columns(&trans, 0)) {
            assert_eq!(g.1.to_bits(), c.1.to_bits());
        }
        assert_eq!(cached(&succ, 1), Some(columns(&trans, 1)));
        assert_eq!(cached(&succ, 1).map(|v| v.len()), Some(10));
        assert_eq!(cached(&succ, 2).map(|v| v.len()), Some(0));
        assert!(cached(&succ, 12).is_none());
        succ.check(&trans, 12).unwrap();
        // Only state 1's two extra successors are in the pool, in the smallest block.
        assert_eq!(succ.pool.len(), MIN_BLOCK);

        // State 1's extras grow past their blocks (to 38 successors, over three
        // headings), move, and leave their blocks to the next records of that size.
        for to in 12..40 {
            trans[(to % 3) as usize].link(1, to, 0.5, 0.5);
            succ.refresh(1, &trans);
            succ.check(&trans, 12).unwrap();
        }
        assert_eq!(cached(&succ, 1), Some(columns(&trans, 1)));
        for s in 12..40 {
            trans[0].link(s, 0, 0.5, 0.5);
            for to in 1..12 {
                trans[1].link(s, (s + to) % 40, 0.5, 0.5);
            }
            succ.refresh(s, &trans);
        }
        succ.check(&trans, 40).unwrap();
        // 28 states of 12 successors (4 extra each) and one of 38 (30 extra): the pool
        // holds the live blocks plus at most one freed block of each size below the
        // largest, not a copy per move.
        let live: usize = succ
            .records
            .iter()
            .filter(|r| r.class != NO_BLOCK)
            .map(|r| block_len(r.class))
            .sum();
        let waiting: usize = succ
            .free
            .iter()
            .enumerate()
            .map(|(c, f)| f.len() * block_len(c as u8))
            .sum();
        assert_eq!(live, 28 * 4 + 32);
        assert_eq!(succ.pool.len(), live + waiting);
        assert!(waiting <= 4 + 8 + 16, "{waiting} entries waiting");
    }
}
