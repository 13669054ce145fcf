//! The daemon's side of the stop socket ([`daq_ipc::stop`]): a thread
//! that does nothing but accept `disarm`, count it for the loop, and answer
//! once the loop has applied it.
//!
//! It shares nothing with the housekeeping thread: a housekeeping thread
//! stuck on a file or a terminal, or a command service whose client slots
//! are all held, leaves it serving. It never waits on a client: every
//! connection is non-blocking and polled with the rest, gets 100 ms to send
//! its line, and up to 256 are held at once (the oldest idle one makes room
//! for a newcomer), so idle or dribbling clients delay no one.

use std::io::{Read, Write};
use std::os::unix::fs::{FileTypeExt, PermissionsExt};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::task::Shared;
use daq_core::supervisor::State;
use daq_ipc::IpcConfig;
use daq_ipc::stop::{
    DISARM_REQUEST, SOCKET_PATH_MAX, STATUS_REQUEST, TOO_MANY_CONNECTIONS, accepted_line,
    socket_path, status_answer_line,
};

/// How long a client may take to send its request.
const REQUEST_TIMEOUT: Duration = Duration::from_millis(100);
/// How long the answer waits for the loop to apply the disarm (200 ticks
/// at 1 kHz: a loop that has not applied it by then is not ticking).
const APPLY_TIMEOUT: Duration = Duration::from_millis(200);
/// The socket's file mode: the daemon's user and group may disarm.
const SOCKET_MODE: u32 = 0o660;

