//! Marks of what changed in the model since its checkpoint copy was last brought up to
//! date, so that the compaction's copy ([`crate::core::snapshot::SnapshotV2`]) follows
//! the model by copying only what changed ([`crate::Model::sync_snapshot`]), whatever
//! the map's size.
//!
//! One [`Dirty`] per array family (the states' poses and flags, the observation columns,
//! each heading's transition columns). A mark is an index; "everything" stands for any
//! change the marks cannot describe (a rebuilt layout, a restored model, a copy never
//! taken) and costs nothing to keep: marks are only recorded once a copy has been taken.

/// Marks beyond which the next copy takes everything instead (about 256 KiB of marks).
const MAX_MARKS: usize = 1 << 16;

/// Indices changed since the marks were last taken, or everything.
#[derive(Debug, Clone)]
pub(crate) struct Dirty {
    marks: Vec<u32>,
    everything: bool,
}

impl Default for Dirty {
    /// Everything: no copy follows yet.
    fn default() -> Self {
        Self {
            marks: Vec::new(),
            everything: true,
        }
    }
}

/// Bookkeeping for a copy, not part of the model's state: two models with the same state
/// are equal whatever marks they hold.
impl PartialEq for Dirty {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl Dirty {
    /// Index `i` changed.
    #[inline]
    pub fn mark(&mut self, i: u32) {
        if self.everything {
            return;
        }
        if self.marks.len() >= MAX_MARKS {
            self.mark_all();
        } else {
            self.marks.push(i);
        }
    }

    /// A change the marks cannot describe: the next copy takes everything.
    pub fn mark_all(&mut self) {
        self.everything = true;
        self.marks = Vec::new();
    }

    /// Whether the next take is everything.
    #[cfg(test)]
    pub fn whole(&self) -> bool {
        self.everything
    }

    /// The marks, sorted and without repeats, or `None` for everything; the marks start
    /// again empty (recording).
    pub fn take(&mut self) -> Option<Vec<u32>> {
        if std::mem::replace(&mut self.everything, false) {
            self.marks.clear();
            return None;
        }
        let mut m = std::mem::take(&mut self.marks);
        m.sort_unstable();
        m.dedup();
        Some(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marks_are_recorded_only_after_a_first_take_and_overflow_to_everything() {
        let mut d = Dirty::default();
        d.mark(3);
        assert_eq!(d.take(), None, "no copy yet: everything");
        d.mark(5);
        d.mark(2);
        d.mark(5);
        assert_eq!(d.take(), Some(vec![2, 5]));
        assert_eq!(d.take(), Some(vec![]));
        for i in 0..=MAX_MARKS as u32 {
            d.mark(i);
        }
        assert_eq!(d.take(), None, "too many marks: everything");
        d.mark(1);
        d.mark_all();
        assert_eq!(d.take(), None);
    }
}
