//! `aifnav replay FILE`: re-runs a recording ([`crate::record`]) by feeding every recorded
//! input to fresh adapters built from the recorded [`RunSpec`], in the recorded order and
//! at the recorded simulated time, and checks, input by input, that each adapter publishes
//! exactly what it published then (same kinds, same digests). It reports the first
//! divergence (input, adapter, message, output) or that every input replayed bit for bit.
//! `until_step` stops after that input, so a failure can be studied under a debugger with
//! the adapters in the state they had.
//!
//! A file that is not a complete recording (not MCAP, truncated, a failed chunk CRC, an
//! unknown channel or kind, a missing digest record, input count disagreeing with the end
//! record) is refused with [`ReplayError`] before or at the input concerned.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use mcap::read::Options;

use crate::lockstep::{BuildError, DecodeError, Hosts, Message, RunSpec, SpecError, Target};
use crate::record::{
    DIGEST_TOPIC, END_METADATA, FORMAT, OutputDigest, RUN_METADATA, decode_digests,
};

/// Options of a replay.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReplayOptions {
    /// Stop after the input with this index (inclusive).
    pub until_step: Option<u64>,
}

/// Where a replay first differed from the recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Divergence {
    /// Index of the input.
    pub step: u64,
    /// Simulated host time of the delivery, ns.
    pub time_ns: u64,
    /// The adapter it was delivered to.
    pub adapter: Target,
    /// The input's kind.
    pub input: &'static str,
    /// What differed.
    pub detail: String,
}

impl std::fmt::Display for Divergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "diverged at step {} (t = {:.3} s): {} given {}: {}",
            self.step,
            self.time_ns as f64 * 1e-9,
            self.adapter.as_str(),
            self.input,
            self.detail
        )
    }
}

/// The result of a replay.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ReplayOutcome {
    /// Every replayed input gave the recorded outputs.
    Identical {
        /// Inputs replayed.
        inputs: u64,
        /// Inputs in the recording.
        recorded: u64,
    },
    /// An input gave other outputs.
    Diverged(Divergence),
}

impl std::fmt::Display for ReplayOutcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ReplayOutcome::Identical { inputs, recorded } if inputs == recorded => {
                write!(f, "replayed {inputs} inputs bit for bit")
            }
            ReplayOutcome::Identical { inputs, recorded } => write!(
                f,
                "replayed {inputs} of {recorded} inputs bit for bit (stopped at step {})",
                inputs.saturating_sub(1)
            ),
            ReplayOutcome::Diverged(d) => write!(f, "{d}"),
        }
    }
}