/// The stop socket's server thread.
pub struct StopServer {
    path: PathBuf,
    quit: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl StopServer {
    /// Binds the stop socket of `config` and serves it. A socket file left
    /// by a daemon that was killed (nothing answers a connection) is
    /// replaced; one that another daemon serves is refused: two prefixes
    /// that differ only in `/` and `_` (`lab/a/` and `lab_a/`) map to the
    /// same path, and replacing it would send this daemon's disarms to the
    /// other one.
    pub fn start(config: &IpcConfig, shared: Arc<Shared>) -> Result<Self, String> {
        let path = socket_path(config);
        let shown = path.display().to_string();
        if path.as_os_str().len() > SOCKET_PATH_MAX {
            return Err(format!(
                "stop socket {shown}: longer than the {SOCKET_PATH_MAX} bytes a Unix socket path takes (shorten [ipc] root or prefix)"
            ));
        }
        match std::fs::symlink_metadata(&path) {
            Ok(m) if m.file_type().is_socket() => {
                if UnixStream::connect(&path).is_ok() {
                    return Err(format!(
                        "stop socket {shown}: another daqd serves it (its [ipc] prefix maps to the same path: prefixes that differ only in / and _ share a stop socket); choose another [ipc] prefix"
                    ));
                }
                std::fs::remove_file(&path).map_err(|e| {
                    format!("stop socket {shown}: cannot replace the stale one: {e}")
                })?
            }
            Ok(_) => {
                return Err(format!(
                    "stop socket {shown}: exists and is not a socket (remove it, or change [ipc] prefix)"
                ));
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(format!("stop socket {shown}: {e}")),
        }
        let listener =
            UnixListener::bind(&path).map_err(|e| format!("stop socket {shown}: {e}"))?;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(SOCKET_MODE))
            .map_err(|e| format!("stop socket {shown}: {e}"))?;
        let quit = Arc::new(AtomicBool::new(false));
        let thread_quit = Arc::clone(&quit);
        let prefix = config.prefix_dir();
        let thread = std::thread::Builder::new()
            .name("daqd-stop".into())
            .spawn(move || serve(&listener, &shared, &prefix, &thread_quit))
            .map_err(|e| format!("stop socket: cannot start its thread: {e}"))?;
        Ok(Self {
            path,
            quit,
            thread: Some(thread),
        })
    }

    /// Where it listens.
    pub fn path(&self) -> &std::path::Path {
        &self.path
    }
}

impl Drop for StopServer {
    /// Stops the thread (a connection of its own wakes its accept) and
    /// removes the socket file.
    fn drop(&mut self) {
        self.quit.store(true, Ordering::Release);
        let _ = UnixStream::connect(&self.path);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Connections held at once; beyond that the oldest idle one is refused to
/// make room (one that has sent its request is never put out).
const MAX_CLIENTS: usize = 256;
/// Connections accepted between two reads of those held: a flood of
/// connections cannot put out a client before its request is read.
const ACCEPTS_PER_ROUND: usize = 16;
/// The longest request line read.
const LINE_MAX: usize = 256;

/// One connection: what it sent so far, and where it stands.
struct Client {
    stream: UnixStream,
    since: Instant,
    line: Vec<u8>,
    /// Waiting for the loop to apply disarm number `n`, since then.
    asked: Option<(u64, Instant)>,
}

/// Serves every connection from one thread without ever waiting on one:
/// the listener and the clients are non-blocking and polled together, so
/// clients that connect and say nothing (or dribble) delay no one.
fn serve(listener: &UnixListener, shared: &Shared, prefix: &str, quit: &AtomicBool) {
    use std::os::fd::AsRawFd;
    if listener.set_nonblocking(true).is_err() {
        return;
    }
    let mut clients: Vec<Client> = Vec::new();
    let mut fds: Vec<libc::pollfd> = Vec::new();
    while !quit.load(Ordering::Acquire) {
        fds.clear();
        fds.push(libc::pollfd {
            fd: listener.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        });
        for c in &clients {
            fds.push(libc::pollfd {
                fd: c.stream.as_raw_fd(),
                events: if c.asked.is_none() { libc::POLLIN } else { 0 },
                revents: 0,
            });
        }
        // Short waits while an answer waits for the loop.
        let timeout_ms = if clients.iter().any(|c| c.asked.is_some()) {
            1
        } else if clients.is_empty() {
            100
        } else {
            10
        };
        // SAFETY: poll(2) on an array of valid pollfd of the given length.
        unsafe { libc::poll(fds.as_mut_ptr(), fds.len() as libc::nfds_t, timeout_ms) };
        // Those held are read first, each new one right after the round
        // that accepted it: a request already sent is read before a flood
        // of connections could put its client out.
        clients.retain_mut(|c| step(c, shared, prefix));
        for _ in 0..ACCEPTS_PER_ROUND {
            let Ok((stream, _)) = listener.accept() else {
                break;
            };
            if stream.set_nonblocking(true).is_err() {
                continue;
            }
            if clients.len() >= MAX_CLIENTS
                && let Some(oldest) = clients.iter().position(|c| c.asked.is_none())
            {
                let old = clients.remove(oldest);
                reply(&old.stream, &format!("refused {TOO_MANY_CONNECTIONS}\n"));
            }
            let mut client = Client {
                stream,
                since: Instant::now(),
                line: Vec::new(),
                asked: None,
            };
            if step(&mut client, shared, prefix) {
                clients.push(client);
            }
        }
    }
}

/// Advances one connection; false when it is done (answered or given up).
fn step(c: &mut Client, shared: &Shared, prefix: &str) -> bool {
    if let Some((asked, at)) = c.asked {
        return match applied(shared, asked, at) {
            Some(answer) => {
                reply(&c.stream, &answer);
                false
            }
            None => true,
        };
    }
    let mut buf = [0u8; LINE_MAX];
    let mut closed = false;
    loop {
        match (&c.stream).read(&mut buf) {
            Ok(0) => {
                closed = true;
                break;
            }
            Ok(n) => {
                c.line.extend_from_slice(&buf[..n]);
                if c.line.len() > LINE_MAX || c.line.contains(&b'\n') {
                    break;
                }
            }
            Err(_) => break,
        }
    }
    if let Some(end) = c.line.iter().position(|b| *b == b'\n') {
        let request = String::from_utf8_lossy(&c.line[..end]).into_owned();
        if request.trim_end() == STATUS_REQUEST {
            reply(&c.stream, &status_line(shared));
            return false;
        }
        // `disarm`, or `disarm PREFIX`: prefixes that differ only in / and
        // _ share the socket's path, so a client may say which daemon it
        // means, and a disarm meant for another prefix is not taken here.
        // The prefix meant: this daemon's when none is said.
        let target = match request.trim_end().strip_prefix(DISARM_REQUEST) {
            Some("") => Some(prefix),
            Some(rest) => rest.strip_prefix(' ').map(str::trim),
            None => None,
        };
        // N1: a prefix without its trailing `/` is the same prefix.
        let bare = |p: &'_ str| p.strip_suffix('/').unwrap_or(p).to_owned();
        if let Some(other) = target
            && bare(other) != bare(prefix)
        {
            reply(
                &c.stream,
                &format!(
                    "refused this stop socket is the daqd's on prefix {prefix}, not {other}: no daqd serves {other}\n"
                ),
            );
            return false;
        }
        if target.is_some() {
            match ask(shared) {
                Ok(asked) => {
                    c.asked = Some((asked, Instant::now()));
                    return true;
                }
                Err(refusal) => reply(&c.stream, refusal),
            }
        } else {
            reply(
                &c.stream,
                &format!("refused unknown request {request:?}: expected `{DISARM_REQUEST}`\n"),
            );
        }
        return false;
    }
    if c.line.len() > LINE_MAX {
        reply(
            &c.stream,
            "refused a request longer than a line: expected `disarm`\n",
        );
        return false;
    }
    if closed || c.since.elapsed() > REQUEST_TIMEOUT {
        reply(
            &c.stream,
            &format!(
                "refused no request line within {} ms: expected `{DISARM_REQUEST}` and a newline\n",
                REQUEST_TIMEOUT.as_millis()
            ),
        );
        return false;
    }
    true
}

/// Writes an answer without waiting (a client that does not read it loses
/// it).
fn reply(stream: &UnixStream, text: &str) {
    let _ = (&*stream).write(text.as_bytes());
}

/// The answer to `status`: the state and faults the loop stored last, and
/// how long ago it last ticked (`-` before its first tick).
fn status_line(shared: &Shared) -> String {
    let (state, faults) = shared.state_now();
    let state = State::from_code(state).map_or("?", State::as_str);
    let silent_ms = if shared.running.load(Ordering::Acquire) {
        let beat = shared.heartbeat_ns.load(Ordering::Relaxed);
        (rt_loop::monotonic_ns().saturating_sub(beat) / 1_000_000).to_string()
    } else {
        "-".to_owned()
    };
    status_answer_line(state, faults, &silent_ms)
}

/// Counts one disarm for the loop; refused while the loop has not started.
fn ask(shared: &Shared) -> Result<u64, &'static str> {
    if !shared.running.load(Ordering::Acquire) {
        return Err(
            "refused the loop has not started yet: its output is off until it runs and is armed\n",
        );
    }
    Ok(shared.disarm_requests.fetch_add(1, Ordering::AcqRel) + 1)
}

/// The answer once the loop has applied disarm number `asked` (or has
/// stopped, or has not within [`APPLY_TIMEOUT`]); `None` while it may.
fn applied(shared: &Shared, asked: u64, at: Instant) -> Option<String> {
    // The state is read after the count: the loop stores it first.
    if shared.disarms_applied.load(Ordering::Acquire) >= asked {
        let (state, faults) = shared.state_now();
        let state = State::from_code(state).map_or("?", State::as_str);
        return Some(accepted_line(state, faults));
    }
    if shared.stopped.load(Ordering::Acquire) {
        return Some(accepted_line("stopped", shared.state_now().1));
    }
    if at.elapsed() > APPLY_TIMEOUT {
        return Some(format!(
            "refused the loop did not apply it within {} ms\n",
            APPLY_TIMEOUT.as_millis()
        ));
    }
    None
}
