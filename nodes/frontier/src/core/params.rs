//! The explorer's parameters: the tunable [`FrontierParams`] (a TOML table, every field
//! optional) and the robot geometry [`RobotGeometry`] taken from the robot profile.

use std::f64::consts::TAU;

use aifnav_config::RobotProfile;
use serde::{Deserialize, Serialize};

/// A parameter out of its valid range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamsError {
    /// A field has a value outside its valid range; `field` names it as in the TOML.
    #[error("{field} = {value}: {reason}")]
    Invalid {
        /// The field, e.g. `frontier.resolution`.
        field: &'static str,
        /// The offending value.
        value: f64,
        /// What the value must satisfy.
        reason: String,
    },
}

fn check(field: &'static str, value: f64, ok: bool, reason: &str) -> Result<(), ParamsError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(ParamsError::Invalid {
            field,
            value,
            reason: reason.to_owned(),
        })
    }
}

/// Tuning of the frontier explorer (`[frontier]` of a TOML file; missing fields take the
/// defaults documented on each).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrontierParams {
    /// Side of a grid cell, metres. Default 0.05 (the resolution of the shipped maps).
    pub resolution: f64,
    /// Largest extent of the grid along either axis, metres (a guard against runaway
    /// odometry). Default 400.
    pub max_extent: f64,
    /// Log-odds added to a cell a beam ends in. Default 0.85 (p = 0.7).
    pub log_odds_hit: f64,
    /// Log-odds added to a cell a beam crosses (negative). Default -0.4 (p = 0.4).
    pub log_odds_miss: f64,
    /// Lower clamp of a cell's log-odds. Default -2.0.
    pub log_odds_min: f64,
    /// Upper clamp of a cell's log-odds. Default 3.5.
    pub log_odds_max: f64,
    /// A cell at or above this log-odds is occupied. Default 0.5 (one hit suffices).
    pub occupied_threshold: f64,
    /// A cell at or below this log-odds is free. Default -0.2 (one crossing suffices).
    pub free_threshold: f64,
    /// Extra clearance on top of the robot radius and the control safety distance when
    /// inflating obstacles, metres. Default 0.0 (the inflation radius is then the
    /// control's stop radius `base.radius + control.safety_distance`).
    pub inflation_margin: f64,
    /// Width of the band beyond the inflation radius in which cells cost more, metres:
    /// paths keep off walls where there is room. Default 0.4.
    pub clearance_band: f64,
    /// Cost factor at the inflation radius (falls quadratically to 0 at the band's outer
    /// edge): a step costs `length · (1 + clearance_weight · ((band − d) / band)²)`.
    /// Default 2.0.
    pub clearance_weight: f64,
    /// Frontiers shorter than this are ignored (too small), metres of frontier length
    /// (cells × resolution). Default 0.3.
    pub min_frontier_length: f64,
    /// A frontier's goal is a reachable cell within this distance of one of its cells, in
    /// line of sight of it, metres. Must exceed the inflation radius. Default 0.6.
    pub goal_radius: f64,
    /// Weight of a frontier's length in its cost: `cost = path length − gain_weight ·
    /// frontier length`, metres per metre. Default 0.0 (Yamauchi's nearest frontier).
    pub gain_weight: f64,
    /// Next waypoint at most this far ahead along the path, metres. Default 1.5.
    pub waypoint_spacing: f64,
    /// Goal tolerance sent to control (the Gaussian sigma of `Goal.tolerance`), metres.
    /// Default 0.3.
    pub goal_tolerance: f64,
    /// A frontier is the committed one after a re-plan when one of its cells lies within
    /// this distance of the committed goal point, metres. Default 1.0.
    pub match_radius: f64,
    /// Switch from the committed frontier only to one cheaper by at least this much,
    /// metres of cost. Default 1.0.
    pub hysteresis_abs: f64,
    /// ... and by at least this share of the committed frontier's cost. Default 0.25.
    pub hysteresis_rel: f64,
    /// A set-aside goal shadows frontiers whose goal point lies within this distance,
    /// metres. Default 0.5.
    pub set_aside_radius: f64,
    /// Steps a goal stays set aside after its first failure (doubling with each further
    /// failure). Default 4.
    pub backoff_steps: u32,
    /// Failures after which a goal is set aside for good (still counted in the
    /// completion report). Default 3.
    pub max_attempts: u32,
    /// A set-aside goal is retried early only when at least this many cells within
    /// `2 · goal_radius` of it changed from unknown to known since it was set aside.
    /// Default 40.
    pub retry_change_cells: u32,
}

