//! Scenarios: timed simulator events, and optionally the world, robot, start pose and step
//! limit they are meant for, so that one command runs one.
//!
//! A scenario file is YAML, either a plain list of [`ScheduledEvent`]s or a mapping:
//!
//! ```yaml
//! world: mini_warehouse          # a shipped world or a Nav2 map YAML (optional)
//! robot: turtlebot3_lds          # a shipped profile or a .toml (optional)
//! start: {x: 3.0, y: 0.75, yaw: 1.5708}   # map frame (optional)
//! max_steps: 120                 # the agent's step limit (optional)
//! events:
//!   - at: {time: 60.0}           # or {step: 1200} (physics steps)
//!     event: {type: move_box, id: box, pose: {x: 3.0, y: 3.3, yaw: 0}}
//! ```
//!
//! Command-line flags override the file's fields. Every field is checked when the file is
//! read ([`Scenario::parse`]): unknown fields, non-finite numbers, negative times and
//! invalid events are refused with the field and the value.
//!
//! The scenarios under `configs/scenarios/` are built in ([`BUILTIN_SCENARIOS`]) and
//! resolved by name from any directory ([`Scenario::resolve`]).

use std::path::Path;

use serde::Deserialize;

use crate::core::geom::Pose2;
use crate::core::sim::ScheduledEvent;

/// A shipped scenario: its name and YAML text.
struct Embedded {
    name: &'static str,
    yaml: &'static str,
}

const EMBEDDED: &[Embedded] = &[
    Embedded {
        name: "moved_box",
        yaml: include_str!("../../../configs/scenarios/moved_box.yaml"),
    },
    Embedded {
        name: "kidnapping",
        yaml: include_str!("../../../configs/scenarios/kidnapping.yaml"),
    },
    Embedded {
        name: "kidnapping_unknown",
        yaml: include_str!("../../../configs/scenarios/kidnapping_unknown.yaml"),
    },
    Embedded {
        name: "hallucinating_lidar",
        yaml: include_str!("../../../configs/scenarios/hallucinating_lidar.yaml"),
    },
    Embedded {
        name: "odometry_drift",
        yaml: include_str!("../../../configs/scenarios/odometry_drift.yaml"),
    },
];

/// Names of the shipped scenarios (`configs/scenarios/NAME.yaml`).
pub const BUILTIN_SCENARIOS: &[&str] = &[
    "moved_box",
    "kidnapping",
    "kidnapping_unknown",
    "hallucinating_lidar",
    "odometry_drift",
];

/// A scenario that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("unknown scenario `{name}` (shipped: {known}; or a path to a .yaml file)")]
    Unknown { name: String, known: String },
    #[error("cannot read scenario {path}: {source}")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("scenario {name}: {reason}")]
    Syntax { name: String, reason: String },
    #[error("scenario {name}: {field} = {value}: {reason}")]
    Invalid {
        name: String,
        field: String,
        value: String,
        reason: String,
    },
}

/// A scenario: its events and what it is meant to run on.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Scenario {
    /// Its name (a shipped one) or path, for messages.
    pub name: String,
    pub world: Option<String>,
    pub robot: Option<String>,
    pub start: Option<Pose2>,
    pub max_steps: Option<u64>,
    pub events: Vec<ScheduledEvent>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    #[serde(default)]
    world: Option<String>,
    #[serde(default)]
    robot: Option<String>,
    #[serde(default)]
    start: Option<Pose2>,
    #[serde(default)]
    max_steps: Option<u64>,
    #[serde(default)]
    events: Vec<ScheduledEvent>,
}

impl Scenario {
    /// The YAML text and label of a shipped scenario (`name`) or of a file: a path is
    /// anything ending in `.yaml` / `.yml` or containing a `/`; anything else must be a
    /// shipped name.
    pub fn source(name_or_path: &str) -> Result<(String, String), ScenarioError> {
        let lower = name_or_path.to_ascii_lowercase();
        if lower.ends_with(".yaml") || lower.ends_with(".yml") || name_or_path.contains('/') {
            let text = std::fs::read_to_string(Path::new(name_or_path)).map_err(|source| {
                ScenarioError::Read {
                    path: name_or_path.to_string(),
                    source,
                }
            })?;
            return Ok((name_or_path.to_string(), text));
        }
        EMBEDDED
            .iter()
            .find(|e| e.name == name_or_path)
            .map(|e| (e.name.to_string(), e.yaml.to_string()))
            .ok_or_else(|| ScenarioError::Unknown {
                name: name_or_path.to_string(),
                known: BUILTIN_SCENARIOS.join(", "),
            })
    }

    /// Reads and checks a shipped scenario or a file (see [`Scenario::source`]).
    pub fn resolve(name_or_path: &str) -> Result<Scenario, ScenarioError> {
        let (name, text) = Self::source(name_or_path)?;
        Self::parse(&name, &text)
    }

