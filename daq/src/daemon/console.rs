//! The daemon's console: status lines and messages go to standard error
//! through a thread of their own, so that a terminal that stops reading
//! (Ctrl-S, a full pipe, a paused `less`) never holds the thread that
//! answers commands. A line that finds the queue full is dropped and
//! counted; the count is printed when the terminal takes lines again.

use std::io::Write;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Lines that may wait for the terminal before new ones are dropped.
const QUEUE: usize = 64;

/// A non-blocking writer of lines to standard error.
pub struct Console {
    tx: SyncSender<String>,
    dropped: Arc<AtomicU64>,
    thread: JoinHandle<()>,
}

impl Console {
    /// Starts the writer thread.
    pub fn stderr() -> Result<Self, String> {
        let (tx, rx) = sync_channel(QUEUE);
        let dropped = Arc::new(AtomicU64::new(0));
        let thread_dropped = Arc::clone(&dropped);
        let thread = std::thread::Builder::new()
            .name("daqd-console".into())
            .spawn(move || {
                // The stop signals are for the loop's thread.
                let _blocked = super::signals::block_in_this_thread();
                write_lines(&rx, &thread_dropped);
            })
            .map_err(|e| format!("cannot start the console thread: {e}"))?;
        Ok(Self {
            tx,
            dropped,
            thread,
        })
    }

    /// Queues `line`; never waits (a full queue drops it and counts it).
    pub fn line(&self, line: &str) {
        match self.tx.try_send(line.to_owned()) {
            Ok(()) => {}
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Waits up to `limit` for every queued line to be written. Returns
    /// whether they were; if not, the terminal is not reading, and the
    /// caller exits anyway (the writer thread ends with the process).
    pub fn finish(self, limit: Duration) -> bool {
        drop(self.tx);
        let deadline = Instant::now() + limit;
        while !self.thread.is_finished() {
            if Instant::now() > deadline {
                return false;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        true
    }
}

fn write_lines(rx: &Receiver<String>, dropped: &AtomicU64) {
    let mut reported = 0;
    for line in rx {
        let mut err = std::io::stderr().lock();
        let now = dropped.load(Ordering::Relaxed);
        if now > reported {
            let _ = writeln!(
                err,
                "daqd: {} console lines dropped: the terminal did not take them",
                now - reported
            );
            reported = now;
        }
        let _ = writeln!(err, "{line}");
    }
}
