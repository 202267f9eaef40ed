//! The sections of a robot profile besides `[model]` and `[topics]`. Each has the
//! defaults of the reference design (a TurtleBot3-class robot) and a `validate()` whose
//! errors name the key as `section.field`.

use std::f64::consts::TAU;

use serde::{Deserialize, Serialize};

use super::{ConfigError, check};
use aifnav_messages::{PanoramaHeader, Scan};

/// The SSIM window shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SsimKernel {
    /// `ssim_window` x `ssim_window` uniform window (scikit-image's default).
    #[default]
    Uniform,
    /// Gaussian window of standard deviation `ssim_sigma` (scikit-image's
    /// `gaussian_weights=True`).
    Gaussian,
}

/// `[perception]`: panorama matching (SPEC §9).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionParams {
    /// SSIM at or above which a view matches a stored one, strictly in (0, 1).
    pub match_threshold: f64,
    /// Working width of the panorama (resized grey image), pixels.
    pub panorama_width: u32,
    /// Working height of the panorama, pixels.
    pub panorama_height: u32,
    /// Heading error absorbed by circular column shifts when matching, ± degrees.
    pub yaw_tolerance_deg: f64,
    /// SSIM window shape.
    pub ssim_kernel: SsimKernel,
    /// SSIM window side, pixels: odd, at most the working height and width.
    pub ssim_window: u32,
    /// Standard deviation of the Gaussian window, pixels (`ssim_kernel = "gaussian"`).
    pub ssim_sigma: f64,
    /// SSIM stabiliser K1.
    pub ssim_k1: f64,
    /// SSIM stabiliser K2.
    pub ssim_k2: f64,
    /// Views of states within this distance of the predicted pose are compared first,
    /// metres.
    pub local_match_radius: f64,
    /// Views within `local_match_radius` compared at most: the nearest, then the others
    /// nearest by global descriptor (where the robot has stood many times dozens lie
    /// within the radius). Between 1 and 100,000.
    pub local_match_candidates: u32,
    /// A match measures the heading error (`model.heading_gain`) only when the matched
    /// view was stored within this distance of the believed position, metres, and its
    /// column shift is inside the tolerance (not at its edge): seen from farther, the
    /// shift of a match is mostly parallax, not heading.
    pub heading_match_radius: f64,
    /// Full stored views the perception node keeps decoded in memory when its views live
    /// in the view journal on disk (`--views`): a bounded LRU cache, about
    /// `panorama_width × panorama_height` bytes per view (16 KB at 256×64). Between 1 and
    /// 1,000,000.
    pub view_cache: u32,
}

impl Default for PerceptionParams {
    fn default() -> Self {
        Self {
            match_threshold: 0.7,
            panorama_width: 256,
            panorama_height: 64,
            yaw_tolerance_deg: 10.0,
            ssim_kernel: SsimKernel::Uniform,
            ssim_window: 7,
            ssim_sigma: 1.5,
            ssim_k1: 0.01,
            ssim_k2: 0.03,
            local_match_radius: 2.0,
            local_match_candidates: 16,
            heading_match_radius: 0.5,
            view_cache: 1024,
        }
    }
}

impl PerceptionParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check::open_unit("perception.match_threshold", self.match_threshold)?;
        check::range_u32("perception.panorama_width", self.panorama_width, 16, 4096)?;
        check::range_u32("perception.panorama_height", self.panorama_height, 8, 1024)?;
        check::range_f64(
            "perception.yaw_tolerance_deg",
            self.yaw_tolerance_deg,
            0.0,
            180.0,
        )?;
        let w = self.ssim_window;
        let max = self.panorama_height.min(self.panorama_width);
        if w < 3 || w.is_multiple_of(2) || w > max {
            return Err(ConfigError::invalid(
                "perception.ssim_window",
                w,
                format!("must be odd, at least 3 and at most the panorama's smaller side ({max})"),
            ));
        }
        check::positive("perception.ssim_sigma", self.ssim_sigma)?;
        check::open_unit("perception.ssim_k1", self.ssim_k1)?;
        check::open_unit("perception.ssim_k2", self.ssim_k2)?;
        check::positive("perception.local_match_radius", self.local_match_radius)?;
        check::range_u32(
            "perception.local_match_candidates",
            self.local_match_candidates,
            1,
            100_000,
        )?;
        check::non_negative("perception.heading_match_radius", self.heading_match_radius)?;
        check::range_u32("perception.view_cache", self.view_cache, 1, 1_000_000)?;
        Ok(())
    }
}

