//! Snapshots (versioned, checksummed): a restored model is the same model — same bytes,
//! same next decisions — and damaged bytes are refused with the right error, never a
//! panic.

use aifnav_config::ModelParams;
use aifnav_experiments::rooms::Condition;
use aifnav_experiments::tolman::maze_params;
use aifnav_inference::{Goal, Model, MotionOutcome, SNAPSHOT_VERSION, SnapshotError, StepInput};
use aifnav_tests::{Agent, open_grid, run_steps};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};

const HEADER: usize = 8 + 4 + 8 + 4;

fn config(cases: u32) -> Config {
    Config {
        cases,
        rng_seed: RngSeed::Fixed(0x5a95_0001),
        failure_persistence: None,
        ..Config::default()
    }
}

/// An agent after `steps` steps of exploration of the 7×7 grid.
fn explored(steps: usize, seed: u64) -> Agent {
    let mut a = Agent::new(&open_grid(7), Condition::None, maze_params(), seed);
    run_steps(&mut a, steps);
    a
}

/// A deterministic pseudo-random walk of hand-made inputs (xorshift).
struct Inputs {
    x: u64,
    n: usize,
}

impl Inputs {
    fn new(seed: u64, n_headings: usize) -> Self {
        Self {
            x: seed | 1,
            n: n_headings,
        }
    }
    fn next_u(&mut self) -> u64 {
        self.x ^= self.x << 13;
        self.x ^= self.x >> 7;
        self.x ^= self.x << 17;
        self.x
    }
    fn unit(&mut self) -> f64 {
        (self.next_u() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// (observation, free distances, delta, motion)
    fn next(&mut self) -> (u32, Vec<f64>, [f64; 2], MotionOutcome) {
        let o = (self.next_u() % 5) as u32;
        let free = (0..self.n)
            .map(|_| match self.next_u() % 5 {
                0 => 0.2,
                1 => f64::INFINITY,
                _ => 4.0 * self.unit(),
            })
            .collect();
        let delta = [self.unit() * 1.4 - 0.7, self.unit() * 1.4 - 0.7];
        let motion = match self.next_u() % 3 {
            0 => MotionOutcome::None,
            1 => MotionOutcome::Reached,
            _ => MotionOutcome::Blocked,
        };
        (o, free, delta, motion)
    }
}

fn drive(m: &mut Model, inputs: &mut Inputs, steps: usize) -> Vec<aifnav_inference::Decision> {
    (0..steps)
        .map(|_| {
            let (o, free, delta, motion) = inputs.next();
            m.update(&StepInput {
                observation: o,
                free_distance: &free,
                sensor_range: 5.0,
                odometry_delta: delta,
                heading_offset: 0.0,
                heading_error: None,
                motion,
            })
            .unwrap()
        })
        .collect()
}

#[test]
fn restored_model_is_the_same_model_in_the_loop() {
    let a = explored(70, 4);
    let bytes = a.model.snapshot();
    let restored = Model::restore(&bytes).expect("a fresh snapshot restores");
    assert_eq!(restored.snapshot(), bytes, "snapshot of the restored model");
    assert_eq!(restored.n_states(), a.model.n_states());
    assert_eq!(restored.belief(), a.model.belief());
    assert_eq!(restored.stats(), a.model.stats());
    // The next 20 steps in the same world: identical decisions.
    let mut original = a.clone();
    let mut copy = a.clone();
    copy.model = restored;
    for i in 0..20 {
        let r1 = original.step();
        let r2 = copy.step();
        assert_eq!(
            r1.decision, r2.decision,
            "decision {i} differs after restore"
        );
        assert_eq!(r1.position, r2.position);
    }
    assert_eq!(original.model.snapshot(), copy.model.snapshot());
}

#[test]
fn restored_model_is_the_same_model_on_random_inputs_and_goals() {
    for (seed, n_headings) in [(1u64, 4u32), (2, 12), (3, 8)] {
        // The seen floor on in two of the three (its grid, odometry and shares must
        // travel for the decisions after the restore to be the same).
        let params = ModelParams {
            n_headings,
            num_simulations: 100,
            seen_floor: aifnav_config::SeenFloorParams {
                enabled: seed != 1,
                ..Default::default()
            },
            ..ModelParams::default()
        };
        let mut m = Model::new(params, seed).unwrap();
        let mut inputs = Inputs::new(seed * 7919, n_headings as usize);
        drive(&mut m, &mut inputs, 40);
        if seed == 2 {
            m.set_goal(Goal {
                observation: Some(3),
                pose: Some([1.0, -1.0, 0.5]),
            })
            .unwrap();
        }
        let bytes = m.snapshot();
        let mut r = Model::restore(&bytes).unwrap();
        assert_eq!(r.snapshot(), bytes, "seed {seed}");
        assert_eq!(r.goal(), m.goal());
        let mut i1 = Inputs::new(seed, n_headings as usize);
        let mut i2 = Inputs::new(seed, n_headings as usize);
        let d1 = drive(&mut m, &mut i1, 20);
        let d2 = drive(&mut r, &mut i2, 20);
        assert_eq!(d1, d2, "seed {seed}: decisions differ after restore");
        assert_eq!(m.snapshot(), r.snapshot());
    }
}

#[test]
fn an_empty_model_round_trips() {
    let m = Model::new(maze_params(), 9).unwrap();
    let bytes = m.snapshot();
    let r = Model::restore(&bytes).unwrap();
    assert_eq!(r.snapshot(), bytes);
    assert_eq!(r.n_states(), 0);
}

/// The snapshot of an agent after 30 steps of exploration (computed once).
fn sample() -> Vec<u8> {
    static SAMPLE: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    SAMPLE
        .get_or_init(|| explored(30, 2).model.snapshot())
        .clone()
}

#[test]
fn header_layout_is_as_documented() {
    let b = sample();
    assert_eq!(&b[..8], b"AIFNAVM\0");
    assert_eq!(
        u32::from_le_bytes(b[8..12].try_into().unwrap()),
        SNAPSHOT_VERSION
    );
    let len = u64::from_le_bytes(b[12..20].try_into().unwrap()) as usize;
    assert_eq!(len, b.len() - HEADER);
}

#[test]
fn other_versions_are_refused() {
    let b = sample();
    for v in [0, SNAPSHOT_VERSION + 1, 2, 99, u32::MAX] {
        if v == SNAPSHOT_VERSION {
            continue;
        }
        let mut c = b.clone();
        c[8..12].copy_from_slice(&v.to_le_bytes());
        match Model::restore(&c) {
            Err(SnapshotError::UnsupportedVersion { found, supported }) => {
                assert_eq!((found, supported), (v, SNAPSHOT_VERSION));
            }
            other => panic!("version {v}: {:?}", other.map(|_| ())),
        }
    }
}

#[test]
fn a_flipped_payload_byte_fails_the_checksum() {
    let b = sample();
    for i in [HEADER, HEADER + 1, (HEADER + b.len()) / 2, b.len() - 1] {
        for bit in [0x01u8, 0x80] {
            let mut c = b.clone();
            c[i] ^= bit;
            assert!(
                matches!(Model::restore(&c), Err(SnapshotError::Checksum { .. })),
                "byte {i} ^ {bit:#x}"
            );
        }
    }
    // A flipped checksum byte too.
    let mut c = b.clone();
    c[20] ^= 0x10;
    assert!(matches!(
        Model::restore(&c),
        Err(SnapshotError::Checksum { .. })
    ));
}

#[test]
fn truncated_snapshots_are_refused() {
    let b = sample();
    for len in [
        8,
        9,
        12,
        20,
        HEADER - 1,
        HEADER,
        HEADER + 1,
        b.len() / 2,
        b.len() - 1,
    ] {
        assert!(
            matches!(Model::restore(&b[..len]), Err(SnapshotError::Truncated(_))),
            "truncated to {len} of {} bytes: {:?}",
            b.len(),
            Model::restore(&b[..len]).map(|_| ())
        );
    }
    for len in 0..8 {
        assert!(matches!(
            Model::restore(&b[..len]),
            Err(SnapshotError::BadMagic)
        ));
    }
}

#[test]
fn random_bytes_are_not_a_snapshot() {
    let mut inputs = Inputs::new(42, 1);
    for len in [0usize, 1, 7, 8, 23, 24, 25, 100, 4096] {
        let bytes: Vec<u8> = (0..len).map(|_| inputs.next_u() as u8).collect();
        assert!(
            matches!(Model::restore(&bytes), Err(SnapshotError::BadMagic)),
            "{len} random bytes"
        );
    }
    // Written to and read back from a file.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("model.snap");
    std::fs::write(&path, sample()).unwrap();
    let read = std::fs::read(&path).unwrap();
    assert!(Model::restore(&read).is_ok());
}

/// Re-frames `payload` with a valid header and checksum.
fn frame(payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER + payload.len());
    out.extend_from_slice(b"AIFNAVM\0");
    out.extend_from_slice(&SNAPSHOT_VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32_ieee(payload).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// CRC-32 (IEEE, as crc32fast computes it), bitwise.
fn crc32_ieee(data: &[u8]) -> u32 {
    let mut crc = 0xffff_ffffu32;
    for &b in data {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xedb8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

#[test]
fn reframing_a_payload_reproduces_the_snapshot() {
    // Checks the test's own framing against the core's, so the proptests below really
    // reach the decoder.
    let b = sample();
    assert_eq!(frame(&b[HEADER..]), b);
}

fn varint(mut v: u64) -> Vec<u8> {
    let mut out = Vec::new();
    loop {
        let b = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(b);
            return out;
        }
        out.push(b | 0x80);
    }
}

/// A payload that decodes and checksums fine but claims more observation ids than a
/// model can ever hold (`update` and `set_goal` refuse ids above `MAX_OBSERVATION_ID`)
/// is inconsistent, and must be refused rather than sized into memory. (With `u32::MAX`
/// ids an unchecked restore asks for ~100 GB and aborts the process; this test uses a
/// count just past the limit, ~400 MB if unchecked, so it cannot take the machine down.)
#[test]
fn an_observation_count_beyond_the_limit_is_refused() {
    let mut m = explored(20, 6).model;
    m.set_goal(Goal::observation(1_000_000)).unwrap();
    assert_eq!(m.n_observations(), 1_000_001);
    let b = m.snapshot();
    let payload = &b[HEADER..];
    let needle = varint(1_000_001);
    let at: Vec<usize> = (0..payload.len() - needle.len())
        .filter(|&i| payload[i..].starts_with(&needle))
        .collect();
    assert_eq!(at.len(), 1, "the count is encoded once");
    let forged = |n: u64| {
        let mut p = payload[..at[0]].to_vec();
        p.extend(varint(n));
        p.extend_from_slice(&payload[at[0] + needle.len()..]);
        frame(&p)
    };
    // The unforged re-encoding restores (the needle really is the count).
    assert!(Model::restore(&forged(1_000_001)).is_ok());
    let n = u64::from(aifnav_inference::MAX_OBSERVATION_ID) + 2;
    assert!(matches!(
        Model::check_snapshot(&forged(n)),
        Err(SnapshotError::Inconsistent(_))
    ));
    assert_eq!(same_verdict(&forged(1_000_001)), None);
    match Model::restore(&forged(n)) {
        Err(SnapshotError::Inconsistent(_)) => {}
        Ok(r) => panic!(
            "a snapshot claiming {} observation ids was restored ({} ids)",
            n,
            r.n_observations()
        ),
        Err(e) => panic!("refused, but as {e:?} rather than Inconsistent"),
    }
}

/// `None` when [`Model::check_snapshot`] gives `bytes` the verdict [`Model::restore`]
/// gives (the same error, or both accept); else what each said. A compaction checks what
/// it writes with the first and recovery loads it with the second.
fn same_verdict(bytes: &[u8]) -> Option<(String, String)> {
    let restore = Model::restore(bytes).map(drop).map_err(|e| e.to_string());
    let check = Model::check_snapshot(bytes).map_err(|e| e.to_string());
    (restore != check).then(|| (format!("{restore:?}"), format!("{check:?}")))
}

#[test]
fn the_check_without_a_model_agrees_with_a_restore() {
    let b = sample();
    assert_eq!(same_verdict(&b), None);
    assert!(Model::check_snapshot(&b).is_ok());
    for n in [0, HEADER - 1, HEADER + 3, b.len() - 1] {
        assert_eq!(same_verdict(&b[..n]), None, "cut at {n}");
        assert!(Model::check_snapshot(&b[..n]).is_err(), "cut at {n}");
    }
}

proptest! {
    #![proptest_config(config(256))]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        let r = Model::restore(&bytes);
        prop_assert!(matches!(r, Err(SnapshotError::BadMagic)), "{:?}", r.map(|_| ()));
    }

    #[test]
    fn arbitrary_bytes_after_a_valid_header_never_panic(
        payload in proptest::collection::vec(any::<u8>(), 0..600),
        version_ok in any::<bool>(),
    ) {
        let mut b = frame(&payload);
        if !version_ok {
            b[8] ^= 0x40;
        }
        // Any outcome but a panic; a random payload does not decode into a model.
        let r = Model::restore(&b);
        prop_assert!(r.is_err());
    }

    #[test]
    fn any_single_byte_change_is_refused(pos in any::<prop::sample::Index>(), x in 1u8..=255) {
        let b = sample();
        let i = pos.index(b.len());
        let mut c = b.clone();
        c[i] ^= x;
        let r = Model::restore(&c);
        prop_assert!(r.is_err(), "byte {} ^ {:#x} accepted", i, x);
        prop_assert_eq!(same_verdict(&c), None);
        let expected_kind = match i {
            0..8 => "BadMagic",
            8..12 => "UnsupportedVersion",
            12..20 => "Truncated or Checksum",
            _ => "Checksum",
        };
        let ok = matches!(
            (&r, i),
            (Err(SnapshotError::BadMagic), 0..8)
                | (Err(SnapshotError::UnsupportedVersion { .. }), 8..12)
                | (
                    Err(SnapshotError::Truncated(_) | SnapshotError::Checksum { .. }),
                    12..20
                )
                | (Err(SnapshotError::Checksum { .. }), 20..)
        );
        prop_assert!(ok, "byte {} ^ {:#x}: expected {}, got {:?}", i, x, expected_kind, r.map(|_| ()));
    }

    /// A payload damaged by a buggy writer (the checksum recomputed over the damage):
    /// refused or restored, never a panic; and a restored model still works.
    #[test]
    fn damaged_payload_with_valid_checksum_never_panics(
        edits in proptest::collection::vec((any::<prop::sample::Index>(), 0u8..=255), 1..4),
        cut in proptest::option::of(any::<prop::sample::Index>()),
    ) {
        let b = sample();
        let mut payload = b[HEADER..].to_vec();
        for (pos, v) in &edits {
            let i = pos.index(payload.len());
            // Keep the counts of the payload's leading fields (the parameters) intact
            // enough to reach the deeper structures: edit only past the first bytes.
            if i >= 64 {
                payload[i] = *v;
            }
        }
        if let Some(c) = cut {
            payload.truncate(c.index(payload.len()));
        }
        let framed = frame(&payload);
        prop_assert_eq!(same_verdict(&framed), None);
        if let Ok(mut m) = Model::restore(&framed) {
            let nh = m.params().n_headings as usize;
            let free = vec![1.0; nh];
            let _ = m.update(&StepInput {
                observation: 0,
                free_distance: &free,
                sensor_range: 5.0,
                odometry_delta: [0.0, 0.0],
                heading_offset: 0.0,
                heading_error: None,
                motion: MotionOutcome::None,
            });
        }
    }
}

/// A checkpoint that a build before snapshot format 6 wrote (main at `420afcf`, whose model
/// is that of `127c43b`, the last commit before format 6:
/// `aifnav explore --in-process --world mini_warehouse --robot turtlebot3_lds
/// --max-steps 30`) still loads: its 34 states and 26 visited, the seen floor's
/// parameters at their defaults and its grid empty; and the model it gives writes the
/// current format (7), which restores to the same bytes.
#[test]
fn a_checkpoint_of_format_5_written_by_the_previous_build_still_loads() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/model_format5_mini_warehouse.ckpt");
    let bytes = std::fs::read(&path).unwrap();
    // The model snapshot inside the checkpoint is format 5.
    let at = bytes
        .windows(8)
        .position(|w| w == b"AIFNAVM\0")
        .expect("a model snapshot");
    assert_eq!(
        u32::from_le_bytes(bytes[at + 8..at + 12].try_into().unwrap()),
        5
    );

    let node = aifnav_inference::InferenceNode::load_checkpoint(&path).unwrap();
    let m = node.model();
    assert_eq!((m.n_states(), m.n_visited()), (34, 26));
    assert_eq!(
        m.params().seen_floor,
        aifnav_config::SeenFloorParams::default()
    );
    let now = m.snapshot();
    assert_eq!(
        u32::from_le_bytes(now[8..12].try_into().unwrap()),
        SNAPSHOT_VERSION
    );
    assert_eq!(SNAPSHOT_VERSION, 7);
    assert_eq!(Model::restore(&now).unwrap().snapshot(), now);
}
