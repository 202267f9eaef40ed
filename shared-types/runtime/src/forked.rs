//! Work done in a child process forked from the node: it sees the node's memory as it
//! was at the fork, copy-on-write, while the node goes on. This is how a node writes a
//! checkpoint of its whole state without keeping a copy of that state (as Redis's
//! background save does): the kernel copies only the pages the node changes while the
//! child runs, and the child's own memory (its encoding) is given back when it exits.
//!
//! - The child runs one closure, reports how it went through a pipe and ends with
//!   `_exit`: no destructor and no `atexit` handler of the node runs in it, so nothing
//!   the node owns (its iceoryx2 services, its files) is released or flushed by the child.
//! - It dies with the thread that forked it (`PR_SET_PDEATHSIG`): a killed node leaves
//!   no writer behind (and one killed between the fork and that call is noticed by the
//!   child, which then exits at once).
//! - It runs at the node's priority, as a thread of the node would: it changes no
//!   scheduling attribute (a node's systemd unit forbids those system calls, and a
//!   forbidden call kills the process).
//!
//! **What the closure may do.** A child of a multi-threaded process holds only the
//! forking thread, and a lock another thread held at the fork stays held in it. glibc
//! makes its `malloc` safe across `fork` itself, and file I/O takes no lock in the
//! process. So the closure may allocate, compute and write files; it must not log,
//! print, or take a lock another thread could hold. A panic in it is caught and
//! reported (the default panic hook prints it on stderr). The child closes every
//! descriptor it inherited but stdin, stdout, stderr and its report's pipe.
//!
//! Linux only (the whole stack is: iceoryx2 shared memory, systemd).

use std::io::{Read, Write};
use std::os::fd::{AsRawFd, RawFd};
use std::time::{Duration, Instant};

