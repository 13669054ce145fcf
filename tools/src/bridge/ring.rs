//! The ring between the bridge's iceoryx2 subscriber and its Foxglove
//! server: bounded, and when full it drops its oldest message rather than
//! make the subscriber wait, counting what it dropped.

use std::collections::VecDeque;
use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::Duration;

/// A bounded multi-producer queue that overwrites its oldest entry.
#[derive(Debug)]
pub struct Ring<T> {
    inner: Mutex<Inner<T>>,
    ready: Condvar,
    capacity: usize,
}

#[derive(Debug)]
struct Inner<T> {
    items: VecDeque<T>,
    dropped: u64,
    closed: bool,
}

impl<T> Ring<T> {
    /// A ring of `capacity` entries (at least one).
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            inner: Mutex::new(Inner {
                items: VecDeque::with_capacity(capacity),
                dropped: 0,
                closed: false,
            }),
            ready: Condvar::new(),
            capacity,
        }
    }

    fn lock(&self) -> MutexGuard<'_, Inner<T>> {
        // A panicked holder left whole entries behind: go on with them.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Adds `item`; a full ring first drops its oldest entry. Never waits
    /// for the reader.
    pub fn push(&self, item: T) {
        let mut inner = self.lock();
        if inner.items.len() == self.capacity {
            inner.items.pop_front();
            inner.dropped += 1;
        }
        inner.items.push_back(item);
        drop(inner);
        self.ready.notify_one();
    }

    /// Moves every entry into `out`, waiting up to `wait` for the first;
    /// `false` once the ring is closed and empty.
    pub fn drain_into(&self, out: &mut Vec<T>, wait: Duration) -> bool {
        let mut inner = self.lock();
        if inner.items.is_empty() && !inner.closed {
            inner = self
                .ready
                .wait_timeout(inner, wait)
                .map_or_else(|e| e.into_inner().0, |(guard, _)| guard);
        }
        out.extend(inner.items.drain(..));
        !(inner.closed && out.is_empty())
    }

    /// Entries dropped because the reader fell a whole ring behind.
    pub fn dropped(&self) -> u64 {
        self.lock().dropped
    }

    /// No more pushes: the reader drains what is left, then stops.
    pub fn close(&self) {
        self.lock().closed = true;
        self.ready.notify_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_ring_drops_its_oldest_and_counts_them() {
        let ring = Ring::new(3);
        for i in 0..5 {
            ring.push(i);
        }
        let mut out = Vec::new();
        assert!(ring.drain_into(&mut out, Duration::ZERO));
        assert_eq!(out, [2, 3, 4]);
        assert_eq!(ring.dropped(), 2);
    }

    #[test]
    fn a_closed_ring_gives_what_is_left_then_says_it_is_done() {
        let ring = Ring::new(4);
        ring.push(7);
        ring.close();
        let mut out = Vec::new();
        assert!(ring.drain_into(&mut out, Duration::from_secs(1)));
        assert_eq!(out, [7]);
        out.clear();
        assert!(!ring.drain_into(&mut out, Duration::from_secs(1)));
    }

    #[test]
    fn a_reader_wakes_when_a_writer_pushes() {
        let ring = std::sync::Arc::new(Ring::new(4));
        let writer = std::sync::Arc::clone(&ring);
        let handle = std::thread::spawn(move || writer.push(1));
        let mut out = Vec::new();
        while out.is_empty() {
            ring.drain_into(&mut out, Duration::from_secs(5));
        }
        handle.join().unwrap();
        assert_eq!(out, [1]);
    }
}
