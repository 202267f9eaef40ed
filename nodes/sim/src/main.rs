//! `aifnav-sim`: the simulator process (see `aifnav_sim::node`).

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    aifnav_sim::node::main_with_args(std::env::args_os())
}