/// Why work in a forked child did not succeed.
#[derive(Debug, thiserror::Error)]
pub enum ForkedError {
    /// The child could not be started (its pipe or the fork failed, e.g. out of memory
    /// or processes).
    #[error("cannot start a child process: {0}")]
    Spawn(#[source] std::io::Error),
    /// The work returned this error.
    #[error("{0}")]
    Failed(String),
    /// The work panicked with this message.
    #[error("the child process panicked: {0}")]
    Panicked(String),
    /// The child ended without a report (killed by a signal, or its parent died first).
    #[error("child process {pid} ended without a report: {how}")]
    Died {
        /// Its process id.
        pid: i32,
        /// How it ended (exit status or signal).
        how: String,
    },
    /// Waiting for the child or reading its report failed.
    #[error("waiting for child process {pid}: {source}")]
    Wait {
        /// Its process id.
        pid: i32,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// A child process doing one piece of work ([`spawn`]). Dropping it waits for the child
/// (no zombie is left).
#[derive(Debug)]
pub struct Forked {
    pid: libc::pid_t,
    report: Option<std::io::PipeReader>,
    /// The wait status once the child is reaped.
    status: Option<libc::c_int>,
}

/// What a child's work cost ([`Forked::wait`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Done {
    /// The work's time, in the child.
    pub elapsed: Duration,
    /// How far the child's resident memory rose above what it started with (the
    /// node's pages it shares), at its peak: what the work allocated. `None` where
    /// `/proc` does not say.
    pub peak_growth: Option<u64>,
}

/// The report's head: the outcome's tag, the time (ns), the peak growth (bytes).
const REPORT_HEAD: usize = 17;
const OK: u8 = 0;
const FAILED: u8 = 1;
const PANICKED: u8 = 2;
/// The child's exit code when its parent was gone before it could ask to die with it.
const ORPHANED: libc::c_int = 70;
/// Longest error message a child reports (a pipe holds at least 4 KiB without blocking).
const MAX_MESSAGE: usize = 3000;

/// Forks a child that runs `work` on the image of this process's memory at this moment
/// and exits; returns at once in the parent. `work` is never run in the parent. See the
/// module docs for what `work` may do. The child is called `name` (its `comm`, what `ps`
/// and `top` show, at most 15 bytes; its command line stays the node's).
pub fn spawn<F>(name: &str, work: F) -> Result<Forked, ForkedError>
where
    F: FnOnce() -> Result<(), String>,
{
    let name = std::ffi::CString::new(
        name.as_bytes()
            .iter()
            .copied()
            .take(15)
            .collect::<Vec<u8>>(),
    )
    .map_err(|e| ForkedError::Spawn(std::io::Error::new(std::io::ErrorKind::InvalidInput, e)))?;
    let (reader, writer) = std::io::pipe().map_err(ForkedError::Spawn)?;
    // SAFETY: getpid has no preconditions.
    let parent = unsafe { libc::getpid() };
    // SAFETY: fork has no preconditions; the child only runs `child`, which never
    // returns (it ends with `_exit`) and does what the module docs allow.
    let pid = unsafe { libc::fork() };
    match pid {
        -1 => Err(ForkedError::Spawn(std::io::Error::last_os_error())),
        0 => {
            drop(reader);
            child(parent, &name, writer, work)
        }
        pid => {
            drop(writer);
            Ok(Forked {
                pid,
                report: Some(reader),
                status: None,
            })
        }
    }
}

/// The child's side of [`spawn`]: never returns.
fn child<F>(
    parent: libc::pid_t,
    name: &std::ffi::CStr,
    mut report: std::io::PipeWriter,
    work: F,
) -> !
where
    F: FnOnce() -> Result<(), String>,
{
    // SAFETY: prctl and getppid only read or set this process's attributes; `name`
    // outlives the call.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
        libc::prctl(libc::PR_SET_NAME, name.as_ptr());
        if libc::getppid() != parent {
            libc::_exit(ORPHANED);
        }
    }
    close_other_descriptors(report.as_raw_fd());
    // The child's resident memory at the start, and its peak reset to it (clear_refs 5),
    // so that the peak's growth is what the work added (its allocations).
    let rss0 = status_kib("VmRSS:");
    let _ = std::fs::write("/proc/self/clear_refs", "5");
    let t0 = Instant::now();
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(work));
    let elapsed = u64::try_from(t0.elapsed().as_nanos()).unwrap_or(u64::MAX);
    let growth = match (rss0, status_kib("VmHWM:")) {
        (Some(a), Some(b)) => b.saturating_sub(a) * 1024,
        _ => u64::MAX,
    };
    let (tag, message) = match outcome {
        Ok(Ok(())) => (OK, String::new()),
        Ok(Err(e)) => (FAILED, e),
        Err(panic) => (
            PANICKED,
            panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "(no message)".into()),
        ),
    };
    let mut bytes = vec![tag];
    bytes.extend_from_slice(&elapsed.to_le_bytes());
    bytes.extend_from_slice(&growth.to_le_bytes());
    let end = message.floor_char_boundary(MAX_MESSAGE);
    bytes.extend_from_slice(&message.as_bytes()[..end]);
    let code = if report.write_all(&bytes).is_ok() {
        0
    } else {
        1
    };
    // SAFETY: _exit ends the process without running the parent's destructors or
    // atexit handlers, which belong to the parent.
    unsafe { libc::_exit(code) }
}

impl Forked {
    /// The child's process id.
    pub fn pid(&self) -> i32 {
        self.pid
    }

    /// Whether the child is still running (it is reaped once it is not).
    pub fn is_running(&mut self) -> Result<bool, ForkedError> {
        if self.status.is_some() {
            return Ok(false);
        }
        Ok(!self.reap(libc::WNOHANG)?)
    }

    /// Waits for the child to end; what its work cost, or why it failed.
    pub fn wait(mut self) -> Result<Done, ForkedError> {
        while self.status.is_none() && !self.reap(0)? {}
        let status = self.status.expect("reaped");
        let mut report = Vec::new();
        if let Some(mut r) = self.report.take() {
            r.read_to_end(&mut report)
                .map_err(|source| ForkedError::Wait {
                    pid: self.pid,
                    source,
                })?;
        }
        if report.len() < REPORT_HEAD {
            return Err(ForkedError::Died {
                pid: self.pid,
                how: describe(status),
            });
        }
        let word = |at: usize| u64::from_le_bytes(report[at..at + 8].try_into().unwrap());
        let done = Done {
            elapsed: Duration::from_nanos(word(1)),
            peak_growth: Some(word(9)).filter(|&b| b != u64::MAX),
        };
        let message = String::from_utf8_lossy(&report[REPORT_HEAD..]).into_owned();
        match report[0] {
            OK => Ok(done),
            FAILED => Err(ForkedError::Failed(message)),
            _ => Err(ForkedError::Panicked(message)),
        }
    }

