//! A picture of a place: the panorama the robot's camera would capture at a map pose of
//! a world, as an RGB image (`aifnav panorama`). It is what `aifnav goal --image` takes:
//! a goal picture made without driving there.

use aifnav_config::RobotProfile;

use crate::config::has_camera_section;
use crate::core::geom::Pose2;
use crate::core::map::CellState;
use crate::core::panorama::PanoramaRenderer;
use crate::core::sim::SimParams;
use crate::core::worlds::World;

/// Why a picture could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PictureError {
    /// The world did not load.
    #[error("world {world:?} did not load")]
    World {
        world: String,
        #[source]
        source: Box<crate::core::map::MapError>,
    },
    /// The robot profile did not load.
    #[error("robot profile {robot:?} did not load")]
    Robot {
        robot: String,
        #[source]
        source: Box<aifnav_config::ProfileError>,
    },
    /// The pose is not on the map's free floor.
    #[error("pose ({x:.2}, {y:.2}) is {what} in world {world:?}")]
    Pose {
        world: String,
        x: f64,
        y: f64,
        what: &'static str,
    },
    /// The renderer refused its parameters.
    #[error("the panorama renderer refused the profile's camera")]
    Render(#[from] crate::core::error::SimError),
}

/// The panorama `robot`'s camera would capture in `world` (a shipped name or a Nav2
/// YAML) at map pose `pose` (camera mount yaw included). Refused off the map or off
/// free floor.
pub fn render_picture(
    world: &str,
    robot: &str,
    pose: Pose2,
) -> Result<image::RgbImage, PictureError> {
    let w = World::resolve(world).map_err(|source| PictureError::World {
        world: world.into(),
        source: Box::new(source),
    })?;
    let profile = RobotProfile::resolve(robot).map_err(|source| PictureError::Robot {
        robot: robot.into(),
        source: Box::new(source),
    })?;
    let what = match w.grid.world_to_cell(pose.x, pose.y) {
        None => Some("off the map"),
        Some(_) if w.grid.state_at(pose.x, pose.y) == CellState::Free => None,
        Some(_) => Some("not on free floor"),
    };
    if let Some(what) = what {
        return Err(PictureError::Pose {
            world: world.into(),
            x: pose.x,
            y: pose.y,
            what,
        });
    }
    let (params, _) = SimParams::from_profile(&profile, has_camera_section(robot));
    let renderer = PanoramaRenderer::new(&w.grid, params.panorama)?;
    let camera = Pose2::new(
        pose.x,
        pose.y,
        crate::core::geom::wrap_angle(pose.yaw + profile.camera.mount_yaw),
    );
    Ok(renderer.render(&w.grid, &[], &camera).to_image())
}
