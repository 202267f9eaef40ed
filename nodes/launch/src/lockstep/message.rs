//! What travels between the adapters of an in-process run: [`Message`] (one published
//! message, with the panorama's pixels), the adapter it is delivered to ([`Target`]), its
//! byte encoding for the recording ([`Message::encode`] / [`Message::decode`]) and the
//! digest that replay compares ([`Message::digest`]).
//!
//! # Encoding (`aifnav-le/1`)
//! Every field of the `#[repr(C)]` message, in declaration order, little-endian (`u32`,
//! `u64`, `f32` and `f64` by their bit patterns, arrays element by element, the
//! [`StampChain`] as its five `u64`), no padding. A panorama is its header followed by the
//! pixels. The schema text of each type (see [`Message::schema`]) lists the fields in that
//! order. Field by field (never the struct's memory) so padding never reaches a file and no
//! `unsafe` is needed.

use aifnav_messages::{
    Belief, CmdVel, Goal, MotionResult, Observation, Odom, PanoramaHeader, Scan, SimStatus,
    StampChain,
};

/// The message encoding named in the recording's channels.
pub const ENCODING: &str = "aifnav-le/1";

/// The adapter a message is delivered to (a run has one planner: inference or the
/// frontier explorer).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Target {
    Sim,
    Perception,
    Inference,
    Control,
    Frontier,
}

impl Target {
    pub const ALL: [Target; 5] = [
        Target::Sim,
        Target::Perception,
        Target::Inference,
        Target::Control,
        Target::Frontier,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Target::Sim => "sim",
            Target::Perception => "perception",
            Target::Inference => "inference",
            Target::Control => "control",
            Target::Frontier => "frontier",
        }
    }

    /// The target named `s`.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.as_str() == s)
    }
}

/// One message of the stack, or the start of the run (the simulator's first input).
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    /// The run starts: the simulator publishes tick 0 and captures.
    Start,
    Odom(Odom),
    Scan(Box<Scan>),
    /// A panorama: header and pixels.
    Panorama(PanoramaHeader, Vec<u8>),
    Observation(Observation),
    Belief(Belief),
    Goal(Goal),
    MotionResult(MotionResult),
    CmdVel(CmdVel),
    SimStatus(SimStatus),
}

/// Why bytes are not a message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The bytes end inside a field.
    #[error("{kind}: the payload ends at byte {at}, inside a field")]
    Truncated { kind: &'static str, at: usize },
    /// Bytes are left after the last field.
    #[error("{kind}: {extra} bytes after the last field")]
    Trailing { kind: &'static str, extra: usize },
    /// The kind (channel topic) is not one of the stack's messages.
    #[error("unknown message kind `{0}`")]
    UnknownKind(String),
}

/// Little-endian field-by-field encoding.
trait Codec: Sized {
    fn put(&self, w: &mut Vec<u8>);
    fn get(r: &mut Reader<'_>) -> Result<Self, DecodeError>;
}

struct Reader<'a> {
    kind: &'static str,
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            return Err(DecodeError::Truncated {
                kind: self.kind,
                at: self.bytes.len(),
            });
        };
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }

    fn rest(&mut self) -> &'a [u8] {
        let s = &self.bytes[self.at..];
        self.at = self.bytes.len();
        s
    }

    fn finish(&self) -> Result<(), DecodeError> {
        match self.bytes.len() - self.at {
            0 => Ok(()),
            extra => Err(DecodeError::Trailing {
                kind: self.kind,
                extra,
            }),
        }
    }
}

macro_rules! codec_number {
    ($($t:ty),*) => {$(
        impl Codec for $t {
            fn put(&self, w: &mut Vec<u8>) {
                w.extend_from_slice(&self.to_le_bytes());
            }
            fn get(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
                let b = r.take(size_of::<$t>())?;
                Ok(<$t>::from_le_bytes(b.try_into().expect("taken to size")))
            }
        }
    )*};
}
codec_number!(u32, u64, f32, f64);