/// `[lidar]`: the planar 360° lidar.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LidarParams {
    /// Beams per revolution, `1..=Scan::MAX_BEAMS`.
    pub beams: u32,
    /// Shortest valid range, metres.
    pub range_min: f64,
    /// Longest valid range, metres.
    pub range_max: f64,
    /// Standard deviation of the range noise (simulator), metres.
    pub noise_std: f64,
    /// Scans per second.
    pub rate_hz: f64,
    /// Forward offset of the lidar from the base centre, metres.
    pub mount_x: f64,
    /// Yaw of the lidar's 0 angle relative to the robot's forward axis, radians.
    pub mount_yaw: f64,
}

impl Default for LidarParams {
    /// A TurtleBot3 LDS-01.
    fn default() -> Self {
        Self {
            beams: 360,
            range_min: 0.12,
            range_max: 3.5,
            noise_std: 0.01,
            rate_hz: 5.0,
            mount_x: 0.0,
            mount_yaw: 0.0,
        }
    }
}

impl LidarParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check::range_u32("lidar.beams", self.beams, 1, Scan::MAX_BEAMS as u32)?;
        check::non_negative("lidar.range_min", self.range_min)?;
        check::positive("lidar.range_max", self.range_max)?;
        if self.range_max <= self.range_min {
            return Err(ConfigError::invalid(
                "lidar.range_max",
                self.range_max,
                format!("must be greater than lidar.range_min ({})", self.range_min),
            ));
        }
        check::non_negative("lidar.noise_std", self.noise_std)?;
        check::positive("lidar.rate_hz", self.rate_hz)?;
        check::range_f64("lidar.mount_x", self.mount_x, -2.0, 2.0)?;
        check::range_f64("lidar.mount_yaw", self.mount_yaw, -TAU, TAU)?;
        Ok(())
    }
}

/// `[camera]`: the source of panoramas.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraParams {
    /// Whether the robot sees all round: one 360° camera (the gateway subscribes
    /// `topics.camera`) or a rig of cameras (`mount_yaws`, on `topics.cameras`). The
    /// simulator renders panoramas either way.
    pub panoramic: bool,
    /// Width of the raw equirectangular image, pixels; of each camera's image in a rig.
    pub width: u32,
    /// Height of the raw image (of each camera's image in a rig), pixels.
    pub height: u32,
    /// Yaw of the image's column 0 relative to the robot's forward axis, radians (one
    /// 360° camera).
    pub mount_yaw: f64,
    /// A rig of cameras instead of one 360° camera: per entry of `topics.cameras`, the
    /// direction its image's centre looks in, relative to the robot's forward axis,
    /// radians counter-clockwise. The cameras must be evenly spaced, each covering
    /// `2π / N` of the panorama (`width` columns); the gateway joins one image of each,
    /// taken after the same motion, in the order of these yaws. Empty (the default): one
    /// 360° camera.
    pub mount_yaws: Vec<f64>,
    /// Panoramas per second (the simulator renders one per step in lock-step mode).
    pub rate_hz: f64,
}

impl Default for CameraParams {
    fn default() -> Self {
        Self {
            panoramic: false,
            width: 1024,
            height: 256,
            mount_yaw: 0.0,
            mount_yaws: Vec::new(),
            rate_hz: 5.0,
        }
    }
}

