//! `aifnav-sim`: the simulator process (see `aifnav_sim::process`).

#![forbid(unsafe_code)]

fn main() -> anyhow::Result<()> {
    aifnav_runtime::init_logging();
    aifnav_sim::process::main_with_args(std::env::args_os())
}
