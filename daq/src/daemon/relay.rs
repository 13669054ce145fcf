//! The hand-off from the loop to iceoryx2.
//!
//! iceoryx2 0.10 allocates a small reference-counted block for every
//! sample it loans (`ChunkMutSharedState::new`), so publishing from the
//! loop's thread would put the heap allocator (and its locks) into every
//! tick. Instead the loop pushes each message into a fixed-capacity,
//! lock-free queue and wakes the publisher thread, which loans, writes and
//! sends. The loop never allocates and never locks. In timer and device
//! pacing it never waits either: when the queue is full the message is
//! dropped and counted, and the sequence number shows the gap. In lockstep
//! nothing is late, so nothing may be dropped: the loop waits for room in
//! the queue ([`Relay::send_waiting`]) and the publisher waits for every
//! subscriber's room ([`ipc::Delivery::Wait`]).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::{self, JoinHandle, Thread};
use std::time::{Duration, Instant};

use crossbeam::queue::ArrayQueue;

use daq_ipc::{self as ipc, ConfigText, Event, Health, IpcConfig, Services, TickState};

/// Messages in flight: four seconds of ticks at 1 kHz.
pub const RELAY_CAPACITY: usize = 4096;

/// How long [`Publisher::finish`] waits for a publisher thread that
/// publishes nothing: in lockstep it may be held by a subscriber that
/// stopped reading.
pub const FINISH_LIMIT: Duration = Duration::from_secs(2);

/// A message for the bus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outgoing {
    /// A tick's state.
    State(TickState),
    /// Health figures.
    Health(Health),
    /// An event.
    Event(Event),
}

/// The loop's end of the hand-off.
#[derive(Debug, Clone)]
pub struct Relay {
    queue: Arc<ArrayQueue<Outgoing>>,
    publisher: Thread,
}

impl Relay {
    /// Queues `message` and wakes the publisher. Returns false (and drops
    /// the message) when the queue is full. Never blocks, never allocates.
    #[inline]
    pub fn send(&self, message: Outgoing) -> bool {
        let queued = self.queue.push(message).is_ok();
        self.publisher.unpark();
        queued
    }

    /// Queues `message`, waiting for room (lockstep) until `stop` is set.
    /// Stopping, it makes room by dropping the oldest message queued: the
    /// last ones (the output-off tick, the stop event that tells a
    /// recorder how many ticks it lacks at the end) must reach the bus
    /// once the publisher gives up on a subscriber that does not read.
    /// Returns false when a message was lost (this one or the one it
    /// displaced). Never allocates.
    pub fn send_waiting(&self, mut message: Outgoing, stop: &AtomicBool) -> bool {
        loop {
            match self.queue.push(message) {
                Ok(()) => {
                    self.publisher.unpark();
                    return true;
                }
                Err(back) => {
                    message = back;
                    self.publisher.unpark();
                    if stop.load(Ordering::Relaxed) {
                        let displaced = self.queue.force_push(message);
                        self.publisher.unpark();
                        return displaced.is_none();
                    }
                    thread::yield_now();
                }
            }
        }
    }
}

/// What the publisher thread did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PublisherReport {
    /// Messages published.
    pub published: u64,
    /// Messages not published: iceoryx2 refused them (no free sample),
    /// or, in lockstep, they were still queued behind a subscriber that
    /// stopped reading when the daemon stopped.
    pub failed: u64,
}

/// The publisher thread and its controls.
#[derive(Debug)]
pub struct Publisher {
    handle: JoinHandle<PublisherReport>,
    done: Arc<AtomicBool>,
    /// The loop's queue (what is left in it when the thread is given up
    /// on was not published).
    queue: Arc<ArrayQueue<Outgoing>>,
    /// Messages published so far (finish waits while it grows).
    progress: Arc<AtomicU64>,
    /// Set when finish stops waiting: nothing is retried any more.
    give_up: Arc<AtomicBool>,
    announcements: std::sync::mpsc::Sender<Box<ConfigText>>,
}

