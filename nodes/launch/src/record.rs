//! Recording an in-process run as MCAP (`run.mcap` in the output folder), so that
//! [`crate::replay`] can re-run it input by input and tools that read MCAP (Foxglove, the
//! `mcap` CLI, PyPI `mcap`) can open it.
//!
//! # Layout
//! - Metadata `aifnav.run` (first): `format` (`1`) and `spec`, the [`RunSpec`] as JSON.
//! - One channel per adapter input, topic `/<adapter>/<kind>` (e.g. `/sim/cmd_vel`,
//!   `/perception/panorama`), schema named by the message's `aifnav::` type name (schema
//!   encoding `aifnav-fields`: the field list of [`Message::schema`]), message encoding
//!   `aifnav-le/1` ([`crate::lockstep::message`]). Each delivery is one message: sequence
//!   = the input's index (the replay "step"), log and publish time = the simulated host
//!   time it was delivered at.
//! - Channel `/digests` (schema `aifnav::OutputDigests`): after every input, with the same
//!   sequence and time, what the adapter published in answer: `count: u32`, then per output
//!   `kind: u32` (index in [`Message::KINDS`]) and `digest: u64` ([`Message::digest`]).
//! - Metadata `aifnav.end` (last): `inputs` (the count) and `stop_reason`. A recording
//!   without it was not closed and is refused.
//!
//! Chunks are uncompressed (the crate's compression features pull in C libraries) and
//! carry CRCs, which the replay checks.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::lockstep::message::{Message, Target};
use crate::lockstep::spec::RunSpec;

/// The recording's file name in the output folder.
pub const RECORDING_FILE: &str = "run.mcap";
/// Format version in `aifnav.run`.
pub const FORMAT: u32 = 1;
/// Metadata record names.
pub const RUN_METADATA: &str = "aifnav.run";
pub const END_METADATA: &str = "aifnav.end";
/// The digest channel.
pub const DIGEST_TOPIC: &str = "/digests";
/// Schema encoding of the field lists.
pub const SCHEMA_ENCODING: &str = "aifnav-fields";
/// The MCAP profile.
pub const PROFILE: &str = "aifnav";

const DIGEST_SCHEMA: &str = "count: u32\nthen count times:\n  kind: u32 (index in start, odom, scan, panorama, observation, belief, goal, motion_result, cmd_vel, sim_status)\n  digest: u64 (FNV-1a 64 of the kind, a 0 byte and the aifnav-le/1 bytes)\n";

