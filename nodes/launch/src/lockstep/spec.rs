//! What decides an in-process run ([`RunSpec`]): world, robot, start, seed, planner,
//! scenario and stop rules, and the simulator configuration it makes.

use std::path::Path;

use aifnav_config::RobotProfile;
use aifnav_messages::services::ServiceNames;
use aifnav_sim::{Mode, NodeConfig, Pose2, StopRules, World, has_camera_section};
use serde::{Deserialize, Serialize};

use crate::planner::Planner;

/// Everything that decides a run: enough to build fresh adapters for it again (the
/// recording keeps it, so a replay needs nothing else).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    /// A shipped world or a Nav2 map YAML path.
    pub world: String,
    /// A shipped robot profile or a `.toml` path.
    pub robot: String,
    /// Start pose in the map frame `[x, y, yaw]`; the world's own when `None`.
    pub start: Option<[f64; 3]>,
    /// Seed of the simulator and the planner.
    pub seed: u64,
    /// Who plans (absent in the recording of an active-inference run).
    #[serde(default, skip_serializing_if = "Planner::is_aif")]
    pub planner: Planner,
    /// The scenario's YAML text (timed obstacle and teleport events), if any.
    pub scenario: Option<String>,
    /// End after the motion of this goal.
    pub max_steps: u64,
    /// End once this distance has been driven, metres.
    pub max_distance: f64,
    /// End once this share of the reachable floor has been seen.
    pub stop_coverage: Option<f64>,
    /// End once the motion of the goal that came with the planner's verdict "exploration
    /// complete" has ended.
    pub stop_on_complete: bool,
}

/// Why a [`RunSpec`] does not describe a run.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    /// The robot profile cannot be loaded.
    #[error("robot {robot}: {source}")]
    Robot {
        robot: String,
        #[source]
        source: Box<aifnav_config::ProfileError>,
    },
    /// The world cannot be loaded.
    #[error("world {world}: {source}")]
    World {
        world: String,
        #[source]
        source: Box<aifnav_sim::MapError>,
    },
    /// A start pose component is not finite.
    #[error("start = {0:?}: every component must be finite")]
    Start([f64; 3]),
    /// The scenario is not a valid event list.
    #[error("scenario: {0:#}")]
    Scenario(#[source] anyhow::Error),
    /// The profile does not map onto the simulator's parameters.
    #[error("simulator configuration: {0:#}")]
    Sim(#[source] anyhow::Error),
    /// A stop rule is out of range.
    #[error("{field} = {value}: {expected}")]
    Rule {
        field: &'static str,
        value: f64,
        expected: &'static str,
    },
}

impl RunSpec {
    /// The simulator's configuration for this run (lock-step, the stop rules applied),
    /// writing its files into `out_dir` if given.
    pub fn node_config(&self, out_dir: Option<&Path>) -> Result<NodeConfig, SpecError> {
        if !(self.max_distance > 0.0 && self.max_distance.is_finite()) {
            return Err(SpecError::Rule {
                field: "max_distance",
                value: self.max_distance,
                expected: "a positive number of metres",
            });
        }
        if let Some(c) = self.stop_coverage
            && !(c > 0.0 && c.is_finite())
        {
            return Err(SpecError::Rule {
                field: "stop_coverage",
                value: c,
                expected: "a positive share of the floor",
            });
        }
        let profile = RobotProfile::resolve(&self.robot).map_err(|e| SpecError::Robot {
            robot: self.robot.clone(),
            source: Box::new(e),
        })?;
        let mut world = World::resolve(&self.world).map_err(|e| SpecError::World {
            world: self.world.clone(),
            source: Box::new(e),
        })?;
        if let Some(s @ [x, y, yaw]) = self.start {
            if !s.iter().all(|v| v.is_finite()) {
                return Err(SpecError::Start(s));
            }
            world = world.with_start(Pose2::new(x, y, yaw));
        }
        let mut cfg = NodeConfig::new(
            ServiceNames::default(),
            world,
            profile,
            has_camera_section(&self.robot),
            self.seed,
            Mode::LockStep,
        )
        .map_err(SpecError::Sim)?;
        if let Some(text) = &self.scenario {
            let s = aifnav_sim::Scenario::parse("of the run", text)
                .map_err(|e| SpecError::Scenario(e.into()))?;
            aifnav_sim::check_teleports(&s, &cfg.world, cfg.params.robot.radius)
                .map_err(SpecError::Scenario)?;
            cfg.scenario = s.events;
        }
        cfg.out_dir = out_dir.map(Path::to_path_buf);
        cfg.stop_rules = StopRules {
            max_steps: Some(self.max_steps),
            max_distance: Some(self.max_distance),
            stop_coverage: self.stop_coverage,
            on_complete: self.stop_on_complete,
        };
        Ok(cfg)
    }
}
