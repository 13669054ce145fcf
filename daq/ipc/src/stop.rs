//! The stop socket: the operator's disarm on a path of its own, apart from
//! iceoryx2, so that nothing another client does can lock it out.
//!
//! The command service admits `[ipc] max_clients` clients; clients that hold
//! every slot (a crashed script, a hostile one) would make `daqctl disarm`
//! fail while the rig keeps driving. The stop socket is a Unix stream socket
//! in the iceoryx2 root (`<root>/<prefix, '/' as '_'>stop.sock`, e.g.
//! `/tmp/iceoryx2-1000/rig_stop.sock`): any number of clients may connect, the
//! daemon serves it on a thread that does nothing else, and the loop reads
//! the request from an atomic counter every tick. It takes one request,
//! `disarm`, and answers one line. Its file mode (0660) admits the daemon's
//! user and group, as the command service does; a path socket (not an
//! abstract one) also crosses the network namespace of a unit with
//! `PrivateNetwork=yes`.
//!
//! The wire (docs/ipc.md, "The stop socket"): the client sends the line
//! `disarm\n`; the daemon answers `accepted <state> <faults>\n` once the loop
//! has applied it (the output is then off: `<state>` is `disabled`, or
//! `FAULT` when a fault was latched), or `refused <reason>\n`, and closes.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::time::Duration;

use super::IpcConfig;

/// The request's line.
pub const DISARM_REQUEST: &str = "disarm";

/// The request for the loop's state, which no subscriber slot can lock
/// out: answered `status <state> 0x<faults> <ms since the last tick>`
/// (`-` before the first tick), at once and without the loop.
pub const STATUS_REQUEST: &str = "status";

/// The loop's state as the stop socket reports it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StopStatus {
    /// The supervisor's state's name.
    pub state: String,
    /// The latched fault bits.
    pub faults: u32,
    /// How long ago the loop last ticked, ms (`None`: not yet started).
    pub silent_ms: Option<u64>,
}

/// The answer line to `status`.
pub fn status_answer_line(state: &str, faults: u32, silent_ms: &str) -> String {
    format!("status {state} 0x{faults:x} {silent_ms}\n")
}

/// Asks the daemon of `config` for the loop's state through its stop
/// socket, within `timeout`.
pub fn status(config: &IpcConfig, timeout: Duration) -> Result<StopStatus, String> {
    let path = socket_path(config);
    let line = exchange(&path, &format!("{STATUS_REQUEST}\n"), timeout)?;
    let parsed = (|| {
        let mut words = line.trim_end().strip_prefix("status ")?.split(' ');
        let state = words.next()?.to_owned();
        let faults = u32::from_str_radix(words.next()?.strip_prefix("0x")?, 16).ok()?;
        let silent_ms = match words.next()? {
            "-" => None,
            ms => Some(ms.parse().ok()?),
        };
        Some(StopStatus {
            state,
            faults,
            silent_ms,
        })
    })();
    parsed.ok_or_else(|| {
        format!(
            "{}: an answer this daqctl does not understand: {:?}",
            path.display(),
            line.trim_end()
        )
    })
}

/// The longest path a Unix socket takes (`sun_path` less its NUL).
pub const SOCKET_PATH_MAX: usize = 107;

/// Where the daemon of `config` serves its stop socket.
pub fn socket_path(config: &IpcConfig) -> PathBuf {
    super::root::root_dir(config).join(format!(
        "{}stop.sock",
        config.prefix_dir().replace('/', "_")
    ))
}

/// The daemon's answer to a disarm.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StopAnswer {
    /// Done: the supervisor's state and latched faults after it.
    Accepted {
        /// The state's name (`disabled`, or `FAULT`).
        state: String,
        /// The latched fault bits.
        faults: u32,
    },
    /// Not done, with the reason.
    Refused(String),
}

/// The reason of the refusal a connection gets when the daemon puts it out
/// to make room for newer ones (it had sent no request yet).
pub const TOO_MANY_CONNECTIONS: &str = "too many connections held open";