impl Publisher {
    /// Publishes a new configuration on `<prefix>config` (a calibration
    /// was loaded). Not for the loop's thread: it allocates.
    pub fn announce(&self, text: Box<ConfigText>) {
        let _ = self.announcements.send(text);
        self.handle.thread().unpark();
    }

    /// Publishes what is still queued, then ends the thread.
    /// Waits while the thread makes progress. One that has published
    /// nothing for [`FINISH_LIMIT`] (held, in lockstep, by a subscriber
    /// that does not read) is told to give up: from then a tick that finds
    /// a full buffer is dropped for that subscriber and counted, so the
    /// rest (the stop event, which tells a recorder how many ticks came
    /// after it) is still published. Should the thread still not end
    /// within another [`FINISH_LIMIT`], it is left to end with the process
    /// and what it did not take from the queue is counted as lost.
    pub fn finish(self) -> PublisherReport {
        self.done.store(true, Ordering::Relaxed);
        self.handle.thread().unpark();
        let mut seen = self.progress.load(Ordering::Relaxed);
        let mut since = Instant::now();
        while !self.handle.is_finished() {
            let now = self.progress.load(Ordering::Relaxed);
            if now != seen {
                (seen, since) = (now, Instant::now());
            } else if since.elapsed() > FINISH_LIMIT {
                if self.give_up.swap(true, Ordering::Relaxed) {
                    return PublisherReport {
                        published: seen,
                        failed: self.queue.len() as u64,
                    };
                }
                since = Instant::now();
                self.handle.thread().unpark();
            }
            thread::sleep(Duration::from_millis(2));
        }
        self.handle.join().unwrap_or_default()
    }
}

/// What became of one message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Published {
    /// Handed to this many subscribers.
    To(usize),
    /// No sample to loan, or iceoryx2 refused to send it.
    Refused,
}

fn publish(services: &Services, message: &Outgoing) -> Published {
    fn send<T: Copy + core::fmt::Debug + iceoryx2::prelude::ZeroCopySend>(
        publisher: &iceoryx2::port::publisher::Publisher<iceoryx2::prelude::ipc::Service, T, ()>,
        value: T,
    ) -> Published {
        match publisher.loan_uninit() {
            Ok(sample) => match sample.write_payload(value).send() {
                Ok(n) => Published::To(n),
                Err(_) => Published::Refused,
            },
            Err(_) => Published::Refused,
        }
    }
    match *message {
        Outgoing::State(s) => send(&services.state, s),
        Outgoing::Health(h) => send(&services.health, h),
        Outgoing::Event(e) => send(&services.events, e),
    }
}

/// Whether a lossless publisher must send `message` again: it was refused,
/// or it is a tick that reached no subscriber while there are some. A
/// subscriber is counted from when it opens its port, but iceoryx2 hands
/// it samples only once it has attached (at its first `receive`); until
/// then a full buffer drops them, as for a dead receiver. Sending again
/// what reached no one cannot duplicate a tick.
fn send_again(services: &Services, message: &Outgoing, outcome: Published) -> bool {
    match outcome {
        Published::Refused => true,
        Published::To(0) => {
            matches!(message, Outgoing::State(_)) && services.state_subscribers() > 0
        }
        Published::To(_) => false,
    }
}

