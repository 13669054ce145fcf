//! Clients whose sockets do not drain are closed. The SDK (0.30.3) keeps
//! a bounded outbox per client (`--client-backlog` messages, dropping its
//! oldest when full), but a client that connects, subscribes and never
//! reads would hold that outbox, and the kernel's socket buffers behind
//! it, for as long as it stays connected; the SDK offers no call to close
//! a client. So the bridge looks at its server's connections itself, once
//! a second, through the kernel: a connection with bytes waiting in its
//! send queue whose peer has acknowledged none of them for
//! [`STALL_LIMIT`] is not reading, and is shut down (a reset: what it had
//! queued is discarded). The SDK then drops the client and its outbox as
//! for any departure. A client that reads, however slowly, acknowledges
//! bytes and is never closed (its outbox drops its oldest messages
//! instead).

use std::collections::HashMap;
use std::mem::{size_of, zeroed};
use std::time::{Duration, Instant};

use super::nodelay::{is_listening, local_port, own_fds};

/// How long a connection may hold unsent bytes with none acknowledged
/// before it is closed: longer than any pause of a reading client
/// (a tab in the background, a collection in the browser), far shorter
/// than a lab session.
pub const STALL_LIMIT: Duration = Duration::from_secs(10);

/// One connection as the kernel sees it at a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sample {
    /// Bytes the peer has acknowledged since the connection opened.
    pub acked: u64,
    /// Bytes in the send queue, not yet acknowledged.
    pub unsent: u64,
}

/// What the watch knows of one connection.
#[derive(Debug, Clone, Copy)]
struct Seen {
    acked: u64,
    since: Instant,
}

/// The connections' progress over time, by a key that names one
/// connection (its descriptor and peer: a descriptor reused by a new
/// connection is a new key).
#[derive(Debug, Default)]
pub struct StallWatch<K> {
    seen: HashMap<K, Seen>,
}

impl<K: std::hash::Hash + Eq + Clone> StallWatch<K> {
    /// An empty watch.
    pub fn new() -> Self {
        Self {
            seen: HashMap::new(),
        }
    }

    /// Takes the connections sampled at `now` (those gone are forgotten);
    /// the keys of those that have held unsent bytes with nothing
    /// acknowledged for `limit` or longer.
    pub fn stalled(&mut self, now: Instant, samples: &[(K, Sample)], limit: Duration) -> Vec<K> {
        let mut next = HashMap::with_capacity(samples.len());
        let mut stalled = Vec::new();
        for (key, s) in samples {
            let seen = match self.seen.get(key) {
                Some(old) if old.acked == s.acked && s.unsent > 0 => *old,
                _ => Seen {
                    acked: s.acked,
                    since: now,
                },
            };
            if now.duration_since(seen.since) >= limit {
                stalled.push(key.clone());
            }
            next.insert(key.clone(), seen);
        }
        self.seen = next;
        stalled
    }
}

/// A connection of the server's: its descriptor and its peer.
pub type Connection = (i32, String);

/// The peer of socket `fd`, as text.
fn peer(fd: i32) -> Option<String> {
    // SAFETY: an all-zero sockaddr_storage is a valid value to be written.
    let mut addr: libc::sockaddr_storage = unsafe { zeroed() };
    let mut len = size_of::<libc::sockaddr_storage>() as libc::socklen_t;
    // SAFETY: getpeername(2) writes at most `len` bytes into `addr`.
    if unsafe { libc::getpeername(fd, (&raw mut addr).cast(), &raw mut len) } != 0 {
        return None;
    }
    let (ip, port): (std::net::IpAddr, u16) = match i32::from(addr.ss_family) {
        libc::AF_INET => {
            // SAFETY: the family says the storage holds a sockaddr_in.
            let v4: &libc::sockaddr_in = unsafe { &*(&raw const addr).cast() };
            (
                std::net::Ipv4Addr::from(u32::from_be(v4.sin_addr.s_addr)).into(),
                u16::from_be(v4.sin_port),
            )
        }
        libc::AF_INET6 => {
            // SAFETY: the family says the storage holds a sockaddr_in6.
            let v6: &libc::sockaddr_in6 = unsafe { &*(&raw const addr).cast() };
            (
                std::net::Ipv6Addr::from(v6.sin6_addr.s6_addr).into(),
                u16::from_be(v6.sin6_port),
            )
        }
        _ => return None,
    };
    Some(std::net::SocketAddr::new(ip, port).to_string())
}

/// Where `tcpi_bytes_acked` lies in Linux's `struct tcp_info` (since
/// Linux 4.1): after 104 bytes of older fields and two u64 pacing rates.
const BYTES_ACKED_AT: usize = 120;

/// What the kernel says of connection `fd`: bytes acknowledged (TCP_INFO)
/// and bytes in its send queue (SIOCOUTQ).
fn sample(fd: i32) -> Option<Sample> {
    let mut info = [0u8; 256];
    let mut len = info.len() as libc::socklen_t;
    // SAFETY: getsockopt(2) writes at most `len` bytes into `info`.
    let asked = unsafe {
        libc::getsockopt(
            fd,
            libc::IPPROTO_TCP,
            libc::TCP_INFO,
            info.as_mut_ptr().cast(),
            &raw mut len,
        )
    };
    if asked != 0 || (len as usize) < BYTES_ACKED_AT + 8 {
        return None;
    }
    let acked = u64::from_ne_bytes(info[BYTES_ACKED_AT..BYTES_ACKED_AT + 8].try_into().ok()?);
    let mut unsent: libc::c_int = 0;
    // SAFETY: SIOCOUTQ (TIOCOUTQ) writes one c_int into `unsent`.
    if unsafe { libc::ioctl(fd, libc::TIOCOUTQ, &raw mut unsent) } != 0 {
        return None;
    }
    Some(Sample {
        acked,
        unsent: u64::try_from(unsent).unwrap_or(0),
    })
}

