//! Non-blocking reads and writes on a serial port's (or a pty master's)
//! file descriptor, with `ppoll` for the wait.
//!
//! Written against libc rather than through serialport's `Read`/`Write`
//! because those build an `io::Error` with a message on every timeout, and
//! a message is a heap allocation: the real-time loop waits with a timeout
//! every tick. Nothing here allocates.

use std::os::fd::RawFd;
use std::time::Duration;

/// What a wait or a transfer found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Io {
    /// Bytes moved (or, from a wait, are ready to move).
    Ready(usize),
    /// Nothing to read, or no room to write, right now.
    WouldBlock,
    /// The other end is gone (pty master closed, USB device unplugged).
    HangUp,
}

/// Switches `fd` to non-blocking mode.
pub(crate) fn set_nonblocking(fd: RawFd) -> std::io::Result<()> {
    // SAFETY: fcntl on a descriptor we own, with integer arguments.
    let flags = unsafe { libc::fcntl(fd, libc::F_GETFL) };
    if flags < 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: as above.
    if unsafe { libc::fcntl(fd, libc::F_SETFL, flags | libc::O_NONBLOCK) } < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// Waits up to `timeout` for bytes to read on `fd`.
pub(crate) fn wait_readable(fd: RawFd, timeout: Duration) -> Io {
    let mut pfd = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    let ts = libc::timespec {
        tv_sec: timeout.as_secs().min(i64::MAX as u64) as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask.
    let n = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
    if n < 0 {
        // EINTR: let the caller look at the clock and wait again.
        return Io::WouldBlock;
    }
    if n == 0 {
        return Io::WouldBlock;
    }
    if pfd.revents & libc::POLLIN != 0 {
        // Data first: a hang-up after the last bytes still delivers them.
        Io::Ready(1)
    } else if pfd.revents & (libc::POLLHUP | libc::POLLERR | libc::POLLNVAL) != 0 {
        Io::HangUp
    } else {
        Io::WouldBlock
    }
}

/// Reads what is there into `buf`, without blocking.
pub(crate) fn read(fd: RawFd, buf: &mut [u8]) -> Io {
    // SAFETY: `buf` is valid for `buf.len()` bytes of writes.
    let n = unsafe { libc::read(fd, buf.as_mut_ptr().cast(), buf.len()) };
    if n > 0 {
        return Io::Ready(n as usize);
    }
    if n == 0 {
        return Io::HangUp;
    }
    match errno() {
        libc::EAGAIN | libc::EINTR => Io::WouldBlock,
        _ => Io::HangUp,
    }
}

/// Writes as much of `bytes` as the port takes now, without blocking.
pub(crate) fn write(fd: RawFd, bytes: &[u8]) -> Io {
    // SAFETY: `bytes` is valid for `bytes.len()` bytes of reads.
    let n = unsafe { libc::write(fd, bytes.as_ptr().cast(), bytes.len()) };
    if n >= 0 {
        return Io::Ready(n as usize);
    }
    match errno() {
        libc::EAGAIN | libc::EINTR => Io::WouldBlock,
        _ => Io::HangUp,
    }
}

/// Discards whatever the port received and nobody read yet.
pub(crate) fn flush_input(fd: RawFd) {
    // SAFETY: tcflush on a descriptor we own.
    unsafe {
        libc::tcflush(fd, libc::TCIFLUSH);
    }
}

fn errno() -> i32 {
    std::io::Error::last_os_error().raw_os_error().unwrap_or(0)
}

/// Writes whole frames on a non-blocking port: when a frame went out only
/// in part, the next one starts with a `0x00` so that the receiver drops
/// the fragment and not the next frame too.
#[derive(Debug, Default)]
pub(crate) struct FrameWriter {
    cut: bool,
}

impl FrameWriter {
    /// Sends one encoded frame (delimiter included). `Ready(n)` is the
    /// bytes of it that went out.
    pub(crate) fn send(&mut self, fd: RawFd, frame: &[u8]) -> Io {
        if self.cut {
            match write(fd, &[0]) {
                Io::Ready(1) => self.cut = false,
                other => return other,
            }
        }
        let io = write(fd, frame);
        if let Io::Ready(n) = io
            && n < frame.len()
        {
            self.cut = true;
        }
        io
    }
}
