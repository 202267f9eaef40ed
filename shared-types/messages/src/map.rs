//! `map`: the agent's cognitive map (inference -> gateway, for RViz). The service is a
//! `[u8]` slice service with a [`MapHeader`] user header, like the panorama:
//! `publish_subscribe::<[u8]>().user_header::<MapHeader>()`.
//!
//! The payload is `state_count` [`MapState`] records followed by `edge_count` [`MapEdge`]
//! records, each field little-endian, in declaration order, padding written as zero
//! ([`MapState::BYTES`] = 32 and [`MapEdge::BYTES`] = 16 bytes a record). A message holds
//! at most [`MapHeader::MAX_STATES`] states and [`MapHeader::MAX_EDGES`] edges; a larger
//! map is cut to the states nearest the believed state (and the edges between them), and
//! `total_states` says how many states the map has, `total_edges` how many edges leave the
//! states sent (the map's edges when every state is sent). [`CognitiveMap`] is the owned,
//! validated form: [`CognitiveMap::header`] and [`CognitiveMap::write_payload`] to send,
//! [`CognitiveMap::decode`] to receive.

use std::collections::HashSet;

use crate::zero_copy::ZeroCopySend;

use super::error::{FieldName, MessageError, check};
use super::panorama::ByteSink;
use super::stamp::StampChain;

code_enum! {
    /// The frame a map's positions are in.
    pub enum MapFrame in "MapHeader.frame" {
        /// The model's believed frame (odometry corrected onto the map), the frame of
        /// [`crate::Belief`]'s `x`, `y`.
        Believed = 1,
    }
}

code_enum! {
    /// Whether a state was visited or only imagined.
    pub enum MapStateStatus in "MapState.status" {
        /// The robot has been there.
        Visited = 1,
        /// Predicted from the lidar, not yet visited.
        Imagined = 2,
    }
}

/// Describes the records that travel with it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("aifnav::MapHeader")]
pub struct MapHeader {
    /// Stamps: the chain of the step's observation, with `decision_ns` set.
    pub stamps: StampChain,
    /// Step counter of the agent when the map was taken (the [`crate::Belief`]'s).
    pub step: u64,
    /// The most likely state, or [`MapHeader::NO_STATE`]; one of the payload's states.
    pub believed: u32,
    /// [`MapState`] records in the payload, `0..=MAX_STATES`.
    pub state_count: u32,
    /// [`MapEdge`] records in the payload, `0..=MAX_EDGES`.
    pub edge_count: u32,
    /// States in the whole map (`>= state_count`; more when the message was cut).
    pub total_states: u32,
    /// Edges of probability `>= edge_floor` leaving the states sent (`>= edge_count`): the
    /// whole map's when every state is sent (`total_states == state_count`).
    pub total_edges: u32,
    /// [`MapFrame`] code.
    pub frame: u32,
    /// Edges below this transition probability are left out, `[0, 1]`.
    pub edge_floor: f32,
    /// Explicit padding; write 0.
    pub _reserved: u32,
}

const _: () = assert!(size_of::<MapHeader>() == 80);
const _: () = assert!(align_of::<MapHeader>() == 8);

/// One state of a map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapState {
    /// State id (the model's, as in [`crate::Belief`]'s `state`), below `total_states`.
    pub id: u32,
    /// [`MapStateStatus`] code.
    pub status: u32,
    /// The observation (view) most often seen there, or [`MapState::NO_OBSERVATION`].
    pub observation: u32,
    /// Position, metres, finite (the header's frame).
    pub x: f64,
    /// Position, metres, finite.
    pub y: f64,
}

/// One transition of a map: the largest `P(to | from, heading)` over the headings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapEdge {
    /// From state id (one of the message's states).
    pub from: u32,
    /// To state id (one of the message's states, not `from`).
    pub to: u32,
    /// Transition probability, `[edge_floor, 1]`.
    pub probability: f32,
}

impl MapState {
    /// Bytes of a record: `id`, `status`, `observation`, 4 bytes of padding, `x`, `y`.
    pub const BYTES: usize = 32;
    /// `observation` of a state with none (never visited).
    pub const NO_OBSERVATION: u32 = u32::MAX;

    /// A state record (`observation`: [`Self::NO_OBSERVATION`] for `None`).
    pub fn new(id: u32, status: MapStateStatus, observation: Option<u32>, x: f64, y: f64) -> Self {
        Self {
            id,
            status: status.code(),
            observation: observation.unwrap_or(Self::NO_OBSERVATION),
            x,
            y,
        }
    }

