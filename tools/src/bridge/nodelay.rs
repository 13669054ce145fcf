//! TCP_NODELAY for the SDK's WebSocket connections.
//!
//! The Foxglove SDK's server (0.30.3) leaves Nagle's algorithm on for the
//! connections it accepts, and offers no way to turn it off: each small
//! message then waits for the client's acknowledgement of the previous one,
//! which a client delays by up to 40 ms. Measured against the official
//! client on the development VM: tick-to-client p50 12.7 ms and p99 46 ms
//! with it, 1.2 ms and 4.2 ms without. Linux copies TCP_NODELAY from a
//! listening socket to the connections it accepts, so the bridge sets it on
//! the server's listening socket, found among the process's descriptors by
//! its port.

use std::mem::{size_of, zeroed};

/// The local port of socket `fd`, if it is a TCP (or any IP) socket.
pub(crate) fn local_port(fd: i32) -> Option<u16> {
    // SAFETY: an all-zero sockaddr_storage is a valid value to be written.
    let mut addr: libc::sockaddr_storage = unsafe { zeroed() };
    let mut len = size_of::<libc::sockaddr_storage>() as libc::socklen_t;
    // SAFETY: getsockname(2) writes at most `len` bytes into `addr`; a
    // descriptor that is no socket just fails.
    let named = unsafe { libc::getsockname(fd, (&raw mut addr).cast(), &raw mut len) };
    if named != 0 {
        return None;
    }
    let port = match i32::from(addr.ss_family) {
        libc::AF_INET => {
            // SAFETY: the family says the storage holds a sockaddr_in.
            let v4: &libc::sockaddr_in = unsafe { &*(&raw const addr).cast() };
            u16::from_be(v4.sin_port)
        }
        libc::AF_INET6 => {
            // SAFETY: the family says the storage holds a sockaddr_in6.
            let v6: &libc::sockaddr_in6 = unsafe { &*(&raw const addr).cast() };
            u16::from_be(v6.sin6_port)
        }
        _ => return None,
    };
    Some(port)
}

/// Whether socket `fd` listens.
pub(crate) fn is_listening(fd: i32) -> bool {
    let mut listening: libc::c_int = 0;
    let mut size = size_of::<libc::c_int>() as libc::socklen_t;
    // SAFETY: getsockopt(2) writes one c_int into `listening`.
    let asked = unsafe {
        libc::getsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_ACCEPTCONN,
            (&raw mut listening).cast(),
            &raw mut size,
        )
    };
    asked == 0 && listening == 1
}

/// The local port of socket `fd`, if it is a listening TCP socket.
fn listening_port(fd: i32) -> Option<u16> {
    local_port(fd).filter(|_| is_listening(fd))
}

/// This process's open descriptors.
pub(crate) fn own_fds() -> Vec<i32> {
    let Ok(entries) = std::fs::read_dir("/proc/self/fd") else {
        return Vec::new();
    };
    entries
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<i32>().ok())
        .collect()
}

/// Sets TCP_NODELAY on this process's listening TCP sockets on `port`;
/// how many it set it on.
pub fn set_on_listener(port: u16) -> usize {
    let mut set = 0;
    for fd in own_fds()
        .into_iter()
        .filter(|&fd| listening_port(fd) == Some(port))
    {
        let one: libc::c_int = 1;
        // SAFETY: setsockopt(2) reads one c_int from `one`.
        let done = unsafe {
            libc::setsockopt(
                fd,
                libc::IPPROTO_TCP,
                libc::TCP_NODELAY,
                (&raw const one).cast(),
                size_of::<libc::c_int>() as libc::socklen_t,
            )
        };
        if done == 0 {
            set += 1;
        }
    }
    set
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Read, Write};

    fn nodelay(fd: i32) -> libc::c_int {
        let mut value: libc::c_int = 0;
        let mut size = size_of::<libc::c_int>() as libc::socklen_t;
        // SAFETY: getsockopt(2) writes one c_int into `value`.
        unsafe {
            libc::getsockopt(
                fd,
                libc::IPPROTO_TCP,
                libc::TCP_NODELAY,
                (&raw mut value).cast(),
                &raw mut size,
            )
        };
        value
    }

    #[test]
    fn a_listener_found_by_its_port_passes_nodelay_to_what_it_accepts() {
        use std::os::fd::AsRawFd;
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        assert_eq!(set_on_listener(port), 1);
        let mut client = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
        let (mut accepted, _) = listener.accept().unwrap();
        assert_ne!(nodelay(accepted.as_raw_fd()), 0);
        client.write_all(b"x").unwrap();
        let mut byte = [0u8];
        accepted.read_exact(&mut byte).unwrap();
        // A port no one listens on: nothing to set.
        drop(listener);
        assert_eq!(set_on_listener(port), 0);
    }
}
