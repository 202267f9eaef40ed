//! `aifnav-inference`: the inference node (see `aifnav_inference::process`).

#![forbid(unsafe_code)]

fn main() -> anyhow::Result<()> {
    aifnav_runtime::init_logging();
    aifnav_inference::process::main_with_args(std::env::args_os())
}
