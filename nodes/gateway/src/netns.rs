//! A network namespace of this process's own, for DDS that must not reach a real network
//! (benchmarks; the interop tests make theirs with `unshare --net`).

use std::ffi::OsStr;
use std::process::Command;

/// What [`set_up_loopback`] does, as a shell line for [`command_in_own_netns`].
const LOOPBACK_SHELL: &str = "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo && exec \"$@\"";

/// Why the namespace could not be made.
#[derive(Debug, thiserror::Error)]
#[error("network namespace: {0}")]
pub struct NetnsError(String);

/// Moves the calling thread (and every thread and process it starts from now on) into a
/// new network namespace with only loopback, up, with multicast and a multicast route
/// (DDS discovery needs them). Call it before any thread is started. Needs
/// CAP_SYS_ADMIN (root) and the `ip` command.
pub fn enter_own_network_namespace() -> Result<(), NetnsError> {
    // SAFETY: unshare(2) with one flag; it touches no memory of ours and changes only
    // this thread's network namespace.
    if unsafe { libc::unshare(libc::CLONE_NEWNET) } != 0 {
        return Err(NetnsError(format!(
            "unshare(CLONE_NEWNET): {} (needs CAP_SYS_ADMIN, e.g. root)",
            std::io::Error::last_os_error()
        )));
    }
    set_up_loopback()
}

/// In a fresh network namespace: brings loopback up with multicast and routes multicast
/// to it (DDS discovery needs both).
pub fn set_up_loopback() -> Result<(), NetnsError> {
    for args in [
        &["link", "set", "lo", "up"][..],
        &["link", "set", "lo", "multicast", "on"],
        &["route", "add", "224.0.0.0/4", "dev", "lo"],
    ] {
        let out = Command::new("ip")
            .args(args)
            .output()
            .map_err(|e| NetnsError(format!("cannot run `ip {}`: {e}", args.join(" "))))?;
        if !out.status.success() {
            return Err(NetnsError(format!(
                "`ip {}`: {}",
                args.join(" "),
                String::from_utf8_lossy(&out.stderr).trim()
            )));
        }
    }
    Ok(())
}

/// A command that runs `program` in a new network namespace with loopback set up as
/// [`set_up_loopback`] sets it up (`unshare --net`, then `ip`): for a test that starts a
/// whole DDS stack (or re-runs itself) where nothing can reach a real network. Add the
/// program's arguments to it. Needs CAP_SYS_ADMIN (root); when it is missing, `unshare`
/// fails and says "unshare failed" on stderr.
pub fn command_in_own_netns(program: impl AsRef<OsStr>) -> Command {
    let mut c = Command::new("unshare");
    c.args(["--net", "--", "sh", "-c", LOOPBACK_SHELL, "netns"])
        .arg(program);
    c
}
