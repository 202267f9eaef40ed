//! `aifnav-gateway`: the gateway node (see `aifnav_gateway::process`).

fn main() -> anyhow::Result<()> {
    aifnav_runtime::init_logging();
    aifnav_gateway::process::main_with_args(std::env::args_os())?;
    Ok(())
}