impl CameraParams {
    /// Checks every field; the image must fit a panorama payload.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check::range_u32("camera.width", self.width, 16, PanoramaHeader::MAX_WIDTH)?;
        check::range_u32("camera.height", self.height, 8, PanoramaHeader::MAX_HEIGHT)?;
        let cameras = self.mount_yaws.len().max(1);
        let width = self.width as usize * cameras;
        if width > PanoramaHeader::MAX_WIDTH as usize {
            return Err(ConfigError::invalid(
                "camera.width",
                self.width,
                format!(
                    "{cameras} cameras of {} columns make {width}, more than the panorama maximum of {}",
                    self.width,
                    PanoramaHeader::MAX_WIDTH
                ),
            ));
        }
        let bytes = width * self.height as usize * 3;
        if bytes > PanoramaHeader::MAX_PAYLOAD_BYTES {
            return Err(ConfigError::invalid(
                "camera.height",
                self.height,
                format!(
                    "{width} x {} RGB is {bytes} bytes, more than the panorama maximum of {}",
                    self.height,
                    PanoramaHeader::MAX_PAYLOAD_BYTES
                ),
            ));
        }
        check::range_f64("camera.mount_yaw", self.mount_yaw, -TAU, TAU)?;
        self.validate_rig()?;
        check::positive("camera.rate_hz", self.rate_hz)?;
        Ok(())
    }

    /// Columns of the panorama the camera gives: `width`, times the cameras of a rig.
    pub fn panorama_width(&self) -> u32 {
        self.width * self.mount_yaws.len().max(1) as u32
    }

    /// The rig's yaws: finite, within ±2π, evenly spaced (to 1 mrad), at most 16 cameras.
    fn validate_rig(&self) -> Result<(), ConfigError> {
        const MAX_CAMERAS: usize = 16;
        const SPACING_TOLERANCE: f64 = 1e-3;
        let yaws = &self.mount_yaws;
        if yaws.len() > MAX_CAMERAS {
            return Err(ConfigError::invalid(
                "camera.mount_yaws",
                format!("{} entries", yaws.len()),
                format!("at most {MAX_CAMERAS} cameras"),
            ));
        }
        for (i, &y) in yaws.iter().enumerate() {
            if !(-TAU..=TAU).contains(&y) {
                return Err(ConfigError::invalid(
                    "camera.mount_yaws",
                    format!("[{i}] = {y}"),
                    "must be finite and within -2π..2π rad",
                ));
            }
        }
        let wrap = |a: f64| (a + std::f64::consts::PI).rem_euclid(TAU) - std::f64::consts::PI;
        let mut sorted: Vec<f64> = yaws.iter().map(|&y| wrap(y)).collect();
        sorted.sort_by(f64::total_cmp);
        let spacing = TAU / yaws.len().max(1) as f64;
        for (k, y) in sorted.iter().enumerate() {
            if wrap(y - sorted[0] - k as f64 * spacing).abs() > SPACING_TOLERANCE {
                return Err(ConfigError::invalid(
                    "camera.mount_yaws",
                    format!("{yaws:?}"),
                    format!(
                        "the cameras must be evenly spaced, {spacing:.4} rad apart, each covering 2π / {}",
                        yaws.len()
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// `[base]`: the differential-drive base.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaseParams {
    /// Radius of the circle enclosing the footprint, metres (collisions).
    pub radius: f64,
    /// Distance between the wheels, metres.
    pub wheel_separation: f64,
    /// Top forward speed, m/s.
    pub max_linear: f64,
    /// Top yaw rate, rad/s.
    pub max_angular: f64,
    /// Forward acceleration limit, m/s².
    pub max_linear_accel: f64,
    /// Yaw acceleration limit, rad/s².
    pub max_angular_accel: f64,
}

impl Default for BaseParams {
    /// A TurtleBot3 Waffle.
    fn default() -> Self {
        Self {
            radius: 0.22,
            wheel_separation: 0.287,
            max_linear: 0.26,
            max_angular: 1.82,
            max_linear_accel: 1.0,
            max_angular_accel: 3.0,
        }
    }
}

impl BaseParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check::range_f64("base.radius", self.radius, 0.01, 5.0)?;
        check::range_f64("base.wheel_separation", self.wheel_separation, 0.01, 10.0)?;
        check::positive("base.max_linear", self.max_linear)?;
        check::positive("base.max_angular", self.max_angular)?;
        check::positive("base.max_linear_accel", self.max_linear_accel)?;
        check::positive("base.max_angular_accel", self.max_angular_accel)?;
        Ok(())
    }
}

/// Who drives the robot to a goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ControlBackend {
    /// The control node's built-in local planner, publishing `cmd_vel`.
    #[default]
    Builtin,
    /// Nav2's `navigate_to_pose` action, through the gateway.
    Nav2,
}

/// `[control]`: driving to a goal and deciding reached / blocked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlParams {
    /// Who drives.
    pub backend: ControlBackend,
    /// Control loop rate, Hz.
    pub rate_hz: f64,
    /// Smallest distance to the target that counts as reached, metres (a goal's own
    /// tolerance applies when larger); below `model.influence_radius`.
    pub goal_tolerance: f64,
    /// No progress of `min_progress` within this time means blocked, seconds.
    pub blocked_timeout_s: f64,
    /// Progress that resets the blocked timer, metres.
    pub min_progress: f64,
    /// A motion that takes longer than this is aborted, seconds.
    pub motion_timeout_s: f64,
    /// Clearance ahead (beyond `base.radius`) at which the robot stops, metres.
    pub safety_distance: f64,
    /// Gain from distance to forward speed, 1/s.
    pub linear_gain: f64,
    /// Gain from heading error to yaw rate, 1/s.
    pub angular_gain: f64,
    /// Heading error above which the robot turns in place before driving, degrees.
    pub turn_in_place_deg: f64,
}

impl Default for ControlParams {
    fn default() -> Self {
        Self {
            backend: ControlBackend::Builtin,
            rate_hz: 20.0,
            goal_tolerance: 0.1,
            blocked_timeout_s: 5.0,
            min_progress: 0.02,
            motion_timeout_s: 60.0,
            safety_distance: 0.05,
            linear_gain: 0.8,
            angular_gain: 2.0,
            turn_in_place_deg: 45.0,
        }
    }
}

impl ControlParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check::range_f64("control.rate_hz", self.rate_hz, 1.0, 1000.0)?;
        check::positive("control.goal_tolerance", self.goal_tolerance)?;
        check::positive("control.blocked_timeout_s", self.blocked_timeout_s)?;
        check::positive("control.min_progress", self.min_progress)?;
        check::positive("control.motion_timeout_s", self.motion_timeout_s)?;
        if self.motion_timeout_s < self.blocked_timeout_s {
            return Err(ConfigError::invalid(
                "control.motion_timeout_s",
                self.motion_timeout_s,
                format!(
                    "must be at least control.blocked_timeout_s ({})",
                    self.blocked_timeout_s
                ),
            ));
        }
        check::non_negative("control.safety_distance", self.safety_distance)?;
        check::positive("control.linear_gain", self.linear_gain)?;
        check::positive("control.angular_gain", self.angular_gain)?;
        check::range_f64(
            "control.turn_in_place_deg",
            self.turn_in_place_deg,
            0.0,
            180.0,
        )?;
        Ok(())
    }
}

