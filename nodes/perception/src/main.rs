//! `aifnav-perception`: the perception node (see `aifnav_perception::node`).

fn main() -> anyhow::Result<()> {
    shared_types::node_args::init_logging();
    aifnav_perception::node::main_with_args(std::env::args_os())
}