/// Why a file cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The file cannot be read.
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file is not a complete MCAP file (no footer or summary: not MCAP, or truncated).
    #[error("{path} is not a complete recording (truncated, or not MCAP): {source}")]
    Incomplete {
        path: PathBuf,
        #[source]
        source: mcap::McapError,
    },
    /// The MCAP summary is missing (the writer did not finish).
    #[error("{path} has no summary section: the recording was not closed")]
    NoSummary { path: PathBuf },
    /// A record failed to parse or its CRC failed.
    #[error("{path} is corrupted: {source}")]
    Corrupt {
        path: PathBuf,
        #[source]
        source: mcap::McapError,
    },
    /// A metadata record is missing.
    #[error("{path} has no `{name}` metadata: not an aifnav recording, or not closed")]
    MissingMetadata { path: PathBuf, name: &'static str },
    /// A metadata field is missing or malformed.
    #[error("{path}: metadata {name}.{field} = {value:?}: {expected}")]
    BadMetadata {
        path: PathBuf,
        name: &'static str,
        field: &'static str,
        value: String,
        expected: &'static str,
    },
    /// The run specification does not parse.
    #[error("{path}: the run specification does not parse: {source}")]
    Spec {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    /// The run specification does not describe a run here.
    #[error("the recorded run cannot be set up: {0}")]
    Setup(#[source] SpecError),
    /// The adapters could not be built.
    #[error("the recorded run cannot be set up: {0}")]
    Build(#[source] BuildError),
    /// A message is on a channel this format does not have.
    #[error("step {step}: unknown channel `{topic}`")]
    UnknownChannel { step: u64, topic: String },
    /// An input's payload does not decode.
    #[error("step {step}: {source}")]
    Decode {
        step: u64,
        #[source]
        source: DecodeError,
    },
    /// Inputs and digests do not alternate with matching sequence numbers.
    #[error("step {step}: {what}")]
    Sequence { step: u64, what: String },
    /// Fewer or more inputs than the end record says.
    #[error("{path}: {found} inputs, the end record says {expected}")]
    Count {
        path: PathBuf,
        found: u64,
        expected: u64,
    },
}

fn metadata(
    path: &Path,
    bytes: &[u8],
    summary: &mcap::Summary,
    name: &'static str,
) -> Result<std::collections::BTreeMap<String, String>, ReplayError> {
    let idx = summary
        .metadata_indexes
        .iter()
        .find(|m| m.name == name)
        .ok_or_else(|| ReplayError::MissingMetadata {
            path: path.to_path_buf(),
            name,
        })?;
    mcap::read::metadata(bytes, idx)
        .map(|m| m.metadata)
        .map_err(|source| ReplayError::Corrupt {
            path: path.to_path_buf(),
            source,
        })
}

/// A recording's specification and input count, checked.
pub struct Recording {
    path: PathBuf,
    bytes: Vec<u8>,
    pub spec: RunSpec,
    /// Inputs the end record announces.
    pub inputs: u64,
    pub stop_reason: String,
}

impl Recording {
    /// Reads and checks the file's metadata (not the messages yet).
    pub fn open(path: &Path) -> Result<Self, ReplayError> {
        let bytes = std::fs::read(path).map_err(|source| ReplayError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let summary = mcap::Summary::read(&bytes)
            .map_err(|source| ReplayError::Incomplete {
                path: path.to_path_buf(),
                source,
            })?
            .ok_or_else(|| ReplayError::NoSummary {
                path: path.to_path_buf(),
            })?;
        let run = metadata(path, &bytes, &summary, RUN_METADATA)?;
        let bad = |name, field, value: Option<&String>, expected| ReplayError::BadMetadata {
            path: path.to_path_buf(),
            name,
            field,
            value: value.cloned().unwrap_or_default(),
            expected,
        };
        let format = run.get("format");
        if format.and_then(|f| f.parse::<u32>().ok()) != Some(FORMAT) {
            return Err(bad(RUN_METADATA, "format", format, "1"));
        }
        let spec_json = run
            .get("spec")
            .ok_or_else(|| bad(RUN_METADATA, "spec", None, "the run specification"))?;
        let spec: RunSpec =
            serde_json::from_str(spec_json).map_err(|source| ReplayError::Spec {
                path: path.to_path_buf(),
                source,
            })?;
        let end = metadata(path, &bytes, &summary, END_METADATA)?;
        let n = end.get("inputs");
        let inputs = n
            .and_then(|n| n.parse::<u64>().ok())
            .ok_or_else(|| bad(END_METADATA, "inputs", n, "a count"))?;
        Ok(Self {
            path: path.to_path_buf(),
            bytes,
            spec,
            inputs,
            stop_reason: end.get("stop_reason").cloned().unwrap_or_default(),
        })
    }

    /// Replays the recording on fresh adapters (see the module docs).
    pub fn replay(&self, opts: ReplayOptions) -> Result<ReplayOutcome, ReplayError> {
        let cfg = self.spec.node_config(None).map_err(ReplayError::Setup)?;
        let mut hosts = Hosts::new(&cfg, self.spec.planner).map_err(ReplayError::Build)?;
        let corrupt = |source| ReplayError::Corrupt {
            path: self.path.clone(),
            source,
        };
        let stream =
            mcap::MessageStream::new_with_options(&self.bytes, Options::ValidateChunkCrcs.into())
                .map_err(corrupt)?;
        // Channel id -> (adapter, kind) for inputs; None for the digest channel.
        let mut channels: HashMap<u16, Option<(Target, &'static str)>> = HashMap::new();
        let mut pending: Option<(u64, u64, Target, &'static str, Vec<OutputDigest>)> = None;
        let mut step = 0u64;
        for msg in stream {
            let msg = msg.map_err(corrupt)?;
            let route = match channels.get(&msg.channel.id) {
                Some(r) => *r,
                None => {
                    let r = route_of(&msg.channel.topic).ok_or_else(|| {
                        ReplayError::UnknownChannel {
                            step,
                            topic: msg.channel.topic.clone(),
                        }
                    })?;
                    channels.insert(msg.channel.id, r);
                    r
                }
            };
            let seq = u64::from(msg.sequence);
            match (route, pending.take()) {
                (Some((target, kind)), None) => {
                    if seq != step {
                        return Err(ReplayError::Sequence {
                            step,
                            what: format!("input numbered {seq}"),
                        });
                    }
                    let m = Message::decode(kind, &msg.data)
                        .map_err(|source| ReplayError::Decode { step, source })?;
                    let out = hosts.deliver(target, &m, msg.log_time);
                    let got = out.iter().map(OutputDigest::of).collect();
                    pending = Some((seq, msg.log_time, target, kind, got));
                }
                (None, Some((seq_in, time_ns, target, kind, got))) => {
                    if seq != seq_in {
                        return Err(ReplayError::Sequence {
                            step,
                            what: format!("digests numbered {seq} after input {seq_in}"),
                        });
                    }
                    let want = decode_digests(&msg.data).ok_or_else(|| ReplayError::Sequence {
                        step,
                        what: "malformed digest record".to_owned(),
                    })?;
                    if let Some(detail) = compare(&want, &got) {
                        return Ok(ReplayOutcome::Diverged(Divergence {
                            step,
                            time_ns,
                            adapter: target,
                            input: kind,
                            detail,
                        }));
                    }
                    step += 1;
                    if opts.until_step.is_some_and(|u| step > u) {
                        return Ok(ReplayOutcome::Identical {
                            inputs: step,
                            recorded: self.inputs,
                        });
                    }
                }
                (Some(_), Some(_)) => {
                    return Err(ReplayError::Sequence {
                        step,
                        what: "an input without its digests".to_owned(),
                    });
                }
                (None, None) => {
                    return Err(ReplayError::Sequence {
                        step,
                        what: "digests without an input".to_owned(),
                    });
                }
            }
        }
        if pending.is_some() {
            return Err(ReplayError::Sequence {
                step,
                what: "the last input has no digests".to_owned(),
            });
        }
        if step != self.inputs {
            return Err(ReplayError::Count {
                path: self.path.clone(),
                found: step,
                expected: self.inputs,
            });
        }
        Ok(ReplayOutcome::Identical {
            inputs: step,
            recorded: self.inputs,
        })
    }
}

/// `/adapter/kind` -> `Some((adapter, kind))`, `/digests` -> `None`; unknown -> error.
fn route_of(topic: &str) -> Option<Option<(Target, &'static str)>> {
    if topic == DIGEST_TOPIC {
        return Some(None);
    }
    let (adapter, kind) = topic.strip_prefix('/')?.split_once('/')?;
    let target = Target::parse(adapter)?;
    let kind = Message::KINDS.into_iter().find(|k| *k == kind)?;
    Some(Some((target, kind)))
}

/// The first difference between recorded and replayed outputs.
fn compare(want: &[OutputDigest], got: &[OutputDigest]) -> Option<String> {
    for (i, (w, g)) in want.iter().zip(got).enumerate() {
        if w != g {
            return Some(format!(
                "output {i}: recorded {} {:016x}, replayed {} {:016x}",
                w.kind_name(),
                w.digest,
                g.kind_name(),
                g.digest
            ));
        }
    }
    if want.len() != got.len() {
        let names = |v: &[OutputDigest]| {
            v.iter()
                .map(OutputDigest::kind_name)
                .collect::<Vec<_>>()
                .join(", ")
        };
        return Some(format!(
            "recorded {} outputs [{}], replayed {} [{}]",
            want.len(),
            names(want),
            got.len(),
            names(got)
        ));
    }
    None
}

/// Opens and replays `path`.
pub fn replay(path: &Path, opts: ReplayOptions) -> Result<ReplayOutcome, ReplayError> {
    Recording::open(path)?.replay(opts)
}