impl<T: Codec + Copy + Default, const N: usize> Codec for [T; N] {
    fn put(&self, w: &mut Vec<u8>) {
        for v in self {
            v.put(w);
        }
    }
    fn get(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let mut a = [T::default(); N];
        for v in &mut a {
            *v = T::get(r)?;
        }
        Ok(a)
    }
}

/// Implements [`Codec`] over every field (a missing or mistyped field does not compile)
/// and returns the schema text.
macro_rules! codec_struct {
    ($t:ident { $($f:ident: $ft:ty),* $(,)? }) => {
        impl Codec for $t {
            fn put(&self, w: &mut Vec<u8>) {
                $( self.$f.put(w); )*
            }
            fn get(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
                Ok(Self { $( $f: <$ft as Codec>::get(r)?, )* })
            }
        }
        impl Schema for $t {
            const SCHEMA: &'static str = concat!($( stringify!($f), ": ", stringify!($ft), "\n", )*);
        }
    };
}

/// The schema text of a message type: its fields, in encoding order.
trait Schema {
    const SCHEMA: &'static str;
}

codec_struct!(StampChain {
    sensor_ns: u64,
    ingest_ns: u64,
    observation_ns: u64,
    decision_ns: u64,
    control_ns: u64,
});
codec_struct!(Odom {
    stamps: StampChain,
    x: f64,
    y: f64,
    yaw: f64,
    linear: f64,
    angular: f64,
    frame: u32,
    _reserved: u32,
});
codec_struct!(Scan {
    stamps: StampChain,
    angle_min: f32,
    angle_increment: f32,
    range_min: f32,
    range_max: f32,
    beam_count: u32,
    _reserved: u32,
    ranges: [f32; Scan::MAX_BEAMS],
});
codec_struct!(PanoramaHeader {
    stamps: StampChain,
    heading: f64,
    width: u32,
    height: u32,
    encoding: u32,
    _reserved: u32,
});
codec_struct!(Observation {
    stamps: StampChain,
    observation_id: u32,
    flags: u32,
    best_similarity: f32,
    n_headings: u32,
    free_distance: [f32; Observation::MAX_HEADINGS],
    odom_x: f64,
    odom_y: f64,
    odom_yaw: f64,
    sensor_range: f64,
    heading_offset: f64,
    heading_error: f32,
    _reserved: u32,
});
codec_struct!(Belief {
    stamps: StampChain,
    step: u64,
    x: f64,
    y: f64,
    yaw: f64,
    state: u32,
    probability: f32,
    mode: u32,
    flags: u32,
    state_count: u32,
    observation_count: u32,
    entropy: f32,
    surprise: f32,
    top_len: u32,
    _reserved: u32,
    top_states: [u32; Belief::TOP_K],
    top_probabilities: [f32; Belief::TOP_K],
    heading_offset: f64,
    odom_x: f64,
    odom_y: f64,
});
codec_struct!(Goal {
    stamps: StampChain,
    seq: u64,
    x: f64,
    y: f64,
    yaw: f64,
    tolerance: f64,
    target_state: u32,
    action: u32,
});
codec_struct!(MotionResult {
    stamps: StampChain,
    seq: u64,
    x: f64,
    y: f64,
    yaw: f64,
    distance: f64,
    outcome: u32,
    _reserved: u32,
});
codec_struct!(CmdVel {
    stamps: StampChain,
    linear: f64,
    angular: f64,
});
codec_struct!(SimStatus {
    stamps: StampChain,
    x: f64,
    y: f64,
    yaw: f64,
    distance: f64,
    covered_m2: f64,
    reachable_m2: f64,
    sim_time: f64,
    collisions: u32,
    captures: u32,
    origin_x: f64,
    origin_y: f64,
    origin_yaw: f64,
});

const STAMP_SCHEMA: &str =
    "StampChain = sensor_ns, ingest_ns, observation_ns, decision_ns, control_ns: u64\n";