impl Default for FrontierParams {
    fn default() -> Self {
        Self {
            resolution: 0.05,
            max_extent: 400.0,
            log_odds_hit: 0.85,
            log_odds_miss: -0.4,
            log_odds_min: -2.0,
            log_odds_max: 3.5,
            occupied_threshold: 0.5,
            free_threshold: -0.2,
            inflation_margin: 0.0,
            clearance_band: 0.4,
            clearance_weight: 2.0,
            min_frontier_length: 0.3,
            goal_radius: 0.6,
            gain_weight: 0.0,
            waypoint_spacing: 1.5,
            goal_tolerance: 0.3,
            match_radius: 1.0,
            hysteresis_abs: 1.0,
            hysteresis_rel: 0.25,
            set_aside_radius: 0.5,
            backoff_steps: 4,
            max_attempts: 3,
            retry_change_cells: 40,
        }
    }
}

impl FrontierParams {
    /// Parses a `[frontier]` table (or a whole file whose top level is that table).
    pub fn from_toml(text: &str) -> Result<Self, ParamsFileError> {
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct File {
            frontier: FrontierParams,
        }
        let params = match toml::from_str::<File>(text) {
            Ok(f) => f.frontier,
            Err(_) => toml::from_str::<FrontierParams>(text)?,
        };
        params.validate()?;
        Ok(params)
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), ParamsError> {
        self.validate_grid()?;
        self.validate_costs()?;
        self.validate_goals()?;
        Ok(())
    }

    /// The occupancy grid: resolution, extent, log-odds updates, clamps, thresholds.
    fn validate_grid(&self) -> Result<(), ParamsError> {
        let p = self;
        check(
            "frontier.resolution",
            p.resolution,
            (0.01..=0.5).contains(&p.resolution),
            "must be in [0.01, 0.5] m",
        )?;
        check(
            "frontier.max_extent",
            p.max_extent,
            p.max_extent >= 1.0 && p.max_extent / p.resolution <= 20_000.0,
            "must be at least 1 m and at most 20000 cells",
        )?;
        check(
            "frontier.log_odds_hit",
            p.log_odds_hit,
            p.log_odds_hit > 0.0,
            "must be > 0",
        )?;
        check(
            "frontier.log_odds_miss",
            p.log_odds_miss,
            p.log_odds_miss < 0.0,
            "must be < 0",
        )?;
        check(
            "frontier.log_odds_min",
            p.log_odds_min,
            p.log_odds_min < p.free_threshold,
            "must be below frontier.free_threshold",
        )?;
        check(
            "frontier.log_odds_max",
            p.log_odds_max,
            p.log_odds_max > p.occupied_threshold,
            "must be above frontier.occupied_threshold",
        )?;
        check(
            "frontier.occupied_threshold",
            p.occupied_threshold,
            p.occupied_threshold > 0.0 && p.occupied_threshold <= p.log_odds_hit,
            "must be > 0 and at most frontier.log_odds_hit (one hit must be able to mark a cell)",
        )?;
        check(
            "frontier.free_threshold",
            p.free_threshold,
            p.free_threshold < 0.0 && p.free_threshold >= p.log_odds_miss,
            "must be < 0 and at least frontier.log_odds_miss (one crossing must be able to clear a cell)",
        )?;
        Ok(())
    }

    /// Path costs and frontier selection: inflation, clearance, size, goal radius, gain.
    fn validate_costs(&self) -> Result<(), ParamsError> {
        let p = self;
        check(
            "frontier.inflation_margin",
            p.inflation_margin,
            (0.0..=2.0).contains(&p.inflation_margin),
            "must be in [0, 2] m",
        )?;
        check(
            "frontier.clearance_band",
            p.clearance_band,
            p.clearance_band > 0.0,
            "must be > 0",
        )?;
        check(
            "frontier.clearance_weight",
            p.clearance_weight,
            p.clearance_weight >= 0.0,
            "must be >= 0",
        )?;
        check(
            "frontier.min_frontier_length",
            p.min_frontier_length,
            p.min_frontier_length >= 0.0,
            "must be >= 0",
        )?;
        check(
            "frontier.goal_radius",
            p.goal_radius,
            p.goal_radius > 0.0 && p.goal_radius <= 5.0,
            "must be in (0, 5] m",
        )?;
        check(
            "frontier.gain_weight",
            p.gain_weight,
            p.gain_weight >= 0.0,
            "must be >= 0",
        )?;
        Ok(())
    }

    /// Waypoints, goal tolerance, commitment (matching, hysteresis) and set-aside goals.
    fn validate_goals(&self) -> Result<(), ParamsError> {
        let p = self;
        check(
            "frontier.waypoint_spacing",
            p.waypoint_spacing,
            p.waypoint_spacing >= 2.0 * p.resolution,
            "must be at least two cells",
        )?;
        check(
            "frontier.goal_tolerance",
            p.goal_tolerance,
            p.goal_tolerance > 0.0,
            "must be > 0",
        )?;
        check(
            "frontier.match_radius",
            p.match_radius,
            p.match_radius > 0.0,
            "must be > 0",
        )?;
        check(
            "frontier.hysteresis_abs",
            p.hysteresis_abs,
            p.hysteresis_abs >= 0.0,
            "must be >= 0",
        )?;
        check(
            "frontier.hysteresis_rel",
            p.hysteresis_rel,
            (0.0..1.0).contains(&p.hysteresis_rel),
            "must be in [0, 1)",
        )?;
        check(
            "frontier.set_aside_radius",
            p.set_aside_radius,
            p.set_aside_radius > 0.0,
            "must be > 0",
        )?;
        check(
            "frontier.backoff_steps",
            p.backoff_steps.into(),
            p.backoff_steps >= 1,
            "must be >= 1",
        )?;
        check(
            "frontier.max_attempts",
            p.max_attempts.into(),
            p.max_attempts >= 1,
            "must be >= 1",
        )?;
        Ok(())
    }
}

