//! The views on disk ([`ViewStore::open_on_disk`]: full views read back from the view
//! journal through a small cache) give the same answers as the views in memory: the
//! same ids, new-view decisions, scores, shifts and work, match after match, on the
//! photographs with look-alikes of `tests/fixtures/index_set_256x64.pgm` (overlapping
//! crops of 14 photographs, re-cropped, noisy, re-lit and rolled queries, unmatched
//! photographs; see `global_index.rs`), with the exhaustive and the indexed global pass,
//! and again after a restart from the journal.

use std::path::Path;

use aifnav_perception::store::{ViewChange, ViewStore};
use aifnav_perception::{GlobalSearch, GrayImage, MatchResult, MatcherConfig, ViewMemory};

mod common;
use common::{H, Rng, W, perturb, photograph_tiles};

/// Views the cache holds: far fewer than the memory's (every comparison beyond the
/// last few stored views reads the file).
const CACHE: usize = 8;

/// The photograph set: the stored tiles (each with a position on a line 1 m apart) and
/// the queries (perturbed stored tiles, the set's own queries and unmatched tiles).
fn photographs() -> (Vec<(GrayImage, [f64; 2])>, Vec<GrayImage>) {
    let mut rng = Rng(0x0D15_C0FF);
    let (mut stored, mut queries) = (Vec::new(), Vec::new());
    for (img, role) in photograph_tiles() {
        if role == "stored" {
            let roll = (rng.next() % 17) as isize - 8;
            queries.push(perturb(&img, &mut rng, roll, 1.0, 4.0));
            let roll = (rng.next() % 17) as isize - 8;
            queries.push(perturb(&img, &mut rng, roll, 0.9, 30.0));
            stored.push((img, [stored.len() as f64, 0.0]));
        } else {
            queries.push(perturb(&img, &mut rng, 3, 1.0, 2.0));
            queries.push(img);
        }
    }
    (stored, queries)
}

/// A memory and its journal, the views in memory or on disk.
struct Node {
    memory: ViewMemory,
    store: ViewStore,
}

impl Node {
    fn open(path: &Path, global: GlobalSearch, on_disk: bool) -> Node {
        let cfg = MatcherConfig {
            local_radius: 2.0,
            global,
            ..MatcherConfig::default()
        };
        let mut memory = ViewMemory::new(cfg, W, H).unwrap();
        let (store, dropped) = if on_disk {
            ViewStore::open_on_disk(path, CACHE, &mut memory)
        } else {
            ViewStore::open(path, &mut memory)
        }
        .unwrap();
        assert!(dropped.is_none());
        Node { memory, store }
    }

    /// One match, journaled as the perception node does.
    fn step(&mut self, view: &GrayImage, pose: [f64; 2], lost: bool) -> MatchResult {
        let r = self.memory.match_view(view, pose, lost).unwrap();
        let change = if r.is_new {
            Some(ViewChange::Stored {
                id: r.id,
                pose: self.memory.pose(r.id),
            })
        } else if r.located {
            Some(ViewChange::Located { id: r.id, pose })
        } else {
            None
        };
        if let Some(c) = change {
            self.store.append(&c, &mut self.memory).unwrap();
        }
        r
    }
}

/// Stores the photographs, then matches every query from a pose near its tile's (or
/// lost, every third); returns every answer.
fn run(
    node: &mut Node,
    stored: &[(GrayImage, [f64; 2])],
    queries: &[GrayImage],
) -> Vec<MatchResult> {
    let mut out = Vec::new();
    for (img, pose) in stored {
        out.push(node.step(img, *pose, false));
    }
    for (i, q) in queries.iter().enumerate() {
        let pose = [(i / 2) as f64 * 0.7, 0.3];
        out.push(node.step(q, pose, i % 3 == 0));
    }
    out
}

#[test]
fn views_on_disk_match_as_views_in_memory() {
    let (stored, queries) = photographs();
    let dir = tempfile::tempdir().unwrap();
    for global in [
        GlobalSearch::Indexed { candidates: 16 },
        GlobalSearch::Exhaustive,
    ] {
        let (mem_path, disk_path) = (
            dir.path().join("mem.journal"),
            dir.path().join("disk.journal"),
        );
        for p in [&mem_path, &disk_path] {
            let _ = std::fs::remove_file(p);
        }
        let mut mem = Node::open(&mem_path, global, false);
        let mut disk = Node::open(&disk_path, global, true);
        let a = run(&mut mem, &stored, &queries);
        let b = run(&mut disk, &stored, &queries);
        assert_eq!(a.len(), b.len());
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            assert_eq!(x, y, "match {i} ({global:?})");
        }
        // Not vacuous: recognised views and new ones, and far more views than the cache.
        let new = a.iter().filter(|r| r.is_new).count();
        let known = a.len() - new;
        assert!(new >= 50 && known >= 50, "{new} new, {known} recognised");
        assert!(mem.memory.len() > 8 * CACHE, "{} views", mem.memory.len());
        assert!(disk.memory.source_resident_bytes() <= (CACHE + 1) * W * H);
        assert_eq!(
            std::fs::read(&mem_path).unwrap(),
            std::fs::read(&disk_path).unwrap()
        );

        // Restarted from the journal (views on disk), a second pass over the queries
        // answers as the memory that never stopped.
        drop(disk);
        let mut back = Node::open(&disk_path, global, true);
        assert_eq!(back.memory.len(), mem.memory.len());
        for (i, q) in queries.iter().enumerate() {
            let pose = [(i / 2) as f64 * 0.7, 0.3];
            let x = mem.step(q, pose, i % 2 == 0);
            let y = back.step(q, pose, i % 2 == 0);
            assert_eq!(x, y, "query {i} after the restart ({global:?})");
        }
    }
}