/// Why a recording could not be written.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file cannot be created.
    #[error("cannot create {path}: {source}")]
    Create {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("writing {path}: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: mcap::McapError,
    },
    /// The run specification could not be serialised.
    #[error("serialising the run specification: {0}")]
    Spec(#[source] serde_json::Error),
    /// More inputs than MCAP sequence numbers.
    #[error("input {0}: more inputs than a recording can number (u32)")]
    TooManyInputs(u64),
}

/// The recording being written.
pub struct Recorder {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channels: HashMap<(Target, &'static str), u16>,
    schemas: HashMap<&'static str, u16>,
    digests: u16,
}

impl Recorder {
    /// Creates the file and writes the run's specification.
    pub fn create(path: &Path, spec: &RunSpec) -> Result<Self, RecordError> {
        let file = File::create(path).map_err(|source| RecordError::Create {
            path: path.to_path_buf(),
            source,
        })?;
        let wr = |source| RecordError::Write {
            path: path.to_path_buf(),
            source,
        };
        let mut writer = mcap::WriteOptions::new()
            .profile(PROFILE)
            .compression(None)
            .create(BufWriter::new(file))
            .map_err(wr)?;
        let spec_json = serde_json::to_string(spec).map_err(RecordError::Spec)?;
        writer
            .write_metadata(&mcap::records::Metadata {
                name: RUN_METADATA.to_owned(),
                metadata: BTreeMap::from([
                    ("format".to_owned(), FORMAT.to_string()),
                    ("spec".to_owned(), spec_json),
                ]),
            })
            .map_err(wr)?;
        let schema = writer
            .add_schema(
                "aifnav::OutputDigests",
                SCHEMA_ENCODING,
                DIGEST_SCHEMA.as_bytes(),
            )
            .map_err(wr)?;
        let digests = writer
            .add_channel(
                schema,
                DIGEST_TOPIC,
                crate::lockstep::message::ENCODING,
                &BTreeMap::new(),
            )
            .map_err(wr)?;
        Ok(Self {
            path: path.to_path_buf(),
            writer,
            channels: HashMap::new(),
            schemas: HashMap::new(),
            digests,
        })
    }

    fn write_error(&self, source: mcap::McapError) -> RecordError {
        RecordError::Write {
            path: self.path.clone(),
            source,
        }
    }

    fn channel(&mut self, target: Target, kind: &'static str) -> Result<u16, RecordError> {
        if let Some(&id) = self.channels.get(&(target, kind)) {
            return Ok(id);
        }
        let schema = match self.schemas.get(kind) {
            Some(&id) => id,
            None => {
                let name = Message::type_name(kind).unwrap_or("aifnav::Unknown");
                let text = Message::schema(kind).unwrap_or_default();
                let id = self
                    .writer
                    .add_schema(name, SCHEMA_ENCODING, text.as_bytes())
                    .map_err(|e| self.write_error(e))?;
                self.schemas.insert(kind, id);
                id
            }
        };
        let meta = BTreeMap::from([
            ("adapter".to_owned(), target.as_str().to_owned()),
            ("kind".to_owned(), kind.to_owned()),
        ]);
        let id = self
            .writer
            .add_channel(
                schema,
                &format!("/{}/{kind}", target.as_str()),
                crate::lockstep::message::ENCODING,
                &meta,
            )
            .map_err(|e| self.write_error(e))?;
        self.channels.insert((target, kind), id);
        Ok(id)
    }

    /// Records input `step`: `m` delivered to `target` at `now_ns`, and the digests of
    /// `outputs`, what it published in answer.
    pub fn input(
        &mut self,
        step: u64,
        target: Target,
        m: &Message,
        now_ns: u64,
        outputs: &[Message],
    ) -> Result<(), RecordError> {
        let sequence = u32::try_from(step).map_err(|_| RecordError::TooManyInputs(step))?;
        let channel_id = self.channel(target, m.kind())?;
        let header = |channel_id| mcap::records::MessageHeader {
            channel_id,
            sequence,
            log_time: now_ns,
            publish_time: now_ns,
        };
        self.writer
            .write_to_known_channel(&header(channel_id), &m.encode())
            .map_err(|e| self.write_error(e))?;
        let digests = encode_digests(outputs);
        self.writer
            .write_to_known_channel(&header(self.digests), &digests)
            .map_err(|e| self.write_error(e))
    }

    /// Writes the end record and closes the file; returns its path.
    pub fn finish(mut self, inputs: u64, stop_reason: &str) -> Result<PathBuf, RecordError> {
        self.writer
            .write_metadata(&mcap::records::Metadata {
                name: END_METADATA.to_owned(),
                metadata: BTreeMap::from([
                    ("inputs".to_owned(), inputs.to_string()),
                    ("stop_reason".to_owned(), stop_reason.to_owned()),
                ]),
            })
            .map_err(|e| self.write_error(e))?;
        self.writer.finish().map_err(|e| self.write_error(e))?;
        Ok(self.path)
    }
}

/// One output's kind and digest.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OutputDigest {
    /// Index in [`Message::KINDS`].
    pub kind: u32,
    pub digest: u64,
}

impl OutputDigest {
    pub fn of(m: &Message) -> Self {
        let kind = Message::KINDS
            .iter()
            .position(|k| *k == m.kind())
            .unwrap_or(usize::MAX);
        Self {
            kind: u32::try_from(kind).unwrap_or(u32::MAX),
            digest: m.digest(),
        }
    }

    /// The kind's name.
    pub fn kind_name(&self) -> &'static str {
        usize::try_from(self.kind)
            .ok()
            .and_then(|k| Message::KINDS.get(k))
            .copied()
            .unwrap_or("unknown")
    }
}

/// The `/digests` payload of `outputs`.
pub fn encode_digests(outputs: &[Message]) -> Vec<u8> {
    let mut w = Vec::with_capacity(4 + 12 * outputs.len());
    w.extend_from_slice(&(outputs.len() as u32).to_le_bytes());
    for o in outputs {
        let d = OutputDigest::of(o);
        w.extend_from_slice(&d.kind.to_le_bytes());
        w.extend_from_slice(&d.digest.to_le_bytes());
    }
    w
}

/// Reads a `/digests` payload; `None` if it is malformed.
pub fn decode_digests(bytes: &[u8]) -> Option<Vec<OutputDigest>> {
    let n = u32::from_le_bytes(bytes.get(..4)?.try_into().ok()?) as usize;
    let body = &bytes[4..];
    if body.len() != n.checked_mul(12)? {
        return None;
    }
    Some(
        body.chunks_exact(12)
            .map(|c| OutputDigest {
                kind: u32::from_le_bytes(c[..4].try_into().expect("4 bytes")),
                digest: u64::from_le_bytes(c[4..].try_into().expect("8 bytes")),
            })
            .collect(),
    )
}
