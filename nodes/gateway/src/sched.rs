//! Real-time scheduling of the calling thread, for benchmarks that measure the gateway as a
//! robot PC runs it. On a robot systemd sets it (`CPUSchedulingPolicy=fifo` in the
//! gateway's unit, written by `aifnav install-units`), before the node starts.

/// Sets the calling thread to `SCHED_FIFO` at `priority` (1–99), or back to the default
/// time-sharing `SCHED_OTHER` with `None`. Threads it starts afterwards inherit the
/// policy (threads already running keep theirs). Fails without root, `CAP_SYS_NICE` or
/// an `RLIMIT_RTPRIO` of at least `priority` (`EPERM`), or on a priority out of range
/// (`EINVAL`).
pub fn set_thread_fifo(priority: Option<i32>) -> std::io::Result<()> {
    let (policy, sched_priority) = match priority {
        Some(p) => (libc::SCHED_FIFO, p),
        None => (libc::SCHED_OTHER, 0),
    };
    let param = libc::sched_param { sched_priority };
    // SAFETY: sched_setscheduler(2) with pid 0 acts on the calling thread and only reads
    // `param`, a valid sched_param that outlives the call.
    if unsafe { libc::sched_setscheduler(0, policy, &param) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_priority_out_of_range_is_refused() {
        let e = set_thread_fifo(Some(100)).unwrap_err();
        assert_eq!(e.raw_os_error(), Some(libc::EINVAL), "{e}");
        // The default policy can always be set.
        set_thread_fifo(None).unwrap();
    }
}