impl Message {
    /// Every kind, as named by [`Message::kind`].
    pub const KINDS: [&'static str; 10] = [
        "start",
        "odom",
        "scan",
        "panorama",
        "observation",
        "belief",
        "goal",
        "motion_result",
        "cmd_vel",
        "sim_status",
    ];

    /// The topic name (`start` for [`Message::Start`]).
    pub fn kind(&self) -> &'static str {
        match self {
            Message::Start => "start",
            Message::Odom(_) => "odom",
            Message::Scan(_) => "scan",
            Message::Panorama(..) => "panorama",
            Message::Observation(_) => "observation",
            Message::Belief(_) => "belief",
            Message::Goal(_) => "goal",
            Message::MotionResult(_) => "motion_result",
            Message::CmdVel(_) => "cmd_vel",
            Message::SimStatus(_) => "sim_status",
        }
    }

    /// The `aifnav::` type name of a kind (its iceoryx2 `type_name`).
    pub fn type_name(kind: &str) -> Option<&'static str> {
        Some(match kind {
            "start" => "aifnav::Start",
            "odom" => "aifnav::Odom",
            "scan" => "aifnav::Scan",
            "panorama" => "aifnav::Panorama",
            "observation" => "aifnav::Observation",
            "belief" => "aifnav::Belief",
            "goal" => "aifnav::Goal",
            "motion_result" => "aifnav::MotionResult",
            "cmd_vel" => "aifnav::CmdVel",
            "sim_status" => "aifnav::SimStatus",
            _ => return None,
        })
    }

    /// The schema text of a kind: its fields in encoding order.
    pub fn schema(kind: &str) -> Option<String> {
        let fields = match kind {
            "start" => "(no fields: the run starts)\n",
            "odom" => Odom::SCHEMA,
            "scan" => Scan::SCHEMA,
            "panorama" => {
                return Some(format!(
                    "{}pixels: [u8] (the rest of the payload)\n{STAMP_SCHEMA}",
                    PanoramaHeader::SCHEMA
                ));
            }
            "observation" => Observation::SCHEMA,
            "belief" => Belief::SCHEMA,
            "goal" => Goal::SCHEMA,
            "motion_result" => MotionResult::SCHEMA,
            "cmd_vel" => CmdVel::SCHEMA,
            "sim_status" => SimStatus::SCHEMA,
            _ => return None,
        };
        Some(format!("{fields}{STAMP_SCHEMA}"))
    }

    /// The message's bytes (see the module docs).
    pub fn encode(&self) -> Vec<u8> {
        let mut w = Vec::new();
        match self {
            Message::Start => {}
            Message::Odom(m) => m.put(&mut w),
            Message::Scan(m) => m.put(&mut w),
            Message::Panorama(h, px) => {
                h.put(&mut w);
                w.extend_from_slice(px);
            }
            Message::Observation(m) => m.put(&mut w),
            Message::Belief(m) => m.put(&mut w),
            Message::Goal(m) => m.put(&mut w),
            Message::MotionResult(m) => m.put(&mut w),
            Message::CmdVel(m) => m.put(&mut w),
            Message::SimStatus(m) => m.put(&mut w),
        }
        w
    }

    /// The message of kind `kind` from its bytes.
    pub fn decode(kind: &str, bytes: &[u8]) -> Result<Self, DecodeError> {
        let Some(k) = Self::KINDS.into_iter().find(|k| *k == kind) else {
            return Err(DecodeError::UnknownKind(kind.to_owned()));
        };
        let mut r = Reader {
            kind: k,
            bytes,
            at: 0,
        };
        let m = match k {
            "start" => Message::Start,
            "odom" => Message::Odom(Codec::get(&mut r)?),
            "scan" => Message::Scan(Box::new(Codec::get(&mut r)?)),
            "panorama" => {
                let h = PanoramaHeader::get(&mut r)?;
                Message::Panorama(h, r.rest().to_vec())
            }
            "observation" => Message::Observation(Codec::get(&mut r)?),
            "belief" => Message::Belief(Codec::get(&mut r)?),
            "goal" => Message::Goal(Codec::get(&mut r)?),
            "motion_result" => Message::MotionResult(Codec::get(&mut r)?),
            "cmd_vel" => Message::CmdVel(Codec::get(&mut r)?),
            _ => Message::SimStatus(Codec::get(&mut r)?),
        };
        r.finish()?;
        Ok(m)
    }

    /// A 64-bit FNV-1a digest of the kind and the encoded bytes: what a replay compares.
    /// FNV-1a is fixed by its definition, so a recording stays checkable by later builds.
    pub fn digest(&self) -> u64 {
        let mut h = Fnv::default();
        h.write(self.kind().as_bytes());
        h.write(&[0]);
        h.write(&self.encode());
        h.0
    }
}