/// `[sim]`: the built-in simulator. With `[base]`, `[lidar]`, `[camera]`/`[perception]`
/// and `[control]` it is the simulator's whole parameter set: the simulator has no
/// defaults of its own.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimParams {
    /// Physics rate, Hz (at least; rounded up to a whole number of steps per control
    /// tick).
    pub rate_hz: f64,
    /// Standard deviation of the odometry position drift per metre driven, metres.
    pub odom_noise_per_m: f64,
    /// Standard deviation of the odometry yaw drift per radian turned, radians.
    pub odom_noise_per_rad: f64,
    /// Standard deviation of the odometry yaw drift per metre driven, radians.
    pub odom_rot_noise_per_m: f64,
    /// Contacts closer together than this are one collision episode, seconds.
    pub collision_debounce_s: f64,
    /// How panoramas are rendered (`[sim.render]`).
    pub render: RenderParams,
}

impl Default for SimParams {
    fn default() -> Self {
        Self {
            rate_hz: 50.0,
            odom_noise_per_m: 0.02,
            odom_noise_per_rad: 0.01,
            odom_rot_noise_per_m: 0.01,
            collision_debounce_s: 0.5,
            render: RenderParams::default(),
        }
    }
}

impl SimParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check::range_f64("sim.rate_hz", self.rate_hz, 1.0, 10_000.0)?;
        check::range_f64("sim.odom_noise_per_m", self.odom_noise_per_m, 0.0, 1.0)?;
        check::range_f64("sim.odom_noise_per_rad", self.odom_noise_per_rad, 0.0, 1.0)?;
        check::range_f64(
            "sim.odom_rot_noise_per_m",
            self.odom_rot_noise_per_m,
            0.0,
            1.0,
        )?;
        check::range_f64(
            "sim.collision_debounce_s",
            self.collision_debounce_s,
            0.0,
            60.0,
        )?;
        self.render.validate()
    }
}

