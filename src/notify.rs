//! systemd's service notifications (`Type=notify`, `WatchdogSec=`): READY
//! once the link is open, WATCHDOG pings from the daemon's own loop (so a
//! loop that hangs stops pinging and systemd restarts the service), and
//! STOPPING on the way out. Without `NOTIFY_SOCKET` (not started by
//! systemd, or another `Type=`) every call does nothing.

use std::time::{Duration, Instant};

use sd_notify::NotifyState;

/// The daemon's side of the protocol.
#[derive(Debug)]
pub struct Notifier {
    /// systemd's watchdog interval (`WATCHDOG_USEC`), if it asks for pings.
    watchdog: Option<Duration>,
    ready: bool,
    last_ping: Option<Instant>,
}

impl Notifier {
    /// What the environment systemd gave us asks for.
    pub fn from_env() -> Notifier {
        let mut usec = 0;
        let watchdog = sd_notify::watchdog_enabled(false, &mut usec).then(|| Duration::from_micros(usec));
        if let Some(w) = watchdog {
            tracing::info!("systemd watchdog every {:.1} s", w.as_secs_f64());
        }
        Notifier {
            watchdog,
            ready: false,
            last_ping: None,
        }
    }

    /// The watchdog interval systemd asked for.
    pub fn watchdog(&self) -> Option<Duration> {
        self.watchdog
    }

    /// The link is open: start-up is over (said once).
    pub fn ready(&mut self, status: &str) {
        if !self.ready {
            self.ready = true;
            send(&[NotifyState::Ready, NotifyState::Status(status)]);
        }
    }

    /// The loop went round: ping, at most four times per watchdog interval.
    pub fn alive(&mut self, now: Instant) {
        let Some(w) = self.watchdog else { return };
        if self.last_ping.is_some_and(|t| now.duration_since(t) < w / 4) {
            return;
        }
        self.last_ping = Some(now);
        send(&[NotifyState::Watchdog]);
    }

    /// A line for `systemctl status`.
    pub fn status(&self, text: &str) {
        send(&[NotifyState::Status(text)]);
    }

    /// Shutting down.
    pub fn stopping(&self) {
        send(&[NotifyState::Stopping]);
    }
}

fn send(states: &[NotifyState]) {
    if let Err(e) = sd_notify::notify(false, states) {
        tracing::debug!("sd_notify: {e}");
    }
}

/// Test hook, in debug builds only: with `WINDHOVER_DEBUG_STALL_AFTER_S`
/// set, the daemon's loop blocks for good once that many seconds have
/// passed, as a loop stuck in a system call would, so that a test can see
/// the watchdog pings stop.
#[cfg(debug_assertions)]
pub fn stall_for_test(since_start: Duration) {
    let after = std::env::var("WINDHOVER_DEBUG_STALL_AFTER_S")
        .ok()
        .and_then(|v| v.parse::<f64>().ok());
    if after.is_some_and(|a| since_start.as_secs_f64() >= a) {
        tracing::warn!("WINDHOVER_DEBUG_STALL_AFTER_S: the loop stalls now");
        loop {
            std::thread::sleep(Duration::from_secs(3600));
        }
    }
}

/// Release builds have no stall hook.
#[cfg(not(debug_assertions))]
pub fn stall_for_test(_since_start: Duration) {}
