//! The daemon's side of the stop socket ([`crate::ipc::stop`]): a thread
//! that does nothing but accept `disarm`, count it for the loop, and answer
//! once the loop has applied it.
//!
//! It shares nothing with the housekeeping thread: a housekeeping thread
//! stuck on a file or a terminal, or a command service whose client slots
//! are all held, leaves it serving. Each connection gets 100 ms to send its
//! line, so a client that connects and says nothing delays the next one by
//! at most that.

use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::fs::{FileTypeExt, PermissionsExt};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::task::Shared;
use crate::ipc::IpcConfig;
use crate::ipc::stop::{DISARM_REQUEST, SOCKET_PATH_MAX, accepted_line, socket_path};
use crate::supervisor::State;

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
    /// by a daemon that was killed is replaced (the caller has already
    /// claimed the prefix's iceoryx2 services, which admit one daemon).
    pub fn start(config: &IpcConfig, shared: Arc<Shared>) -> Result<Self, String> {
        let path = socket_path(config);
        let shown = path.display().to_string();
        if path.as_os_str().len() > SOCKET_PATH_MAX {
            return Err(format!(
                "stop socket {shown}: longer than the {SOCKET_PATH_MAX} bytes a Unix socket path takes (shorten [ipc] root or prefix)"
            ));
        }
        match std::fs::symlink_metadata(&path) {
            Ok(m) if m.file_type().is_socket() => std::fs::remove_file(&path)
                .map_err(|e| format!("stop socket {shown}: cannot replace the stale one: {e}"))?,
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
        let thread = std::thread::Builder::new()
            .name("daqd-stop".into())
            .spawn(move || serve(&listener, &shared, &thread_quit))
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

fn serve(listener: &UnixListener, shared: &Shared, quit: &AtomicBool) {
    for stream in listener.incoming() {
        if quit.load(Ordering::Acquire) {
            return;
        }
        if let Ok(stream) = stream {
            let _ = answer(stream, shared);
        }
    }
}

fn answer(stream: UnixStream, shared: &Shared) -> std::io::Result<()> {
    stream.set_read_timeout(Some(REQUEST_TIMEOUT))?;
    stream.set_write_timeout(Some(REQUEST_TIMEOUT))?;
    let mut line = String::new();
    BufReader::new((&stream).take(64)).read_line(&mut line)?;
    let reply = if line.trim_end() == DISARM_REQUEST {
        disarm(shared)
    } else {
        format!(
            "refused unknown request {:?}: expected `{DISARM_REQUEST}`\n",
            line.trim_end()
        )
    };
    (&stream).write_all(reply.as_bytes())
}

/// Counts one disarm for the loop and waits until it has applied it.
fn disarm(shared: &Shared) -> String {
    if !shared.running.load(Ordering::Acquire) {
        return "refused the loop has not started yet: its output is off until it runs and is armed\n"
            .to_owned();
    }
    let asked = shared.disarm_requests.fetch_add(1, Ordering::AcqRel) + 1;
    let deadline = Instant::now() + APPLY_TIMEOUT;
    loop {
        if shared.disarms_applied.load(Ordering::Acquire) >= asked {
            let word = shared.state_word.load(Ordering::Acquire);
            let state = State::from_code((word >> 32) as u32).map_or("?", State::as_str);
            return accepted_line(state, word as u32);
        }
        if shared.stopped.load(Ordering::Acquire) {
            return accepted_line(
                "stopped",
                (shared.state_word.load(Ordering::Acquire)) as u32,
            );
        }
        if Instant::now() > deadline {
            return format!(
                "refused the loop did not apply it within {} ms\n",
                APPLY_TIMEOUT.as_millis()
            );
        }
        std::thread::sleep(Duration::from_micros(200));
    }
}