/// Starts the publisher thread: it creates the services (a second daemon on
/// the same prefix is refused here), optionally waits for `wait_for`
/// subscribers on the state service (up to 30 s), and returns the loop's
/// end of the queue once it is ready.
pub fn start(
    config: &IpcConfig,
    wait_for: usize,
    announce: Option<Box<ConfigText>>,
    lossless: bool,
) -> Result<(Relay, Publisher), String> {
    let queue = Arc::new(ArrayQueue::new(RELAY_CAPACITY));
    let done = Arc::new(AtomicBool::new(false));
    let progress = Arc::new(AtomicU64::new(0));
    let give_up = Arc::new(AtomicBool::new(false));
    let delivery = if lossless {
        ipc::Delivery::Wait(Arc::clone(&give_up))
    } else {
        ipc::Delivery::Discard
    };
    let (thread_progress, thread_give_up) = (Arc::clone(&progress), Arc::clone(&give_up));
    let (ready_tx, ready_rx) = std::sync::mpsc::sync_channel::<Result<(), String>>(1);
    let (announce_tx, announce_rx) = std::sync::mpsc::channel::<Box<ConfigText>>();
    let config = config.clone();
    let (q, d) = (Arc::clone(&queue), Arc::clone(&done));
    let handle = thread::Builder::new()
        .name("daqd-publish".into())
        .spawn(move || {
            let (progress, give_up) = (thread_progress, thread_give_up);
            let services = match ipc::node(&config, "daqd_publisher")
                .and_then(|node| ipc::Services::create(&node, &config, delivery).map(|s| (node, s)))
            {
                Ok(ns) => ns,
                Err(e) => {
                    let _ = ready_tx.send(Err(e.to_string()));
                    return PublisherReport::default();
                }
            };
            let (_node, services) = services;
            if let Some(text) = announce
                && let Ok(sample) = services.config.loan_uninit()
            {
                let _ = sample.write_payload(*text).send();
            }
            let deadline = Instant::now() + Duration::from_secs(30);
            // A stop signal ends the wait: the loop then starts, takes it
            // and stops in its first tick, the output off.
            while services.state_subscribers() < wait_for && !super::signals::stop_pending() {
                if Instant::now() > deadline {
                    let _ = ready_tx.send(Err(format!(
                        "no {wait_for} subscriber(s) on the state service within 30 s"
                    )));
                    return PublisherReport::default();
                }
                thread::sleep(Duration::from_millis(2));
            }
            let _ = ready_tx.send(Ok(()));
            let mut report = PublisherReport::default();
            let mut last_connect = Instant::now();
            loop {
                let finishing = d.load(Ordering::Relaxed);
                while let Some(message) = q.pop() {
                    // Waiting for the subscribers (lockstep), a message
                    // that finds no free sample, or a tick that reached no
                    // subscriber yet attached, is tried again, not dropped:
                    // the samples come back as they read.
                    let sent = loop {
                        let outcome = publish(&services, &message);
                        if !lossless || !send_again(&services, &message, outcome) {
                            break outcome != Published::Refused;
                        }
                        if give_up.load(Ordering::Relaxed) {
                            break false;
                        }
                        thread::sleep(Duration::from_micros(50));
                    };
                    if sent {
                        report.published += 1;
                        progress.fetch_add(1, Ordering::Relaxed);
                    } else {
                        report.failed += 1;
                    }
                }
                while let Ok(text) = announce_rx.try_recv() {
                    if let Ok(sample) = services.config.loan_uninit() {
                        let _ = sample.write_payload(*text).send();
                    }
                }
                // A subscriber that joined since gets its history (the
                // configuration is sent once; health once a second): ten
                // times a second is soon enough, not at every tick's wake.
                if last_connect.elapsed() >= Duration::from_millis(100) || finishing {
                    last_connect = Instant::now();
                    services.update_connections();
                }
                if finishing {
                    return report;
                }
                thread::park_timeout(Duration::from_millis(20));
            }
        })
        .map_err(|e| format!("cannot start the publisher thread: {e}"))?;
    match ready_rx.recv() {
        Ok(Ok(())) => Ok((
            Relay {
                queue: Arc::clone(&queue),
                publisher: handle.thread().clone(),
            },
            Publisher {
                handle,
                done,
                queue,
                progress,
                give_up,
                announcements: announce_tx,
            },
        )),
        Ok(Err(e)) => {
            let _ = handle.join();
            Err(e)
        }
        Err(_) => Err("the publisher thread ended during set-up".into()),
    }
}