/// A parameter file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ParamsFileError {
    /// Not valid TOML, or an unknown or mistyped field.
    #[error("frontier parameters: {0}")]
    Toml(#[from] toml::de::Error),
    /// A field is out of range.
    #[error("frontier parameters: {0}")]
    Invalid(#[from] ParamsError),
}

/// The robot's geometry as the explorer needs it (from the robot profile).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotGeometry {
    /// Radius of the footprint's enclosing circle, metres (`base.radius`).
    pub radius: f64,
    /// Clearance control keeps on top of the radius, metres (`control.safety_distance`).
    pub safety_distance: f64,
    /// Forward offset of the lidar from the base centre, metres (`lidar.mount_x`).
    pub lidar_x: f64,
    /// Yaw of the lidar's 0 angle relative to the heading, radians (`lidar.mount_yaw`).
    pub lidar_yaw: f64,
    /// Number of action headings (`model.n_headings`): the goal's `action` is the
    /// heading index nearest to the direction of travel, for monitoring.
    pub n_headings: u32,
}

impl RobotGeometry {
    /// From a (validated) robot profile.
    pub fn from_profile(profile: &RobotProfile) -> Self {
        Self {
            radius: profile.base.radius,
            safety_distance: profile.control.safety_distance,
            lidar_x: profile.lidar.mount_x,
            lidar_yaw: profile.lidar.mount_yaw,
            n_headings: profile.model.n_headings,
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), ParamsError> {
        check(
            "base.radius",
            self.radius,
            self.radius > 0.0 && self.radius <= 5.0,
            "must be in (0, 5] m",
        )?;
        check(
            "control.safety_distance",
            self.safety_distance,
            self.safety_distance >= 0.0,
            "must be >= 0",
        )?;
        check(
            "lidar.mount_x",
            self.lidar_x,
            self.lidar_x.abs() <= 2.0,
            "must be in [-2, 2] m",
        )?;
        check(
            "lidar.mount_yaw",
            self.lidar_yaw,
            self.lidar_yaw.abs() <= TAU,
            "must be in [-2π, 2π]",
        )?;
        check(
            "model.n_headings",
            self.n_headings.into(),
            (4..=64).contains(&self.n_headings),
            "must be in [4, 64]",
        )?;
        Ok(())
    }

    /// The obstacle inflation radius for `params`, metres.
    pub fn inflation_radius(&self, params: &FrontierParams) -> f64 {
        self.radius + self.safety_distance + params.inflation_margin
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_toml_overrides() {
        FrontierParams::default().validate().unwrap();
        let p = FrontierParams::from_toml("[frontier]\nresolution = 0.1\n").unwrap();
        assert_eq!(p.resolution, 0.1);
        assert_eq!(p.goal_radius, FrontierParams::default().goal_radius);
        let p = FrontierParams::from_toml("gain_weight = 0.5\n").unwrap();
        assert_eq!(p.gain_weight, 0.5);
    }

    #[test]
    fn bad_values_name_the_field() {
        let e = FrontierParams::from_toml("resolution = 2.0").unwrap_err();
        assert!(e.to_string().contains("frontier.resolution = 2"), "{e}");
        let e = FrontierParams::from_toml("resolutoin = 0.1").unwrap_err();
        assert!(e.to_string().contains("resolutoin"), "{e}");
        let bad = FrontierParams {
            free_threshold: -0.9,
            ..FrontierParams::default()
        };
        let e = bad.validate().unwrap_err();
        assert!(e.to_string().contains("frontier.free_threshold"), "{e}");
        let g = RobotGeometry {
            radius: f64::NAN,
            safety_distance: 0.0,
            lidar_x: 0.0,
            lidar_yaw: 0.0,
            n_headings: 12,
        };
        assert!(
            g.validate()
                .unwrap_err()
                .to_string()
                .contains("base.radius")
        );
    }

    #[test]
    fn geometry_from_the_shipped_profile() {
        let p = RobotProfile::builtin("turtlebot3_waffle").unwrap();
        let g = RobotGeometry::from_profile(&p);
        g.validate().unwrap();
        assert_eq!(g.radius, 0.22);
        let r = g.inflation_radius(&FrontierParams::default());
        assert!((r - 0.27).abs() < 1e-12, "{r}");
    }
}