    /// The status, if its code is known.
    pub fn status(&self) -> Result<MapStateStatus, MessageError> {
        MapStateStatus::try_from(self.status)
    }

    /// The observation, if any.
    pub fn observation(&self) -> Option<u32> {
        (self.observation != Self::NO_OBSERVATION).then_some(self.observation)
    }

    fn write(&self, out: &mut (impl ByteSink + ?Sized), at: usize) {
        let mut w = Writer { out, at };
        w.put(&self.id.to_le_bytes());
        w.put(&self.status.to_le_bytes());
        w.put(&self.observation.to_le_bytes());
        w.put(&[0; 4]);
        w.put(&self.x.to_le_bytes());
        w.put(&self.y.to_le_bytes());
    }

    fn read(b: &[u8]) -> Self {
        Self {
            id: u32_at(b, 0),
            status: u32_at(b, 4),
            observation: u32_at(b, 8),
            x: f64::from_le_bytes(array_at(b, 16)),
            y: f64::from_le_bytes(array_at(b, 24)),
        }
    }
}

impl MapEdge {
    /// Bytes of a record: `from`, `to`, `probability`, 4 bytes of padding.
    pub const BYTES: usize = 16;

    /// An edge record.
    pub fn new(from: u32, to: u32, probability: f32) -> Self {
        Self {
            from,
            to,
            probability,
        }
    }

    fn write(&self, out: &mut (impl ByteSink + ?Sized), at: usize) {
        let mut w = Writer { out, at };
        w.put(&self.from.to_le_bytes());
        w.put(&self.to.to_le_bytes());
        w.put(&self.probability.to_le_bytes());
        w.put(&[0; 4]);
    }

    fn read(b: &[u8]) -> Self {
        Self {
            from: u32_at(b, 0),
            to: u32_at(b, 4),
            probability: f32::from_le_bytes(array_at(b, 8)),
        }
    }
}

struct Writer<'a, O: ByteSink + ?Sized> {
    out: &'a mut O,
    at: usize,
}

impl<O: ByteSink + ?Sized> Writer<'_, O> {
    fn put(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.out.set(self.at, b);
            self.at += 1;
        }
    }
}

fn array_at<const N: usize>(b: &[u8], at: usize) -> [u8; N] {
    let mut a = [0; N];
    a.copy_from_slice(&b[at..at + N]);
    a
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(array_at(b, at))
}

impl MapHeader {
    /// Most states a message holds.
    pub const MAX_STATES: usize = 2048;
    /// Most edges a message holds.
    pub const MAX_EDGES: usize = 8192;
    /// Largest payload, bytes (192 KiB).
    pub const MAX_PAYLOAD_BYTES: usize =
        Self::MAX_STATES * MapState::BYTES + Self::MAX_EDGES * MapEdge::BYTES;
    /// `believed` when the map is empty.
    pub const NO_STATE: u32 = u32::MAX;

    /// The frame, if its code is known.
    pub fn frame(&self) -> Result<MapFrame, MessageError> {
        MapFrame::try_from(self.frame)
    }

    /// Bytes the payload must have.
    pub fn payload_len(&self) -> usize {
        self.state_count as usize * MapState::BYTES + self.edge_count as usize * MapEdge::BYTES
    }

    /// Checks the header alone: frame, counts within capacity and totals, edge floor.
    pub fn validate(&self) -> Result<(), MessageError> {
        let f = FieldName::new;
        self.frame()?;
        check::capacity(
            f("MapHeader.state_count"),
            self.state_count as usize,
            Self::MAX_STATES,
        )?;
        check::capacity(
            f("MapHeader.edge_count"),
            self.edge_count as usize,
            Self::MAX_EDGES,
        )?;
        for (name, total, count, count_name) in [
            (
                "MapHeader.total_states",
                self.total_states,
                self.state_count,
                "state_count",
            ),
            (
                "MapHeader.total_edges",
                self.total_edges,
                self.edge_count,
                "edge_count",
            ),
        ] {
            if total < count {
                return Err(MessageError::Inconsistent {
                    field: f(name),
                    value: total.into(),
                    reason: format!("below MapHeader.{count_name} = {count}"),
                });
            }
        }
        check::within(f("MapHeader.edge_floor"), self.edge_floor.into(), 0.0, 1.0)?;
        if self.believed != Self::NO_STATE && self.state_count == 0 {
            return Err(MessageError::Inconsistent {
                field: f("MapHeader.believed"),
                value: self.believed.into(),
                reason: "the message has no states".into(),
            });
        }
        Ok(())
    }
}