/// The server's connections on `port` (this process's TCP sockets bound
/// to it that do not listen), sampled.
pub fn connections(port: u16) -> Vec<(Connection, Sample)> {
    own_fds()
        .into_iter()
        .filter(|&fd| local_port(fd) == Some(port) && !is_listening(fd))
        .filter_map(|fd| Some(((fd, peer(fd)?), sample(fd)?)))
        .collect()
}

/// Shuts connection `fd` down with a reset (no linger: what it had queued
/// is discarded); the descriptor stays the SDK's, which closes it when it
/// sees the connection end.
pub fn close(fd: i32) {
    let linger = libc::linger {
        l_onoff: 1,
        l_linger: 0,
    };
    // SAFETY: setsockopt(2) reads one linger from `linger`; shutdown(2)
    // ends the connection without closing the descriptor, which the SDK
    // still owns.
    unsafe {
        libc::setsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_LINGER,
            (&raw const linger).cast(),
            size_of::<libc::linger>() as libc::socklen_t,
        );
        libc::shutdown(fd, libc::SHUT_RDWR);
    }
}

/// At the bridge's stop: closes the connections on `port` that
/// acknowledge nothing of what waits for them over `pause` (the SDK's stop
/// would wait for ever to send them its close); how many it closed.
pub fn close_stuck(port: u16, pause: Duration) -> usize {
    let mut watch = StallWatch::new();
    let t0 = Instant::now();
    watch.stalled(t0, &connections(port), pause);
    std::thread::sleep(pause);
    let stuck = watch.stalled(t0 + pause, &connections(port), pause);
    for (fd, _) in &stuck {
        close(*fd);
    }
    stuck.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(acked: u64, unsent: u64) -> Sample {
        Sample { acked, unsent }
    }

    #[test]
    fn only_a_connection_that_acknowledges_nothing_for_the_limit_is_stalled() {
        let limit = Duration::from_secs(10);
        let t0 = Instant::now();
        let at = |s: u64| t0 + Duration::from_secs(s);
        let mut w = StallWatch::new();
        // "dead": bytes waiting, never acknowledged; "slow": acknowledges a
        // little each second; "idle": nothing to send.
        for second in 0..10 {
            let samples = [
                ("dead", s(5000, 300_000)),
                ("slow", s(5000 + second * 10, 300_000)),
                ("idle", s(9000, 0)),
            ];
            assert!(
                w.stalled(at(second), &samples, limit).is_empty(),
                "{second} s"
            );
        }
        let samples = [
            ("dead", s(5000, 300_000)),
            ("slow", s(5100, 300_000)),
            ("idle", s(9000, 0)),
        ];
        assert_eq!(w.stalled(at(10), &samples, limit), ["dead"]);
        // A stall that ends (the client reads again) starts over.
        let mut w = StallWatch::new();
        assert!(w.stalled(at(0), &[("a", s(1, 10))], limit).is_empty());
        assert!(w.stalled(at(9), &[("a", s(1, 10))], limit).is_empty());
        assert!(w.stalled(at(10), &[("a", s(2, 10))], limit).is_empty());
        assert!(w.stalled(at(19), &[("a", s(2, 10))], limit).is_empty());
        assert_eq!(w.stalled(at(20), &[("a", s(2, 10))], limit), ["a"]);
        // One gone is forgotten: the same key later is a new connection.
        assert!(w.stalled(at(21), &[], limit).is_empty());
        assert!(w.stalled(at(22), &[("a", s(2, 10))], limit).is_empty());
    }

    #[test]
    fn a_peer_that_never_reads_is_seen_stalled_and_closed() {
        use std::io::{Read, Write};
        use std::os::fd::AsRawFd;
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        let mut client = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
        let (mut server, _) = listener.accept().unwrap();
        // The client reads nothing: the server's writes fill its window,
        // and the rest waits in the send queue.
        server.set_nonblocking(true).unwrap();
        let chunk = [7u8; 65536];
        while server.write(&chunk).is_ok() {}
        let conns = connections(port);
        let (conn, first) = conns
            .iter()
            .find(|((fd, _), _)| *fd == server.as_raw_fd())
            .expect("the accepted connection is found by its port");
        assert!(first.unsent > 0, "{first:?}");
        assert_eq!(conn.1, client.local_addr().unwrap().to_string());
        let again = sample(server.as_raw_fd()).unwrap();
        assert_eq!(
            again.acked, first.acked,
            "nothing read, nothing acknowledged"
        );
        close(server.as_raw_fd());
        // The client sees the connection reset (or its end, after what
        // it had received).
        let mut buf = vec![0u8; 1 << 20];
        let ended = loop {
            match client.read(&mut buf) {
                Ok(0) | Err(_) => break true,
                Ok(_) => {}
            }
        };
        assert!(ended);
    }
}