    /// Parses and checks a scenario's YAML text; `name` labels the errors. An empty text
    /// is a scenario without events.
    pub fn parse(name: &str, text: &str) -> Result<Scenario, ScenarioError> {
        let syntax = |e: serde_yaml_ng::Error| ScenarioError::Syntax {
            name: name.to_string(),
            reason: e.to_string(),
        };
        let value: serde_yaml_ng::Value = serde_yaml_ng::from_str(text).map_err(syntax)?;
        // The form from the value, the fields from the text: errors then carry the
        // field's path and the line.
        let mut s = match value {
            serde_yaml_ng::Value::Null => Scenario::default(),
            serde_yaml_ng::Value::Sequence(_) => Scenario {
                events: serde_yaml_ng::from_str(text).map_err(syntax)?,
                ..Scenario::default()
            },
            serde_yaml_ng::Value::Mapping(_) => {
                let f: ScenarioFile = serde_yaml_ng::from_str(text).map_err(syntax)?;
                Scenario {
                    name: String::new(),
                    world: f.world,
                    robot: f.robot,
                    start: f.start,
                    max_steps: f.max_steps,
                    events: f.events,
                }
            }
            _ => {
                return Err(ScenarioError::Syntax {
                    name: name.to_string(),
                    reason: "expected a list of events or a mapping with `events`".into(),
                });
            }
        };
        s.name = name.to_string();
        s.validate()?;
        Ok(s)
    }

    fn invalid(
        &self,
        field: impl Into<String>,
        value: impl ToString,
        reason: &str,
    ) -> ScenarioError {
        ScenarioError::Invalid {
            name: self.name.clone(),
            field: field.into(),
            value: value.to_string(),
            reason: reason.to_string(),
        }
    }

