//! Every state's successors over all headings in one record: what the planner's value
//! estimate walks, breadth first, over thousands of states at every step.
//!
//! The transition model keeps one column per heading, each heading in arrays of its own
//! (slot bounds, count total, rows, counts), so reading a state's successors from the
//! columns touches five cache lines per heading: at 100,000 states, with the model's
//! arrays out of cache after perception's global search, the region of 4,096 states cost
//! 1.3 ms. Here a state's successors are one record of two or three lines.
//!
//! A derived cache, never persisted: each column the transition model changes is
//! reported ([`ActionCounts::take_touched`]), the model refreshes those states' records
//! at every step before it plans, and the planner uses the cache only when it is fresh
//! ([`crate::Model`] lends it to the planner only then). A record holds exactly what
//! [`ActionCounts::for_each_successor`] gives, in the same order and with the same bits,
//! so the planner's answer is the one it computes from the columns.

use crate::core::transition_model::ActionCounts;

/// Successors a record holds; a state with more is read from the columns.
pub(crate) const SLOTS: usize = 8;

/// `len` of a state whose successors do not fit in a record.
const OVERFLOW: u8 = u8::MAX;

/// One state's successors other than itself, in heading order then row order, with
/// `P(to | s, heading)`.
#[derive(Debug, Clone, Copy)]
struct Record {
    to: [u32; SLOTS],
    p: [f64; SLOTS],
    len: u8,
}

const EMPTY: Record = Record {
    to: [0; SLOTS],
    p: [0.0; SLOTS],
    len: 0,
};

/// The records of states `0..len()`.
#[derive(Debug, Clone, Default)]
pub(crate) struct Successors {
    records: Vec<Record>,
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
    }

    /// Recomputes the record of `s` from the columns (records up to `s` are added first
    /// if it is new).
    pub fn refresh(&mut self, s: u32, trans: &[ActionCounts]) {
        let j = s as usize;
        if j >= self.records.len() {
            self.records.resize(j + 1, EMPTY);
        }
        let mut r = EMPTY;
        let mut n = 0usize;
        for t in trans {
            t.for_each_successor(s, |to, p| {
                if to == s {
                    return;
                }
                if n < SLOTS {
                    r.to[n] = to;
                    r.p[n] = p;
                }
                n += 1;
            });
        }
        r.len = if n <= SLOTS { n as u8 } else { OVERFLOW };
        self.records[j] = r;
    }

    /// The successors of `s` other than itself and their probabilities, as
    /// [`ActionCounts::for_each_successor`] gives them heading after heading; `None`
    /// when they do not fit in a record (or `s` has none yet): read the columns.
    #[inline]
    pub fn get(&self, s: u32) -> Option<(&[u32], &[f64])> {
        let r = self.records.get(s as usize)?;
        (r.len != OVERFLOW).then(|| {
            let n = r.len as usize;
            (&r.to[..n], &r.p[..n])
        })
    }

    /// Whether every record up to `n` states holds what the columns give now, bit for
    /// bit (`Err` names the first that does not).
    #[cfg(test)]
    pub fn check(&self, trans: &[ActionCounts], n: usize) -> Result<(), String> {
        if self.len() != n {
            return Err(format!("{} records for {n} states", self.len()));
        }
        for s in 0..n as u32 {
            let mut want = Vec::new();
            for t in trans {
                t.for_each_successor(s, |to, p| {
                    if to != s {
                        want.push((to, p.to_bits()));
                    }
                });
            }
            let got: Option<Vec<(u32, u64)>> = self
                .get(s)
                .map(|(to, p)| to.iter().zip(p).map(|(&t, &p)| (t, p.to_bits())).collect());
            match got {
                Some(got) if got != want => {
                    return Err(format!("state {s}: cached {got:?}, columns {want:?}"));
                }
                None if want.len() <= SLOTS => {
                    return Err(format!(
                        "state {s}: no record for {} successors",
                        want.len()
                    ));
                }
                _ => {}
            }
        }
        Ok(())
    }

    pub fn heap_bytes(&self) -> usize {
        self.records.capacity() * std::mem::size_of::<Record>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn columns(trans: &[ActionCounts], s: u32) -> Vec<(u32, f64)> {
        let mut v = Vec::new();
        for t in trans {
            t.for_each_successor(s, |to, p| {
                if to != s {
                    v.push((to, p));
                }
            });
        }
        v
    }

    #[test]
    fn a_record_is_what_the_columns_give_and_overflow_reads_them() {
        let mut trans: Vec<ActionCounts> = (0..3).map(|_| ActionCounts::new()).collect();
        for t in &mut trans {
            for _ in 0..12 {
                t.push_column();
            }
        }
        // State 0: one successor per heading; state 1: ten, more than a record holds;
        // state 2: none (an empty column is `P(s | s) = 1`).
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
        let (to, p) = succ.get(0).expect("fits");
        let got: Vec<(u32, f64)> = to.iter().copied().zip(p.iter().copied()).collect();
        assert_eq!(got, columns(&trans, 0));
        assert_eq!(got.len(), 3);
        for (g, c) in got.iter().zip(columns(&trans, 0)) {
            assert_eq!(g.1.to_bits(), c.1.to_bits());
        }
        assert_eq!(columns(&trans, 1).len(), 10);
        assert!(
            succ.get(1).is_none(),
            "ten successors do not fit in a record"
        );
        assert_eq!(succ.get(2).map(|(to, _)| to.len()), Some(0));
        assert!(succ.get(12).is_none());
    }
}
