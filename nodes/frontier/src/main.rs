//! `aifnav-frontier`: the frontier explorer node (see `aifnav_frontier::process`).

#![forbid(unsafe_code)]

fn main() -> anyhow::Result<()> {
    aifnav_runtime::init_logging();
    aifnav_frontier::process::main_with_args(std::env::args_os())
}
