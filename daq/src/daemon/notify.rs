//! systemd's notify protocol, spoken only when systemd asked for it
//! (`NOTIFY_SOCKET` set; the watchdog when `WATCHDOG_USEC` is set): ready
//! once the loop ticks, a status line, watchdog pings while the loop's
//! heartbeat is fresh, stopping at the end.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use sd_notify::NotifyState;

use super::task::Shared;

/// The loop counts as alive while its last tick is at most this old.
pub const HEARTBEAT_LIMIT: Duration = Duration::from_millis(50);

/// What the housekeeping thread tells systemd.
#[derive(Debug)]
pub struct Notifier {
    watchdog: Option<Duration>,
    last_ping: Option<Instant>,
    ready: bool,
}

impl Notifier {
    /// Reads what systemd asked for from the environment.
    pub fn from_env() -> Self {
        Self {
            watchdog: sd_notify::watchdog_enabled(),
            last_ping: None,
            ready: false,
        }
    }

    /// Whether the loop ticked recently enough to count as alive.
    pub fn loop_alive(shared: &Shared) -> bool {
        let beat = shared.heartbeat_ns.load(Ordering::Relaxed);
        shared.running.load(Ordering::Relaxed)
            && rt_loop::monotonic_ns().saturating_sub(beat) <= HEARTBEAT_LIMIT.as_nanos() as u64
    }

    /// Called every few ms: READY once the loop runs, WATCHDOG at half the
    /// watchdog interval while it is alive (a stuck loop gets none, so
    /// systemd restarts the daemon).
    pub fn poll(&mut self, shared: &Shared) {
        if !self.ready && shared.running.load(Ordering::Relaxed) {
            self.ready = true;
            let _ = sd_notify::notify(&[NotifyState::Ready]);
        }
        let Some(interval) = self.watchdog else {
            return;
        };
        let due = self.last_ping.is_none_or(|t| t.elapsed() >= interval / 2);
        if self.ready && due && Self::loop_alive(shared) {
            self.last_ping = Some(Instant::now());
            let _ = sd_notify::notify(&[NotifyState::Watchdog]);
        }
    }

    /// A status line for `systemctl status`.
    pub fn status(&self, text: &str) {
        let _ = sd_notify::notify(&[NotifyState::Status(text)]);
    }

    /// The daemon is on its way out.
    pub fn stopping(&self) {
        let _ = sd_notify::notify(&[NotifyState::Stopping]);
    }
}