/// FNV-1a, 64 bits.
struct Fnv(u64);

impl Default for Fnv {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aifnav_messages::PixelEncoding;

    fn stamps() -> StampChain {
        StampChain {
            sensor_ns: 1,
            ingest_ns: 2,
            observation_ns: 3,
            decision_ns: 4,
            control_ns: 5,
        }
    }

    fn samples() -> Vec<Message> {
        let scan = Scan::full_circle(stamps(), 0.1, 3.5, &[1.5, 2.0, 0.25]).unwrap();
        let h = PanoramaHeader::new(stamps(), 0.5, 4, 2, PixelEncoding::Rgb8).unwrap();
        vec![
            Message::Start,
            Message::Odom(Odom::new(stamps(), 1.0, -2.0, 0.3, 0.1, -0.2)),
            Message::Scan(Box::new(scan)),
            Message::Panorama(h, (0..24).collect()),
            Message::Observation(
                Observation::new(
                    stamps(),
                    7,
                    true,
                    0.5,
                    &[1.0, 2.0, 3.0, 4.0],
                    (1.0, -2.0, 0.3),
                    3.5,
                )
                .unwrap(),
            ),
            Message::Belief(Belief::default()),
            Message::CmdVel(CmdVel::new(stamps(), 0.2, -0.1)),
            Message::SimStatus(SimStatus::default()),
        ]
    }

    #[test]
    fn every_message_round_trips_and_digests_tell_them_apart() {
        let mut digests = Vec::new();
        for m in samples() {
            let bytes = m.encode();
            let back = Message::decode(m.kind(), &bytes).unwrap();
            assert_eq!(back, m);
            assert!(Message::schema(m.kind()).unwrap().contains("sensor_ns"));
            assert!(
                Message::type_name(m.kind())
                    .unwrap()
                    .starts_with("aifnav::")
            );
            digests.push(m.digest());
        }
        let mut unique = digests.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), digests.len());
    }

    #[test]
    fn one_changed_field_changes_the_digest() {
        let a = Message::Odom(Odom::new(stamps(), 1.0, -2.0, 0.3, 0.1, -0.2));
        let b = Message::Odom(Odom::new(stamps(), 1.0, -2.0, 0.3, 0.1, -0.200_000_1));
        assert_ne!(a.digest(), b.digest());
    }

    #[test]
    fn short_long_and_unknown_payloads_are_refused() {
        let m = Message::CmdVel(CmdVel::new(stamps(), 0.2, -0.1));
        let mut bytes = m.encode();
        let e = Message::decode("cmd_vel", &bytes[..bytes.len() - 3]).unwrap_err();
        assert!(
            matches!(
                e,
                DecodeError::Truncated {
                    kind: "cmd_vel",
                    ..
                }
            ),
            "{e}"
        );
        bytes.push(0);
        let e = Message::decode("cmd_vel", &bytes).unwrap_err();
        assert_eq!(
            e,
            DecodeError::Trailing {
                kind: "cmd_vel",
                extra: 1
            }
        );
        let e = Message::decode("teleport", &[]).unwrap_err();
        assert!(e.to_string().contains("teleport"), "{e}");
    }
}
