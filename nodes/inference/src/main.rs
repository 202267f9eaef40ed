//! `aifnav-inference`: the inference node (see `aifnav_inference::runner`).

#![forbid(unsafe_code)]

fn main() -> anyhow::Result<()> {
    aifnav_runtime::init_logging();
    aifnav_inference::runner::main_with_args(std::env::args_os())
}
