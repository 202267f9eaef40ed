//! The robot profile: one TOML file per robot, with every parameter of every node.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{
    BaseParams, CameraParams, ConfigError, ControlParams, LidarParams, MapParams, ModelParams,
    PerceptionParams, RosTopics, SimParams,
};
use aifnav_messages::Observation;

// The model's heading limit must fit an observation.
const _: () = assert!(Observation::MAX_HEADINGS >= 64);

/// The shipped profiles, embedded so the binaries work from any directory.
const BUILTIN: [(&str, &str); 4] = [
    (
        "turtlebot3_waffle",
        include_str!("../../../configs/robots/turtlebot3_waffle.toml"),
    ),
    (
        "turtlebot3_lds",
        include_str!("../../../configs/robots/turtlebot3_lds.toml"),
    ),
    (
        "rosbot_xl",
        include_str!("../../../configs/robots/rosbot_xl.toml"),
    ),
    (
        "turtlebot3_360",
        include_str!("../../../configs/robots/turtlebot3_360.toml"),
    ),
];

/// A robot profile could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    /// The file could not be read.
    #[error("cannot read robot profile {}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// Not valid TOML, or not the schema: an unknown key, a wrong type, a missing `name`.
    /// `message` is toml's (it names an unknown key); `line`/`column` (1-based) and the
    /// best-effort dotted `key` locate it.
    #[error("{file}{}: {message}", location(*line, *column, key.as_deref()))]
    Parse {
        file: String,
        line: Option<usize>,
        column: Option<usize>,
        key: Option<String>,
        message: String,
    },
    /// A value out of range or inconsistent with another; the source names `section.field`.
    #[error("{file}: {source}")]
    Invalid { file: String, source: ConfigError },
    /// Neither a profile file nor the name of a built-in profile.
    #[error(
        "unknown robot profile {name:?}: not a .toml file and not a built-in profile \
         (built-in: {})",
        known.join(", ")
    )]
    Unknown {
        name: String,
        known: Vec<&'static str>,
    },
    /// The profile could not be written as TOML.
    #[error("cannot serialise robot profile {name:?}: {source}")]
    Serialize {
        name: String,
        source: toml::ser::Error,
    },
}

impl ProfileError {
    /// The [`ConfigError`] of an invalid value, if that is what this is.
    pub fn config_error(&self) -> Option<&ConfigError> {
        match self {
            Self::Invalid { source, .. } => Some(source),
            _ => None,
        }
    }
}

fn location(line: Option<usize>, column: Option<usize>, key: Option<&str>) -> String {
    let mut s = String::new();
    if let Some(l) = line {
        s.push_str(&format!(", line {l}"));
        if let Some(c) = column {
            s.push_str(&format!(", column {c}"));
        }
    }
    if let Some(k) = key {
        s.push_str(&format!(", key `{k}`"));
    }
    s
}

/// 1-based line and column of byte `offset`, and the dotted key written there (the
/// enclosing `[table]` plus the key of the line), as far as a line-based look can tell.
fn locate(text: &str, offset: usize) -> (usize, usize, Option<String>) {
    let offset = (0..=offset.min(text.len()))
        .rev()
        .find(|&o| text.is_char_boundary(o))
        .unwrap_or(0);
    let before = &text[..offset];
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let line_no = before.matches('\n').count() + 1;
    let column = text[line_start..offset].chars().count() + 1;
    let line_end = text[offset..].find('\n').map_or(text.len(), |i| offset + i);
    let line = text[line_start..line_end].trim();

    let header = |l: &str| -> Option<String> {
        let inner = l.strip_prefix('[')?.split(']').next()?;
        Some(inner.trim_start_matches('[').trim().to_owned())
    };
    if line.starts_with('[') {
        return (line_no, column, header(line));
    }
    let key = line
        .split_once('=')
        .map(|(k, _)| k.trim().trim_matches(['"', '\'']).to_owned())
        .filter(|k| !k.is_empty() && !k.starts_with('#'));
    let table = text[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .and_then(header);
    let key = match (table, key) {
        (Some(t), Some(k)) => Some(format!("{t}.{k}")),
        (None, k) => k,
        (Some(_), None) => None,
    };
    (line_no, column, key)
}

/// Everything a robot needs: the model parameters and every node's settings.
///
/// TOML: `name` is required; every section and field may be left out (defaults), and an
/// unknown key anywhere is an error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotProfile {
    /// Profile name (`A-Z a-z 0-9 _ -`), e.g. `turtlebot3_waffle`.
    pub name: String,
    /// `[model]`: the generative model.
    #[serde(default)]
    pub model: ModelParams,
    /// `[perception]`: panorama matching.
    #[serde(default)]
    pub perception: PerceptionParams,
    /// `[lidar]`: the lidar.
    #[serde(default)]
    pub lidar: LidarParams,
    /// `[camera]`: the panorama source.
    #[serde(default)]
    pub camera: CameraParams,
    /// `[base]`: the mobile base.
    #[serde(default)]
    pub base: BaseParams,
    /// `[control]`: the motion controller.
    #[serde(default)]
    pub control: ControlParams,
    /// `[sim]`: the simulator.
    #[serde(default)]
    pub sim: SimParams,
    /// `[topics]`: ROS 2 names.
    #[serde(default)]
    pub topics: RosTopics,
    /// `[map]`: the cognitive map message of inference.
    #[serde(default)]
    pub map: MapParams,
}

