//! The stop signals reach the real-time loop itself: SIGINT, SIGTERM and
//! SIGHUP (a closed terminal or ssh session stops daqd cleanly, as Ctrl-C
//! does), and every other signal whose default action would end the
//! process without switching the output off and that a process may catch:
//! SIGQUIT, SIGUSR1, SIGUSR2, SIGALRM, SIGVTALRM, SIGXCPU (the kernel's
//! answer to an exceeded CPU or RLIMIT_RTTIME limit) and SIGXFSZ (a file
//! size limit). SIGKILL cannot be caught: with the serial board its
//! watchdog opens the bridge.
//!
//! The handler only stores `true` into the loop's stop flag (an atomic
//! store, async-signal-safe), and the signals are blocked in every thread
//! of the daemon but the loop's, so the kernel runs the handler on the
//! loop's thread, at its priority: a housekeeping thread stuck on a file or
//! a terminal, or starved by a loaded machine, cannot delay the stop. The
//! loop reads the flag at the start of every tick and switches the output
//! off first.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

const STOP_SIGNALS: [libc::c_int; 10] = [
    libc::SIGINT,
    libc::SIGTERM,
    libc::SIGHUP,
    libc::SIGQUIT,
    libc::SIGUSR1,
    libc::SIGUSR2,
    libc::SIGALRM,
    libc::SIGVTALRM,
    libc::SIGXCPU,
    libc::SIGXFSZ,
];

/// Makes every stop signal set `flag`.
pub fn stop_on_signals(flag: &Arc<AtomicBool>) -> Result<(), String> {
    for signal in STOP_SIGNALS {
        signal_hook::flag::register(signal, Arc::clone(flag))
            .map_err(|e| format!("cannot install the signal handler: {e}"))?;
    }
    Ok(())
}

fn stop_set() -> libc::sigset_t {
    // SAFETY: sigemptyset/sigaddset initialise and fill a local set.
    unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        for signal in STOP_SIGNALS {
            libc::sigaddset(&mut set, signal);
        }
        set
    }
}

fn mask(how: libc::c_int, set: &libc::sigset_t) -> libc::sigset_t {
    // SAFETY: pthread_sigmask on the calling thread with valid sets.
    unsafe {
        let mut old: libc::sigset_t = std::mem::zeroed();
        libc::pthread_sigmask(how, set, &mut old);
        old
    }
}

/// Whether a stop signal has come and waits, blocked (before the loop's
/// thread unblocks them): a wait of the daemon's start ends on it, so that
/// the loop starts, takes the signal and stops at once.
pub fn stop_pending() -> bool {
    // SAFETY: sigpending fills a local set (the calling thread's pending
    // signals and the process's); sigismember reads it.
    unsafe {
        let mut pending: libc::sigset_t = std::mem::zeroed();
        if libc::sigpending(&mut pending) != 0 {
            return false;
        }
        STOP_SIGNALS
            .iter()
            .any(|&signal| libc::sigismember(&pending, signal) == 1)
    }
}

/// The calling thread's mask before [`block_in_this_thread`].
pub struct Blocked(libc::sigset_t);

/// Blocks the stop signals in the calling thread, and so in every thread
/// it spawns from now on (a thread inherits its creator's mask).
pub fn block_in_this_thread() -> Blocked {
    Blocked(mask(libc::SIG_BLOCK, &stop_set()))
}

/// Unblocks the stop signals in the calling thread (the loop's).
pub fn unblock_in_this_thread() {
    mask(libc::SIG_UNBLOCK, &stop_set());
}

impl Drop for Blocked {
    /// Restores the mask (a signal that came meanwhile is delivered now;
    /// its handler only sets the flag).
    fn drop(&mut self) {
        mask(libc::SIG_SETMASK, &self.0);
    }
}