impl Default for MapHeader {
    /// An empty map in the believed frame.
    fn default() -> Self {
        Self {
            stamps: StampChain::default(),
            step: 0,
            believed: Self::NO_STATE,
            state_count: 0,
            edge_count: 0,
            total_states: 0,
            total_edges: 0,
            frame: MapFrame::Believed.code(),
            edge_floor: 0.0,
            _reserved: 0,
        }
    }
}

/// A map message in owned form: the header's fields and the records.
#[derive(Debug, Clone, PartialEq)]
pub struct CognitiveMap {
    /// The header's stamps.
    pub stamps: StampChain,
    /// The agent's step.
    pub step: u64,
    /// The most likely state, if any (one of `states`).
    pub believed: Option<u32>,
    /// States in the whole map.
    pub total_states: u32,
    /// Edges `>= edge_floor` in the whole map.
    pub total_edges: u32,
    /// The frame of the positions.
    pub frame: MapFrame,
    /// The probability below which edges are left out.
    pub edge_floor: f32,
    /// At most [`MapHeader::MAX_STATES`].
    pub states: Vec<MapState>,
    /// At most [`MapHeader::MAX_EDGES`].
    pub edges: Vec<MapEdge>,
}

impl Default for CognitiveMap {
    fn default() -> Self {
        Self {
            stamps: StampChain::default(),
            step: 0,
            believed: None,
            total_states: 0,
            total_edges: 0,
            frame: MapFrame::Believed,
            edge_floor: 0.0,
            states: Vec::new(),
            edges: Vec::new(),
        }
    }
}

impl CognitiveMap {
    /// The header that travels with [`Self::write_payload`]'s bytes (counts saturate at
    /// `u32::MAX`: an oversized map fails [`Self::validate`] first).
    pub fn header(&self) -> MapHeader {
        let count = |n: usize| u32::try_from(n).unwrap_or(u32::MAX);
        MapHeader {
            stamps: self.stamps,
            step: self.step,
            believed: self.believed.unwrap_or(MapHeader::NO_STATE),
            state_count: count(self.states.len()),
            edge_count: count(self.edges.len()),
            total_states: self.total_states,
            total_edges: self.total_edges,
            frame: self.frame.code(),
            edge_floor: self.edge_floor,
            _reserved: 0,
        }
    }

    /// Bytes of the payload.
    pub fn payload_len(&self) -> usize {
        self.states.len() * MapState::BYTES + self.edges.len() * MapEdge::BYTES
    }

    /// Writes the records into `out` (exactly [`Self::payload_len`] bytes; every byte is
    /// written).
    pub fn write_payload(&self, out: &mut (impl ByteSink + ?Sized)) {
        for (i, s) in self.states.iter().enumerate() {
            s.write(out, i * MapState::BYTES);
        }
        let at = self.states.len() * MapState::BYTES;
        for (i, e) in self.edges.iter().enumerate() {
            e.write(out, at + i * MapEdge::BYTES);
        }
    }

    /// The payload as a vector of bytes.
    pub fn payload(&self) -> Vec<u8> {
        let mut out = vec![0; self.payload_len()];
        self.write_payload(&mut out);
        out
    }

    /// A received message: the header and payload checked, then every record.
    pub fn decode(header: &MapHeader, payload: &[u8]) -> Result<Self, MessageError> {
        header.validate()?;
        let expected = header.payload_len();
        if payload.len() != expected {
            return Err(MessageError::Inconsistent {
                field: FieldName::new("MapHeader.payload"),
                value: payload.len() as f64,
                reason: format!(
                    "{} states and {} edges require {expected} bytes",
                    header.state_count, header.edge_count
                ),
            });
        }
        let (s, e) = payload.split_at(header.state_count as usize * MapState::BYTES);
        let map = Self {
            stamps: header.stamps,
            step: header.step,
            believed: (header.believed != MapHeader::NO_STATE).then_some(header.believed),
            total_states: header.total_states,
            total_edges: header.total_edges,
            frame: header.frame()?,
            edge_floor: header.edge_floor,
            states: s
                .chunks_exact(MapState::BYTES)
                .map(MapState::read)
                .collect(),
            edges: e.chunks_exact(MapEdge::BYTES).map(MapEdge::read).collect(),
        };
        map.validate()?;
        Ok(map)
    }