    /// `waitpid` with `flags`: whether the child has ended (its status kept).
    fn reap(&mut self, flags: libc::c_int) -> Result<bool, ForkedError> {
        let mut status = 0;
        loop {
            // SAFETY: `status` is a valid place for waitpid to write; `pid` is our child,
            // not yet reaped.
            let r = unsafe { libc::waitpid(self.pid, &mut status, flags) };
            if r == self.pid {
                self.status = Some(status);
                return Ok(true);
            }
            if r == 0 {
                return Ok(false);
            }
            let e = std::io::Error::last_os_error();
            if e.kind() != std::io::ErrorKind::Interrupted {
                return Err(ForkedError::Wait {
                    pid: self.pid,
                    source: e,
                });
            }
        }
    }
}

/// Closes every inherited descriptor above stderr but `keep`: another thread's pipe caught
/// by the fork must not stay open for this child's lifetime (its reader would wait for
/// this child), nor any file of the node. (No lock is lost: the child holds no `fcntl`
/// lock, and a `flock` or open-file lock stays with the node's own descriptor.)
fn close_other_descriptors(keep: RawFd) {
    let close_range = |first: RawFd, last: RawFd| {
        if first > last {
            return;
        }
        // SAFETY: close_range only closes this process's descriptors, none of which any
        // code in this child uses afterwards but `keep`.
        let r = unsafe { libc::syscall(libc::SYS_close_range, first as u32, last as u32, 0u32) };
        if r != 0 {
            for fd in first..=last.min(4095) {
                // SAFETY: as above; closing a descriptor that is not open is harmless.
                unsafe { libc::close(fd) };
            }
        }
    };
    close_range(3, keep - 1);
    close_range(keep + 1, RawFd::MAX);
}

/// A field of `/proc/self/status` in KiB (`VmRSS:`, `VmHWM:`).
fn status_kib(field: &str) -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with(field))?;
    line[field.len()..]
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()
}

/// A wait status in words.
fn describe(status: libc::c_int) -> String {
    if libc::WIFSIGNALED(status) {
        format!("killed by signal {}", libc::WTERMSIG(status))
    } else if libc::WIFEXITED(status) {
        match libc::WEXITSTATUS(status) {
            ORPHANED => "its parent was gone before it started".into(),
            code => format!("exit status {code}"),
        }
    } else {
        format!("wait status {status}")
    }
}

impl Drop for Forked {
    /// Waits for a child not yet reaped, so that none is left a zombie.
    fn drop(&mut self) {
        if self.status.is_none() {
            while let Ok(false) = self.reap(0) {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_child_sees_memory_as_it_was_at_the_fork() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out");
        let mut data = vec![1u8, 2, 3];
        let child = spawn("test-child", || {
            std::thread::sleep(Duration::from_millis(50));
            std::fs::write(&path, &data).map_err(|e| e.to_string())
        })
        .unwrap();
        // The parent changes its memory while the child works: the child does not see it.
        data[0] = 9;
        child.wait().unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), [1, 2, 3]);
        assert_eq!(data, [9, 2, 3]);
    }

    #[test]
    fn what_the_work_allocates_is_its_peak_growth() {
        let done = spawn("test-child", || {
            let big = vec![7u8; 64 << 20];
            std::hint::black_box(&big);
            Ok(())
        })
        .unwrap()
        .wait()
        .unwrap();
        let growth = done.peak_growth.expect("/proc/self/status says");
        assert!(
            (60 << 20..100 << 20).contains(&growth),
            "64 MiB touched, peak growth {growth} B"
        );
        let idle = spawn("test-child", || Ok(())).unwrap().wait().unwrap();
        assert!(idle.peak_growth.unwrap() < 8 << 20, "{idle:?}");
    }