impl Default for RobotProfile {
    fn default() -> Self {
        Self {
            name: "default".into(),
            model: ModelParams::default(),
            perception: PerceptionParams::default(),
            lidar: LidarParams::default(),
            camera: CameraParams::default(),
            base: BaseParams::default(),
            control: ControlParams::default(),
            sim: SimParams::default(),
            topics: RosTopics::default(),
            map: MapParams::default(),
        }
    }
}

impl RobotProfile {
    /// Parses and validates a profile; `source_name` (a file name) goes into the errors.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self, ProfileError> {
        let profile: Self = toml::from_str(text).map_err(|e| {
            // An empty span at the start or a span over the whole document (a missing
            // top-level field such as `name`) locates nothing.
            let whole =
                |s: &std::ops::Range<usize>| s.start == 0 && (s.end == 0 || s.end >= text.len());
            let (line, column, key) = match e.span().filter(|s| !whole(s)) {
                Some(span) => {
                    let (l, c, k) = locate(text, span.start);
                    (Some(l), Some(c), k)
                }
                None => (None, None, None),
            };
            ProfileError::Parse {
                file: source_name.to_owned(),
                line,
                column,
                key,
                message: e.message().trim().to_owned(),
            }
        })?;
        profile.validate().map_err(|source| ProfileError::Invalid {
            file: source_name.to_owned(),
            source,
        })?;
        Ok(profile)
    }

    /// Reads, parses and validates a profile file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ProfileError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ProfileError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Names of the built-in (shipped) profiles.
    pub fn builtin_names() -> Vec<&'static str> {
        BUILTIN.iter().map(|(n, _)| *n).collect()
    }

    /// The TOML text of a built-in profile.
    pub fn builtin_toml(name: &str) -> Option<&'static str> {
        BUILTIN.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
    }

    /// A built-in profile by name (see [`RobotProfile::builtin_names`]).
    pub fn builtin(name: &str) -> Result<Self, ProfileError> {
        let text = Self::builtin_toml(name).ok_or_else(|| ProfileError::Unknown {
            name: name.to_owned(),
            known: Self::builtin_names(),
        })?;
        Self::from_toml_str(text, &format!("<built-in {name}.toml>"))
    }

    /// A file if `name_or_path` ends with `.toml`, contains a `/` or is an existing file;
    /// else a built-in profile name.
    pub fn resolve(name_or_path: &str) -> Result<Self, ProfileError> {
        let path = Path::new(name_or_path);
        if name_or_path.ends_with(".toml") || name_or_path.contains('/') || path.is_file() {
            Self::load(path)
        } else {
            Self::builtin(name_or_path)
        }
    }

    /// The profile as TOML (parses back to an equal profile).
    pub fn to_toml_string(&self) -> Result<String, ProfileError> {
        toml::to_string(self).map_err(|source| ProfileError::Serialize {
            name: self.name.clone(),
            source,
        })
    }

    /// Checks every section, then the constraints between sections.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.name.is_empty()
            || !self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return Err(ConfigError::invalid(
                "name",
                format!("{:?}", self.name),
                "must be non-empty and use only A-Z a-z 0-9 _ -",
            ));
        }
        self.model.validate()?;
        self.perception.validate()?;
        self.lidar.validate()?;
        self.camera.validate()?;
        self.base.validate()?;
        self.control.validate()?;
        self.sim.validate()?;
        self.topics.validate()?;
        self.map.validate()?;

        // A camera rig names a topic per camera.
        let (yaws, topics) = (&self.camera.mount_yaws, &self.topics.cameras);
        if yaws.len() != topics.len() {
            return Err(ConfigError::invalid(
                "topics.cameras",
                format!("{} topics", topics.len()),
                format!(
                    "must name one topic per entry of camera.mount_yaws ({} entries)",
                    yaws.len()
                ),
            ));
        }

        // Growth needs the lidar to see at least one state spacing plus the margin.
        let reach = self.model.spacing() + self.model.robot_radius;
        if self.lidar.range_max <= reach {
            return Err(ConfigError::invalid(
                "lidar.range_max",
                self.lidar.range_max,
                format!(
                    "must exceed model.influence_radius + 2 * model.robot_radius ({reach}) \
                     or the map can never grow"
                ),
            ));
        }
        if self.control.goal_tolerance >= self.model.influence_radius {
            return Err(ConfigError::invalid(
                "control.goal_tolerance",
                self.control.goal_tolerance,
                format!(
                    "must be below model.influence_radius ({})",
                    self.model.influence_radius
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_profile_validates_and_round_trips() {
        let p = RobotProfile::default();
        p.validate().unwrap();
        let text = p.to_toml_string().unwrap();
        assert_eq!(RobotProfile::from_toml_str(&text, "rt.toml").unwrap(), p);
    }

    #[test]
    fn minimal_profile_uses_defaults() {
        let p = RobotProfile::from_toml_str("name = \"x\"\n", "min.toml").unwrap();
        assert_eq!(
            p,
            RobotProfile {
                name: "x".into(),
                ..RobotProfile::default()
            }
        );
    }

    #[test]
    fn missing_name_is_a_parse_error() {
        let e = RobotProfile::from_toml_str("[lidar]\nbeams = 10\n", "noname.toml").unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("noname.toml") && msg.contains("name"), "{msg}");
        assert!(
            matches!(
                e,
                ProfileError::Parse {
                    line: None,
                    key: None,
                    ..
                }
            ),
            "{msg}"
        );
    }

    /// The seen floor's table: read from the profile, every field checked by name, an
    /// unknown key refused.
    #[test]
    fn the_seen_floor_table_is_read_and_checked() {
        let p = RobotProfile::from_toml_str(
            "name = \"x\"\n[model.seen_floor]\nenabled = true\nmin_share = 0.3\n",
            "seen.toml",
        )
        .unwrap();
        assert!(p.model.seen_floor.enabled);
        assert!(!RobotProfile::default().model.seen_floor.enabled);
        assert_eq!(p.model.seen_floor.min_share, 0.3);
        assert_eq!(p.model.seen_floor.cell, 0.25);
        for (key, value) in [
            ("cell", "0.01"),
            ("edge_radius", "0.0"),
            ("reach", "-1.0"),
            ("min_share", "1.5"),
            ("full_edge_cells", "0.0"),
            ("wall_depth", "nan"),
        ] {
            let text = format!("name = \"x\"\n[model.seen_floor]\n{key} = {value}\n");
            let e = RobotProfile::from_toml_str(&text, "bad.toml").unwrap_err();
            let msg = e.to_string();
            assert!(
                msg.contains(&format!("model.seen_floor.{key}")),
                "{key}: {msg}"
            );
        }
        let e = RobotProfile::from_toml_str(
            "name = \"x\"\n[model.seen_floor]\ncells = 1.0\n",
            "typo.toml",
        )
        .unwrap_err();
        assert!(e.to_string().contains("cells"), "{e}");
    }

    #[test]
    fn locate_finds_dotted_keys() {
        let text = "name = \"a\"\n[model]\n# c\ngamma = 2\n[lidar] # x\n  beems = 3\n";
        let at = |needle: &str| locate(text, text.find(needle).unwrap());
        assert_eq!(at("gamma"), (4, 1, Some("model.gamma".into())));
        assert_eq!(at("beems"), (6, 3, Some("lidar.beems".into())));
        assert_eq!(at("\"a\""), (1, 8, Some("name".into())));
        assert_eq!(at("[lidar]").2, Some("lidar".into()));
    }

    #[test]
    fn cross_section_checks() {
        let mut p = RobotProfile::default();
        p.lidar.range_max = 0.7;
        let e = p.validate().unwrap_err();
        assert!(e.to_string().starts_with("lidar.range_max = 0.7"), "{e}");
        let mut p = RobotProfile::default();
        p.control.goal_tolerance = 0.6;
        assert!(
            p.validate()
                .unwrap_err()
                .to_string()
                .starts_with("control.goal_tolerance")
        );
        // A rig names one topic per camera.
        let rig = "name = \"rig\"\n[camera]\npanoramic = true\nwidth = 320\nheight = 120\n\
                   mount_yaws = [0.0, 3.14159265358979]\n[topics]\n";
        let p = RobotProfile::from_toml_str(
            &format!("{rig}cameras = [\"/front/image_raw\", \"/back/image_raw\"]\n"),
            "rig.toml",
        )
        .unwrap();
        assert_eq!(p.topics.cameras.len(), 2);
        let e = RobotProfile::from_toml_str(
            &format!("{rig}cameras = [\"/front/image_raw\"]\n"),
            "rig.toml",
        )
        .unwrap_err();
        assert!(e.to_string().contains("topics.cameras"), "{e}");
        let e = RobotProfile::from_toml_str(
            &format!("{rig}cameras = [\"/front/image_raw\", \"/front/image_raw\"]\n"),
            "rig.toml",
        )
        .unwrap_err();
        assert!(e.to_string().contains("topics.cameras[1]"), "{e}");
        let p = RobotProfile {
            name: "a b".into(),
            ..Default::default()
        };
        assert!(
            p.validate()
                .unwrap_err()
                .to_string()
                .starts_with("name = \"a b\"")
        );
    }
}