/// `[sim.render]`: the simulator's panorama renderer (the image size is the camera's or
/// perception's working size).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderParams {
    /// Vertical field of view, degrees (0, 180).
    pub vertical_fov_deg: f64,
    /// Camera height above the floor, metres.
    pub camera_height: f64,
    /// Height of the map's walls, metres (above the camera).
    pub wall_height: f64,
    /// Farthest wall drawn, metres (beyond: floor and ceiling meet at the horizon).
    pub max_range: f64,
    /// Side of the square regions that share a wall texture, metres.
    pub region_size: f64,
    /// Distance at which colours are darkened halfway, metres.
    pub fog_distance: f64,
    /// A non-free component is a fixture (shelf, furniture) only if at least this thick,
    /// metres, so thin wall pieces between doors stay structure.
    pub fixture_min_thickness: f64,
    /// ... and at most this large, m², so the islands a maze's corridors cut out stay
    /// structure.
    pub fixture_max_area: f64,
}

impl Default for RenderParams {
    fn default() -> Self {
        Self {
            vertical_fov_deg: 90.0,
            camera_height: 0.5,
            wall_height: 2.5,
            max_range: 50.0,
            region_size: 2.0,
            fog_distance: 10.0,
            fixture_min_thickness: 0.4,
            fixture_max_area: 6.0,
        }
    }
}

impl RenderParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check::range_f64(
            "sim.render.vertical_fov_deg",
            self.vertical_fov_deg,
            1.0,
            179.0,
        )?;
        check::range_f64("sim.render.camera_height", self.camera_height, 0.01, 10.0)?;
        check::range_f64("sim.render.wall_height", self.wall_height, 0.01, 100.0)?;
        if self.camera_height >= self.wall_height {
            return Err(ConfigError::invalid(
                "sim.render.camera_height",
                self.camera_height,
                format!(
                    "must be below sim.render.wall_height ({})",
                    self.wall_height
                ),
            ));
        }
        check::range_f64("sim.render.max_range", self.max_range, 0.1, 10_000.0)?;
        check::range_f64("sim.render.region_size", self.region_size, 0.05, 1000.0)?;
        check::range_f64("sim.render.fog_distance", self.fog_distance, 0.1, 10_000.0)?;
        check::range_f64(
            "sim.render.fixture_min_thickness",
            self.fixture_min_thickness,
            0.0,
            100.0,
        )?;
        check::range_f64(
            "sim.render.fixture_max_area",
            self.fixture_max_area,
            0.0,
            1.0e6,
        )?;
        Ok(())
    }
}

/// `[map]`: the cognitive map inference publishes for the gateway (RViz's map markers).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapParams {
    /// Least time between two map messages, seconds of the host clock inference is given
    /// (`0..=3600`; 0: after every step that changed the map). A map that did not change
    /// (states, edges, believed state) is not sent again.
    pub publish_period_s: f64,
    /// Edges below this transition probability are left out of the message (`0..=1`).
    pub edge_floor: f64,
}

impl Default for MapParams {
    fn default() -> Self {
        Self {
            publish_period_s: 1.0,
            edge_floor: 0.05,
        }
    }
}