    /// Checks every field (the world, robot and poses against a map are checked when the
    /// simulator loads them).
    pub fn validate(&self) -> Result<(), ScenarioError> {
        for (field, v) in [("world", &self.world), ("robot", &self.robot)] {
            if let Some(v) = v
                && v.trim().is_empty()
            {
                return Err(self.invalid(field, format!("{v:?}"), "must not be empty"));
            }
        }
        if let Some(p) = &self.start {
            for (field, v) in [("start.x", p.x), ("start.y", p.y), ("start.yaw", p.yaw)] {
                if !v.is_finite() {
                    return Err(self.invalid(field, v, "must be finite"));
                }
            }
        }
        if self.max_steps == Some(0) {
            return Err(self.invalid("max_steps", 0, "must be at least 1"));
        }
        for (i, e) in self.events.iter().enumerate() {
            if let crate::core::sim::Trigger::Time(t) = e.at
                && !(t.is_finite() && t >= 0.0)
            {
                return Err(self.invalid(
                    format!("events[{i}].at.time"),
                    t,
                    "must be a finite number of seconds >= 0",
                ));
            }
            if let crate::core::sim::Trigger::Visited(v) = e.at
                && let Err(why) = v.check()
            {
                return Err(self.invalid(
                    format!("events[{i}].at.visited"),
                    format!("{v:?}"),
                    &why,
                ));
            }
            e.event.validate().map_err(|err| ScenarioError::Invalid {
                name: self.name.clone(),
                field: format!("events[{i}].event"),
                value: format!("{:?}", e.event),
                reason: err.to_string(),
            })?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::sim::{Event, Trigger};

    #[test]
    fn every_shipped_scenario_parses_and_names_its_world() {
        for name in BUILTIN_SCENARIOS {
            let s = Scenario::resolve(name).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(&s.name, name);
            assert!(s.world.is_some(), "{name} names no world");
            assert!(!s.events.is_empty(), "{name} has no events");
            let w = crate::World::resolve(s.world.as_deref().unwrap()).unwrap();
            if let Some(p) = s.start {
                assert!(
                    crate::core::robot::footprint_free(&w.grid, &[], &[], p.x, p.y, 0.2),
                    "{name}: start {p:?} is not free"
                );
            }
        }
        assert_eq!(EMBEDDED.len(), BUILTIN_SCENARIOS.len());
    }

    #[test]
    fn an_unknown_name_lists_the_shipped_ones() {
        let e = Scenario::resolve("moved_bx").unwrap_err().to_string();
        assert!(e.contains("moved_bx"), "{e}");
        for n in BUILTIN_SCENARIOS {
            assert!(e.contains(n), "{e}");
        }
        let e = Scenario::resolve("/nonexistent/x.yaml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("cannot read scenario /nonexistent/x.yaml"),
            "{e}"
        );
    }

    #[test]
    fn the_plain_list_and_the_mapping_both_parse() {
        let list = "- at: {time: 1.5}\n  event: {type: remove_box, id: b}\n";
        let s = Scenario::parse("l", list).unwrap();
        assert_eq!(s.events.len(), 1);
        assert_eq!(s.events[0].at, Trigger::Time(1.5));
        assert_eq!(s.world, None);
        let map = "world: house\nrobot: turtlebot3_lds\nstart: {x: 1, y: 2, yaw: 0.5}\nmax_steps: 40\nevents:\n  - at: {step: 7}\n    event: {type: lidar_fault, fraction: 0.5, duration: 2.0, sector: {from: -0.5, to: 0.5}}\n";
        let s = Scenario::parse("m", map).unwrap();
        assert_eq!(s.world.as_deref(), Some("house"));
        assert_eq!(s.start, Some(Pose2::new(1.0, 2.0, 0.5)));
        assert_eq!(s.max_steps, Some(40));
        assert!(matches!(
            s.events[0].event,
            Event::LidarFault { fraction, duration: Some(d), sector: Some(_) } if fraction == 0.5 && d == 2.0
        ));
        assert!(Scenario::parse("e", "").unwrap().events.is_empty());
    }

    #[test]
    fn bad_fields_are_refused_with_field_and_value() {
        let cases = [
            ("wrld: house\n", "wrld"),
            ("world: house\nevents: []\nseed: 3\n", "seed"),
            ("start: {x: .nan, y: 0, yaw: 0}\n", "start.x = NaN"),
            ("max_steps: 0\n", "max_steps = 0"),
            ("max_steps: -3\n", "max_steps"),
            ("world: ''\n", "world"),
            (
                "- at: {time: -1.0}\n  event: {type: remove_box, id: b}\n",
                "-1",
            ),
            (
                "- at: {time: .inf}\n  event: {type: remove_box, id: b}\n",
                "inf",
            ),
            (
                "- at: {time: 1, step: 3}\n  event: {type: remove_box, id: b}\n",
                "exactly one",
            ),
            (
                "- at: {time: 1}\n  event: {type: remove_box, id: b}\n  when: 3\n",
                "when",
            ),
            ("- at: {time: 1}\n  event: {type: explode}\n", "explode"),
            (
                "- at: {time: 1}\n  event: {type: teleport, pose: {x: .inf, y: 0, yaw: 0}}\n",
                "teleport",
            ),
            (
                "- at: {time: 1}\n  event: {type: lidar_fault, fraction: 1.5}\n",
                "lidar_fault.fraction = 1.5",
            ),
            (
                "- at: {time: 1}\n  event: {type: lidar_fault, fraction: 0}\n",
                "lidar_fault.fraction = 0",
            ),
            (
                "- at: {time: 1}\n  event: {type: lidar_fault, duration: -2}\n",
                "lidar_fault.duration = -2",
            ),
            (
                "- at: {time: 1}\n  event: {type: lidar_fault, sector: {from: .nan, to: 1}}\n",
                "lidar_fault.sector.from = NaN",
            ),
            (
                "- at: {time: 1}\n  event: {type: lidar_fault, sector: {from: 0, to: 1, width: 2}}\n",
                "width",
            ),
            (
                "- at: {time: 1}\n  event: {type: odometry_fault, scale: 0}\n",
                "odometry_fault.scale = 0",
            ),
            (
                "- at: {time: 1}\n  event: {type: odometry_fault, turn_scale: -1}\n",
                "odometry_fault.turn_scale = -1",
            ),
            (
                "- at: {time: 1}\n  event: {type: odometry_fault, heading_bias_per_m: 3}\n",
                "odometry_fault.heading_bias_per_m = 3",
            ),
            (
                "- at: {time: 1}\n  event: {type: odometry_fault, duration: .nan}\n",
                "odometry_fault.duration = NaN",
            ),
            (
                "- at: {time: 1}\n  event: {type: add_box, id: b, obstacle: {pose: {x: 0, y: 0, yaw: 0}, size_x: -1, size_y: 1}}\n",
                "size_x",
            ),
            (
                "- at: {visited: {x: 1, y: 1, radius: 0.5, away: 0.5}}\n  event: {type: teleport, pose: {x: 0, y: 0, yaw: 0}}\n",
                "visited.away = 0.5",
            ),
            (
                "- at: {visited: {x: 1, y: 1, radius: 0, away: 2}}\n  event: {type: teleport, pose: {x: 0, y: 0, yaw: 0}}\n",
                "visited.radius = 0",
            ),
            (
                "- at: {time: 1, visited: {x: 1, y: 1, radius: 0.5, away: 2}}\n  event: {type: teleport, pose: {x: 0, y: 0, yaw: 0}}\n",
                "exactly one of",
            ),
            ("42\n", "expected a list"),
        ];
        for (text, needle) in cases {
            let e = Scenario::parse("bad.yaml", text)
                .map(|s| panic!("accepted {text:?}: {s:?}"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("bad.yaml"), "{text:?}: {e}");
            assert!(e.contains(needle), "{text:?}: {e} (expected {needle:?})");
        }
    }
}