    /// Checks the header's fields, every state (finite position, known status, id below
    /// `total_states`, no id twice), every edge (both ends among the states, not a
    /// self-loop, probability within `[edge_floor, 1]`) and the believed state.
    pub fn validate(&self) -> Result<(), MessageError> {
        self.header().validate()?;
        let mut ids = HashSet::with_capacity(self.states.len());
        for (i, s) in self.states.iter().enumerate() {
            check::finite(FieldName::at("MapState.x", i), s.x)?;
            check::finite(FieldName::at("MapState.y", i), s.y)?;
            MapStateStatus::try_from(s.status).map_err(|_| MessageError::UnknownCode {
                field: FieldName::at("MapState.status", i),
                code: s.status,
                kind: "MapStateStatus",
            })?;
            let inconsistent = |reason: String| MessageError::Inconsistent {
                field: FieldName::at("MapState.id", i),
                value: s.id.into(),
                reason,
            };
            if s.id >= self.total_states {
                return Err(inconsistent(format!(
                    "not below MapHeader.total_states = {}",
                    self.total_states
                )));
            }
            if !ids.insert(s.id) {
                return Err(inconsistent("a state with this id came earlier".into()));
            }
        }
        let unknown = |field: FieldName, id: u32| MessageError::Inconsistent {
            field,
            value: id.into(),
            reason: "no state of the message has this id".into(),
        };
        for (i, e) in self.edges.iter().enumerate() {
            for (name, id) in [("MapEdge.from", e.from), ("MapEdge.to", e.to)] {
                if !ids.contains(&id) {
                    return Err(unknown(FieldName::at(name, i), id));
                }
            }
            if e.from == e.to {
                return Err(MessageError::Inconsistent {
                    field: FieldName::at("MapEdge.to", i),
                    value: e.to.into(),
                    reason: "equals MapEdge.from (self-loops are not drawn)".into(),
                });
            }
            check::within(
                FieldName::at("MapEdge.probability", i),
                e.probability.into(),
                self.edge_floor.into(),
                1.0,
            )?;
        }
        if let Some(b) = self.believed
            && !ids.contains(&b)
        {
            return Err(unknown(FieldName::new("MapHeader.believed"), b));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map() -> CognitiveMap {
        use MapStateStatus::{Imagined, Visited};
        CognitiveMap {
            stamps: StampChain::ingest(5, 10).decided(20),
            step: 12,
            believed: Some(4),
            total_states: 9,
            total_edges: 5,
            edge_floor: 0.05,
            states: vec![
                MapState::new(4, Visited, Some(2), 0.0, -1.0),
                MapState::new(1, Visited, Some(0), 1.0, -1.0),
                MapState::new(8, Imagined, None, 2.0, -1.0),
            ],
            edges: vec![MapEdge::new(4, 1, 0.9), MapEdge::new(1, 8, 0.05)],
            ..CognitiveMap::default()
        }
    }

    /// The error of decoding `m`'s header and payload.
    fn decode_err(m: &CognitiveMap) -> MessageError {
        CognitiveMap::decode(&m.header(), &m.payload()).unwrap_err()
    }

    #[test]
    fn round_trip() {
        let m = map();
        m.validate().unwrap();
        let bytes = m.payload();
        assert_eq!(bytes.len(), 3 * 32 + 2 * 16);
        // Little-endian records, padding zero.
        assert_eq!(&bytes[..4], &4u32.to_le_bytes());
        assert_eq!(&bytes[12..16], &[0; 4]);
        assert_eq!(&bytes[16..24], &0.0f64.to_le_bytes());
        assert_eq!(&bytes[96..100], &4u32.to_le_bytes());
        assert_eq!(&bytes[104..108], &0.9f32.to_le_bytes());
        let back = CognitiveMap::decode(&m.header(), &bytes).unwrap();
        assert_eq!(back, m);
        assert_eq!(back.states[2].status().unwrap(), MapStateStatus::Imagined);
        assert_eq!(back.states[2].observation(), None);
        assert_eq!(back.states[0].observation(), Some(2));
        // The empty map is valid too.
        let empty = CognitiveMap::default();
        assert_eq!(CognitiveMap::decode(&empty.header(), &[]).unwrap(), empty);
        assert_eq!(MapHeader::default(), empty.header());
    }

    #[test]
    fn rejects_bad_headers() {
        let ok = map().header();
        let payload = map().payload();
        let err = |h: MapHeader| CognitiveMap::decode(&h, &payload).unwrap_err();
        let e = err(MapHeader { frame: 0, ..ok });
        assert!(
            matches!(e, MessageError::UnknownCode { code: 0, .. }),
            "{e}"
        );
        assert_eq!(e.field(), FieldName::new("MapHeader.frame"));
        let e = err(MapHeader {
            state_count: MapHeader::MAX_STATES as u32 + 1,
            total_states: u32::MAX,
            ..ok
        });
        assert!(matches!(e, MessageError::OverCapacity { .. }), "{e}");
        assert_eq!(e.field(), FieldName::new("MapHeader.state_count"));
        let e = err(MapHeader {
            edge_count: MapHeader::MAX_EDGES as u32 + 1,
            total_edges: u32::MAX,
            ..ok
        });
        assert_eq!(e.field(), FieldName::new("MapHeader.edge_count"));
        let e = err(MapHeader {
            total_states: 2,
            ..ok
        });
        assert!(
            e.to_string()
                .contains("MapHeader.total_states = 2: below MapHeader.state_count = 3"),
            "{e}"
        );
        let e = err(MapHeader {
            total_edges: 1,
            ..ok
        });
        assert_eq!(e.field(), FieldName::new("MapHeader.total_edges"));
        for floor in [f32::NAN, -0.1, 1.5] {
            let e = err(MapHeader {
                edge_floor: floor,
                ..ok
            });
            assert_eq!(e.field(), FieldName::new("MapHeader.edge_floor"), "{floor}");
        }
        let e = CognitiveMap::decode(
            &MapHeader {
                believed: 0,
                ..MapHeader::default()
            },
            &[],
        )
        .unwrap_err();
        assert_eq!(e.field(), FieldName::new("MapHeader.believed"));
        let e = CognitiveMap::decode(&ok, &payload[..payload.len() - 1]).unwrap_err();
        assert!(
            e.to_string()
                .contains("MapHeader.payload = 127: 3 states and 2 edges require 128 bytes"),
            "{e}"
        );
    }

    #[test]
    fn rejects_bad_states() {
        let mut m = map();
        m.states[1].x = f64::INFINITY;
        assert_eq!(decode_err(&m).field(), FieldName::at("MapState.x", 1));
        let mut m = map();
        m.states[2].y = f64::NAN;
        assert_eq!(decode_err(&m).field(), FieldName::at("MapState.y", 2));
        let mut m = map();
        m.states[0].status = 3;
        let e = decode_err(&m);
        assert!(
            e.to_string()
                .contains("MapState.status[0] = 3: unknown MapStateStatus code"),
            "{e}"
        );
        let mut m = map();
        m.states[2].id = 9;
        let e = decode_err(&m);
        assert_eq!(e.field(), FieldName::at("MapState.id", 2));
        assert!(e.to_string().contains("total_states = 9"), "{e}");
        let mut m = map();
        m.states[2].id = 4;
        let e = decode_err(&m);
        assert_eq!(e.field(), FieldName::at("MapState.id", 2));
        assert!(e.to_string().contains("came earlier"), "{e}");
        let mut m = map();
        m.believed = Some(7);
        assert_eq!(decode_err(&m).field(), FieldName::new("MapHeader.believed"));
    }

    #[test]
    fn rejects_bad_edges() {
        let mut m = map();
        m.edges[1].from = 7;
        assert_eq!(decode_err(&m).field(), FieldName::at("MapEdge.from", 1));
        let mut m = map();
        m.edges[0].to = 3;
        assert_eq!(decode_err(&m).field(), FieldName::at("MapEdge.to", 0));
        let mut m = map();
        m.edges[0].to = 4;
        let e = decode_err(&m);
        assert_eq!(e.field(), FieldName::at("MapEdge.to", 0));
        assert!(e.to_string().contains("self-loops"), "{e}");
        for p in [f32::NAN, 0.04, 1.01] {
            let mut m = map();
            m.edges[1].probability = p;
            assert_eq!(
                decode_err(&m).field(),
                FieldName::at("MapEdge.probability", 1),
                "{p}"
            );
        }
    }
}