impl MapParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check::range_f64("map.publish_period_s", self.publish_period_s, 0.0, 3600.0)?;
        check::range_f64("map.edge_floor", self.edge_floor, 0.0, 1.0)?;
        Ok(())
    }

    /// [`Self::publish_period_s`] in nanoseconds.
    pub fn publish_period_ns(&self) -> u64 {
        (self.publish_period_s * 1e9).round() as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate() {
        PerceptionParams::default().validate().unwrap();
        LidarParams::default().validate().unwrap();
        CameraParams::default().validate().unwrap();
        BaseParams::default().validate().unwrap();
        ControlParams::default().validate().unwrap();
        SimParams::default().validate().unwrap();
        MapParams::default().validate().unwrap();
        assert_eq!(MapParams::default().publish_period_ns(), 1_000_000_000);
    }

    #[test]
    fn a_camera_rig_must_be_evenly_spaced_and_fit_a_panorama() {
        use std::f64::consts::FRAC_PI_2;
        let rig = |yaws: Vec<f64>, width: u32| CameraParams {
            panoramic: true,
            width,
            height: 240,
            mount_yaws: yaws,
            ..Default::default()
        };
        // Four cameras a quarter turn apart, in any order and any wrap.
        let four = vec![0.0, FRAC_PI_2, -FRAC_PI_2, 2.0 * FRAC_PI_2];
        rig(four.clone(), 640).validate().unwrap();
        rig(vec![0.3, 0.3 + 2.0 * FRAC_PI_2], 640)
            .validate()
            .unwrap();
        for (yaws, width, field) in [
            (vec![0.0, 1.0, 2.0], 640, "camera.mount_yaws"),
            (vec![0.0, f64::NAN], 640, "camera.mount_yaws"),
            (vec![0.0; 17], 16, "camera.mount_yaws"),
            // 4 x 2100 columns exceed the panorama's 8192.
            (four, 2100, "camera.width"),
        ] {
            let e = rig(yaws.clone(), width).validate().unwrap_err();
            assert!(e.to_string().starts_with(field), "{yaws:?}: {e}");
        }
    }

    #[test]
    fn errors_name_section_and_field() {
        let e = PerceptionParams {
            ssim_window: 8,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(
            e.to_string().starts_with("perception.ssim_window = 8"),
            "{e}"
        );
        let e = LidarParams {
            range_max: 0.1,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().starts_with("lidar.range_max = 0.1"), "{e}");
        let e = LidarParams {
            beams: 4096,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().starts_with("lidar.beams = 4096"), "{e}");
        let e = CameraParams {
            width: 8192,
            height: 4096,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().starts_with("camera.height"), "{e}");
        let e = BaseParams {
            max_linear: f64::NAN,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().starts_with("base.max_linear = NaN"), "{e}");
        let e = ControlParams {
            motion_timeout_s: 1.0,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().starts_with("control.motion_timeout_s"), "{e}");
        let e = SimParams {
            odom_noise_per_m: -0.1,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().starts_with("sim.odom_noise_per_m"), "{e}");
        let e = SimParams {
            collision_debounce_s: f64::NAN,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().starts_with("sim.collision_debounce_s"), "{e}");
        let e = SimParams {
            render: RenderParams {
                camera_height: 3.0,
                ..Default::default()
            },
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(
            e.to_string().starts_with("sim.render.camera_height = 3"),
            "{e}"
        );
        let e = SimParams {
            render: RenderParams {
                vertical_fov_deg: 180.0,
                ..Default::default()
            },
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(
            e.to_string().starts_with("sim.render.vertical_fov_deg"),
            "{e}"
        );
        for period in [-1.0, f64::NAN, 4000.0] {
            let e = MapParams {
                publish_period_s: period,
                ..Default::default()
            }
            .validate()
            .unwrap_err();
            assert!(e.to_string().starts_with("map.publish_period_s"), "{e}");
        }
        for floor in [-0.1, 1.5, f64::INFINITY] {
            let e = MapParams {
                edge_floor: floor,
                ..Default::default()
            }
            .validate()
            .unwrap_err();
            assert!(e.to_string().starts_with("map.edge_floor"), "{e}");
        }
    }
}