    #[test]
    fn errors_and_panics_of_the_work_are_reported() {
        let e = spawn("test-child", || Err("disk full".to_string()))
            .unwrap()
            .wait();
        assert!(
            matches!(e, Err(ForkedError::Failed(ref m)) if m == "disk full"),
            "{e:?}"
        );
        let e = spawn("test-child", || panic!("index 7 out of range"))
            .unwrap()
            .wait();
        assert!(
            matches!(e, Err(ForkedError::Panicked(ref m)) if m == "index 7 out of range"),
            "{e:?}"
        );
    }

    /// A child that sleeps 30 s (the test kills it).
    fn sleeping_child(name: &str) -> Forked {
        spawn(name, || {
            std::thread::sleep(Duration::from_secs(30));
            Ok(())
        })
        .unwrap()
    }

    #[test]
    fn a_killed_child_is_reported_as_died() {
        let mut child = sleeping_child("test-child");
        assert!(child.is_running().unwrap());
        // SAFETY: kill has no memory preconditions; the pid is our child, not reaped.
        assert_eq!(unsafe { libc::kill(child.pid(), libc::SIGKILL) }, 0);
        let e = child.wait();
        assert!(
            matches!(e, Err(ForkedError::Died { ref how, .. }) if how == "killed by signal 9"),
            "{e:?}"
        );
    }

    #[test]
    fn the_child_has_its_name() {
        let mut child = sleeping_child("aifnav-test-nm");
        let comm = std::path::PathBuf::from(format!("/proc/{}/comm", child.pid()));
        let t0 = Instant::now();
        // The child names itself just after the fork.
        while std::fs::read_to_string(&comm).unwrap().trim() != "aifnav-test-nm" {
            assert!(t0.elapsed() < Duration::from_secs(30), "never named");
            std::thread::sleep(Duration::from_millis(1));
        }
        assert!(child.is_running().unwrap());
        // SAFETY: kill has no memory preconditions; the pid is our child, not reaped.
        unsafe { libc::kill(child.pid(), libc::SIGKILL) };
        assert!(child.wait().is_err());
    }

    /// A node killed while its child writes leaves no writer behind: the child of a
    /// process that ends is killed with it.
    #[test]
    fn a_child_dies_with_its_parent() {
        let dir = tempfile::tempdir().unwrap();
        let pid_file = dir.path().join("grandchild");
        // A parent (itself a child of the test) that starts a long child and ends.
        spawn("test-parent", || {
            let child = spawn("test-orphan", || {
                std::thread::sleep(Duration::from_secs(60));
                Ok(())
            })
            .map_err(|e| e.to_string())?;
            std::fs::write(&pid_file, child.pid().to_string()).map_err(|e| e.to_string())?;
            // Once the child has named itself it is past its start (its check that the
            // parent still lives): only dying with the parent can end it now.
            let comm = format!("/proc/{}/comm", child.pid());
            while std::fs::read_to_string(&comm)
                .map_err(|e| e.to_string())?
                .trim()
                != "test-orphan"
            {
                std::thread::sleep(Duration::from_millis(1));
            }
            // Not waited for: the parent ends while its child still runs.
            std::mem::forget(child);
            Ok(())
        })
        .unwrap()
        .wait()
        .unwrap();
        let pid: i32 = std::fs::read_to_string(&pid_file).unwrap().parse().unwrap();
        let stat = format!("/proc/{pid}/stat");
        let alive = || {
            std::fs::read_to_string(&stat).is_ok_and(|s| {
                s.rfind(')')
                    .is_some_and(|i| !s[i + 1..].trim_start().starts_with('Z'))
            })
        };
        let t0 = Instant::now();
        while alive() {
            assert!(
                t0.elapsed() < Duration::from_secs(20),
                "the child {pid} outlived its parent"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    #[test]
    fn is_running_turns_false_once_the_child_is_done() {
        let mut child = spawn("test-child", || Ok(())).unwrap();
        let t0 = Instant::now();
        while child.is_running().unwrap() {
            assert!(
                t0.elapsed() < Duration::from_secs(30),
                "the child never ended"
            );
            std::thread::sleep(Duration::from_millis(1));
        }
        assert!(!child.is_running().unwrap());
        child.wait().unwrap();
    }
}
