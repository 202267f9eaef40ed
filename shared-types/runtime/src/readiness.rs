//! Readiness and the watchdog for a service manager (systemd `Type=notify`).
//!
//! A node says `READY=1` once its ports are open, feeds `WATCHDOG=1` from its loop (at
//! most every half watchdog period, so a loop that stops turning is noticed within one
//! period), and says `STOPPING=1` on its way out. Without `NOTIFY_SOCKET` (a run that no
//! service manager started) every call does nothing.

use std::time::{Duration, Instant};

use sd_notify::NotifyState;

/// The node's line to the service manager.
#[derive(Debug)]
pub struct ServiceManager {
    enabled: bool,
    /// The watchdog period systemd asked for (`WATCHDOG_USEC`), if any.
    watchdog: Option<Duration>,
    last_feed: Option<Instant>,
    node: &'static str,
}

impl ServiceManager {
    /// Reads `NOTIFY_SOCKET` and `WATCHDOG_USEC` / `WATCHDOG_PID` from the environment.
    pub fn from_env(node: &'static str) -> Self {
        let enabled = std::env::var_os("NOTIFY_SOCKET").is_some();
        let watchdog = if enabled {
            sd_notify::watchdog_enabled().filter(|d| !d.is_zero())
        } else {
            None
        };
        Self {
            enabled,
            watchdog,
            last_feed: None,
            node,
        }
    }

    /// Is a service manager listening?
    pub fn enabled(&self) -> bool {
        self.enabled
    }

    /// How often the loop must wake at the latest to feed the watchdog in time (half the
    /// period), if a watchdog is on: attach it to the loop as an interval.
    pub fn feed_interval(&self) -> Option<Duration> {
        self.watchdog.map(|w| w / 2)
    }

    fn send(&self, states: &[NotifyState<'_>]) {
        if self.enabled
            && let Err(e) = sd_notify::notify(states)
        {
            tracing::warn!(node = self.node, "cannot notify the service manager: {e}");
        }
    }

    /// `READY=1` with a status line.
    pub fn ready(&mut self, status: &str) {
        self.send(&[NotifyState::Ready, NotifyState::Status(status)]);
        self.last_feed = Some(Instant::now());
    }

    /// A status line (`systemctl status` shows it).
    pub fn status(&self, status: &str) {
        self.send(&[NotifyState::Status(status)]);
    }

    /// `WATCHDOG=1`, at most every half period: call it on every turn of the loop.
    pub fn feed(&mut self) {
        let Some(interval) = self.feed_interval() else {
            return;
        };
        let now = Instant::now();
        if self
            .last_feed
            .is_none_or(|t| now.duration_since(t) >= interval)
        {
            self.send(&[NotifyState::Watchdog]);
            self.last_feed = Some(now);
        }
    }

    /// `STOPPING=1`.
    pub fn stopping(&self) {
        self.send(&[NotifyState::Stopping]);
    }
}

/// The node run loop ([`aifnav_transport::run_loop`]) reports to systemd through this.
impl aifnav_transport::Supervision for ServiceManager {
    fn feed_interval(&self) -> Option<Duration> {
        ServiceManager::feed_interval(self)
    }
    fn ready(&mut self, status: &str) {
        ServiceManager::ready(self, status);
    }
    fn feed(&mut self) {
        ServiceManager::feed(self);
    }
    fn stopping(&mut self) {
        ServiceManager::stopping(self);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_a_notify_socket_nothing_is_sent_and_no_watchdog_is_on() {
        // The test harness is not started by systemd.
        if std::env::var_os("NOTIFY_SOCKET").is_some() {
            return;
        }
        let mut m = ServiceManager::from_env("test");
        assert!(!m.enabled());
        assert_eq!(m.feed_interval(), None);
        m.ready("up");
        m.feed();
        m.stopping();
    }
}
