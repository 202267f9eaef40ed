//! The one run loop of every node process: block in a [`WaitSet`] until something
//! arrives, hand the wake-up to the node, and tell the service manager how it goes.
//!
//! The loop returns when the process is asked to terminate (SIGINT/SIGTERM), when the
//! node's handler asks to stop, or with the handler's first error. A signal that is not
//! a termination request (SIGSTOP/SIGCONT, a debugger attaching) also interrupts the
//! wait: the loop goes on waiting.

use std::time::Duration;

use iceoryx2::prelude::*;
use iceoryx2::waitset::{WaitSetAttachmentId, WaitSetGuard, WaitSetRunResult};

use crate::{IpcError, Service};

/// What the loop tells whoever supervises the process (systemd's readiness protocol and
/// watchdog, see `aifnav_runtime::readiness`). `()` tells nobody.
pub trait Supervision {
    /// How often the loop must wake at the latest to feed the watchdog in time.
    fn feed_interval(&self) -> Option<Duration> {
        None
    }
    /// The ports are open: the node is ready, with a status line.
    fn ready(&mut self, _status: &str) {}
    /// The loop turned (called on every wake-up).
    fn feed(&mut self) {}
    /// The loop is ending.
    fn stopping(&mut self) {}
}

impl Supervision for () {}

/// Why the handler runs: one attachment's event (or the watchdog interval).
#[derive(Debug, Clone, Copy)]
pub struct Wake<'a>(&'a WaitSetAttachmentId<Service>);

impl Wake<'_> {
    /// Whether `guard`'s attachment fired.
    pub fn from(&self, guard: &WaitSetGuard<Service>) -> bool {
        self.0.has_event_from(guard)
    }
}

/// What the handler wants after a wake-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    Stop,
}

/// How [`run_loop`] ended (without an error).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopExit {
    /// SIGINT or SIGTERM.
    TerminationRequest,
    /// The handler returned [`Flow::Stop`].
    Stopped,
}

/// Says the node is ready (`status` is the readiness line), then runs `on_wake` on every
/// wake-up of `ws` (the attachment that fired, or the watchdog interval) until
/// termination, [`Flow::Stop`] or the handler's first error. Attach the node's
/// listeners (and intervals) before the call, and handle what arrived before them first
/// if it matters. The handler must not attach or detach anything on `ws`: iceoryx2 runs it
/// while it walks its deadlines, and dropping an interval's guard then panics.
pub fn run_loop<E, F>(
    ws: &WaitSet<Service>,
    supervision: &mut impl Supervision,
    status: &str,
    mut on_wake: F,
) -> Result<LoopExit, E>
where
    E: From<IpcError>,
    F: FnMut(Wake<'_>) -> Result<Flow, E>,
{
    let _watchdog = supervision
        .feed_interval()
        .map(|i| ws.attach_interval(i))
        .transpose()
        .map_err(|e| IpcError::WaitSet(e.into()))?;
    supervision.ready(status);
    let outcome: Result<Flow, E> = loop {
        let mut inner: Result<Flow, E> = Ok(Flow::Continue);
        let r = ws.wait_and_process(|id| {
            supervision.feed();
            inner = on_wake(Wake(&id));
            match inner {
                Ok(Flow::Continue) => CallbackProgression::Continue,
                _ => CallbackProgression::Stop,
            }
        });
        match r {
            Err(e) => break Err(IpcError::WaitSet(e.into()).into()),
            Ok(WaitSetRunResult::Interrupt) if !termination_requested() => continue,
            Ok(WaitSetRunResult::Interrupt | WaitSetRunResult::TerminationRequest) => {
                break Ok(Flow::Continue);
            }
            Ok(WaitSetRunResult::StopRequest | WaitSetRunResult::AllEventsHandled) => {
                break inner;
            }
        }
    };
    supervision.stopping();
    match outcome? {
        Flow::Continue => Ok(LoopExit::TerminationRequest),
        Flow::Stop => Ok(LoopExit::Stopped),
    }
}

/// Whether SIGINT or SIGTERM has arrived (iceoryx2's handler, the one the loop obeys). A
/// node that does work of its own before [`run_loop`] (a first publication) checks it
/// first, so a signal during its start ends it before anyone sees it.
pub fn termination_requested() -> bool {
    iceoryx2_bb_posix::signal::SignalHandler::termination_requested()
}
