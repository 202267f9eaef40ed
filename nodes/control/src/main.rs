//! `aifnav-control`: the built-in local planner behind iceoryx2. Subscribes goal, scan,
//! odom (and motion_result, to skip goals already reported); publishes cmd_vel and
//! motion_result. See `aifnav_control::adapter` for the protocol.

#![forbid(unsafe_code)]

fn main() -> anyhow::Result<()> {
    aifnav_runtime::init_logging();
    aifnav_control::process::main_with_args(std::env::args_os())
}