/// Asks the daemon of `config` to disarm through its stop socket and
/// waits up to `timeout` for its answer. A connection that the daemon put
/// out to make room for others (a flood of connections) asks again, within
/// the same `timeout`. The error says why it could not be asked (no
/// daemon, no permission, no answer).
pub fn disarm(config: &IpcConfig, timeout: Duration) -> Result<StopAnswer, String> {
    let path = socket_path(config);
    // The prefix said: another daqd whose prefix maps to the same path
    // (`a/b/` and `a_b/`) refuses it rather than take it.
    let request = format!("{DISARM_REQUEST} {}\n", config.prefix_dir());
    let deadline = std::time::Instant::now() + timeout;
    loop {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        let answer = ask_once(&path, &request, left.max(Duration::from_millis(10)))?;
        match &answer {
            StopAnswer::Refused(reason)
                if reason == TOO_MANY_CONNECTIONS && std::time::Instant::now() < deadline =>
            {
                std::thread::sleep(Duration::from_millis(5));
            }
            _ => return Ok(answer),
        }
    }
}

/// One connection: the request and its answer, within `timeout`.
fn ask_once(
    path: &std::path::Path,
    request: &str,
    timeout: Duration,
) -> Result<StopAnswer, String> {
    let line = exchange(path, request, timeout)?;
    parse_answer(&line).ok_or_else(|| {
        format!(
            "{}: an answer this daqctl does not understand: {:?}",
            path.display(),
            line.trim_end()
        )
    })
}

/// One connection: sends `request`, reads the answer's line.
fn exchange(path: &std::path::Path, request: &str, timeout: Duration) -> Result<String, String> {
    let mut stream = UnixStream::connect(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound | std::io::ErrorKind::ConnectionRefused => format!(
            "no daqd serves {}: is it running with this [ipc] root and prefix?",
            path.display()
        ),
        std::io::ErrorKind::PermissionDenied => format!(
            "{}: permission denied: commanding the rig needs the daemon's user or group",
            path.display()
        ),
        _ => format!("{}: {e}", path.display()),
    })?;
    let io = |e: std::io::Error| format!("{}: {e}", path.display());
    stream.set_read_timeout(Some(timeout)).map_err(io)?;
    stream.set_write_timeout(Some(timeout)).map_err(io)?;
    stream.write_all(request.as_bytes()).map_err(io)?;
    let mut line = String::new();
    // One short line comes back: read no more than that.
    BufReader::new(std::io::Read::take(stream, 512))
        .read_line(&mut line)
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut => format!(
                "{}: no answer within {:.1} s",
                path.display(),
                timeout.as_secs_f64()
            ),
            _ => io(e),
        })?;
    Ok(line)
}

/// Reads an answer line.
pub fn parse_answer(line: &str) -> Option<StopAnswer> {
    let line = line.trim_end_matches('\n');
    if let Some(reason) = line.strip_prefix("refused ") {
        return Some(StopAnswer::Refused(reason.to_owned()));
    }
    let rest = line.strip_prefix("accepted ")?;
    let (state, faults) = rest.split_once(' ')?;
    let faults = u32::from_str_radix(faults.strip_prefix("0x")?, 16).ok()?;
    Some(StopAnswer::Accepted {
        state: state.to_owned(),
        faults,
    })
}

/// The answer line for an applied disarm.
pub fn accepted_line(state: &str, faults: u32) -> String {
    format!("accepted {state} 0x{faults:x}\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn answers_read_back_and_the_path_follows_root_and_prefix() {
        assert_eq!(
            parse_answer(&accepted_line("disabled", 0x21)),
            Some(StopAnswer::Accepted {
                state: "disabled".into(),
                faults: 0x21
            })
        );
        assert_eq!(
            parse_answer("refused the loop has stopped\n"),
            Some(StopAnswer::Refused("the loop has stopped".into()))
        );
        assert_eq!(parse_answer("accepted disabled 21\n"), None);
        let mut c = IpcConfig::default();
        assert_eq!(
            socket_path(&c),
            crate::root::default_root().join("rig_stop.sock")
        );
        c.root = "/run/daqd/iceoryx2".into();
        c.prefix = "lab/a/".into();
        assert_eq!(
            socket_path(&c),
            PathBuf::from("/run/daqd/iceoryx2/lab_a_stop.sock")
        );
        // The same prefix without its trailing slash is the same daemon.
        c.prefix = "lab/a".into();
        assert_eq!(
            socket_path(&c),
            PathBuf::from("/run/daqd/iceoryx2/lab_a_stop.sock")
        );
        assert_eq!(crate::service_name(&c, "state"), "lab/a/state");
    }
}
