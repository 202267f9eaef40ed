//! `aifnav-perception`: the perception node (see `aifnav_perception::process`).

#![forbid(unsafe_code)]

fn main() -> anyhow::Result<()> {
    aifnav_runtime::init_logging();
    aifnav_perception::process::main_with_args(std::env::args_os())
}
