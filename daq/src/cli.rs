//! What every command-line program of the workspace does alike.

/// A program whose output is piped into `head` ends quietly when the pipe
/// closes, as Unix tools do, instead of panicking on the failed print:
/// SIGPIPE back to its default action (Rust ignores it).
pub fn end_quietly_on_a_closed_pipe() {
    // SAFETY: signal(2) with the default disposition, before any thread.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Where the daemon's services are, the flags every program that talks to
/// it over IPC takes alike (`#[command(flatten)]`); each wins over the
/// configuration file's `[ipc]` (docs/command-line.md).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct IpcFlags {
    /// IPC service prefix (overrides the configuration's `[ipc] prefix`; default rig/): the daemon's.
    #[arg(long, value_name = "PREFIX")]
    pub ipc_prefix: Option<String>,
    /// iceoryx2's root folder (overrides the configuration's `[ipc] root`; absolute; default this
    /// user's /tmp/iceoryx2-<uid>): the daemon's.
    #[arg(long, value_name = "DIR")]
    pub ipc_root: Option<String>,
}

impl IpcFlags {
    /// Puts the flags given into `ipc` (the configuration file's, or the
    /// defaults), the root first: a root or prefix daqd would refuse is
    /// refused here, naming its flag.
    pub fn apply(&self, ipc: &mut daq_ipc::IpcConfig) -> Result<(), String> {
        if let Some(root) = &self.ipc_root {
            ipc.root = root.clone();
            ipc.validate().map_err(|e| format!("--ipc-root: {e}"))?;
            not_a_folder(root).map_err(|e| format!("--ipc-root: {e}"))?;
        }
        if let Some(prefix) = &self.ipc_prefix {
            ipc.prefix = prefix.clone();
            ipc.validate().map_err(|e| format!("--ipc-prefix: {e}"))?;
        }
        Ok(())
    }

    /// The flags alone, against the defaults: what every program refuses
    /// before it starts, exit 2 (a root and prefix that fit each other but
    /// not the configuration file's are refused once the file is read).
    pub fn check(&self) -> Result<(), String> {
        self.apply(&mut daq_ipc::IpcConfig::default())
    }
}

/// A root given that exists as anything but a folder (a regular file, a
/// device) can hold no service files: refused by name, before iceoryx2
/// reads it as a folder it may not enter. A root not there yet is made by
/// the daemon.
fn not_a_folder(root: &str) -> Result<(), String> {
    match std::fs::metadata(root) {
        Ok(m) if !m.is_dir() => Err(format!(
            "{root}: exists and is not a folder (iceoryx2's root holds its service files)"
        )),
        _ => Ok(()),
    }
}

/// The line a program that subscribes to the daemon prints before it
/// waits (on standard error): the services' prefix and the iceoryx2 root,
/// which must both be the daemon's (docs/ipc.md, N1 and N2).
pub fn waiting_on(program: &str, ipc: &daq_ipc::IpcConfig) -> String {
    format!(
        "{program}: waiting for daqd on prefix {} (iceoryx2 root {})",
        ipc.prefix_dir(),
        daq_ipc::root::root_dir(ipc).display()
    )
}

/// The line of [`waiting_on`] when no daqd serves the prefix under its root
/// yet (its stop socket is not there), `None` when one does: a program
/// that finds the daemon running says nothing of waiting.
pub fn waiting_unless_served(program: &str, ipc: &daq_ipc::IpcConfig) -> Option<String> {
    (!daq_ipc::stop::socket_path(ipc).exists()).then(|| waiting_on(program, ipc))
}

/// Refuses an output path that exists as a FIFO, a socket, a directory or
/// a block device: opening a FIFO to write waits for a reader (for ever if
/// none comes), and none of them holds a file. A regular file or a
/// character device (/dev/null, a terminal) is taken.
pub fn check_output_kind(path: &std::path::Path) -> std::io::Result<()> {
    use std::os::unix::fs::FileTypeExt;
    let Ok(meta) = std::fs::metadata(path) else {
        return Ok(());
    };
    let t = meta.file_type();
    let kind = if t.is_fifo() {
        "a FIFO"
    } else if t.is_socket() {
        "a socket"
    } else if t.is_dir() {
        "a directory"
    } else if t.is_block_device() {
        "a block device"
    } else {
        return Ok(());
    };
    Err(std::io::Error::new(
        std::io::ErrorKind::InvalidInput,
        format!("exists as {kind}: expected a regular file or a new one"),
    ))
}

/// Opens (creating it if need be, keeping what it holds) the file a
/// program writes only at its end, a summary or a report, so that one it
/// could not write is known at its start, not after the run; a FIFO or
/// another kind that holds no file is refused first ([`check_output_kind`]).
pub fn check_writable(path: &std::path::Path) -> std::io::Result<()> {
    check_output_kind(path)?;
    std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map(drop)
}

/// The longest time a flag takes, a year of seconds: a `Duration` from
/// more seconds than that is no use to a run, and from far more it panics.
pub const SECONDS_MAX: f64 = 366.0 * 86_400.0;

/// Checks the number given to `flag`: finite and within `range`, or one
/// message naming the flag, what was `expected` (e.g. "seconds above 0 and
/// at most 3600") and the value given. Every binary's numeric flags go
/// through it, so none panics on NaN, inf or a value a conversion refuses.
pub fn number_in(
    flag: &str,
    value: f64,
    range: impl std::ops::RangeBounds<f64>,
    expected: &str,
) -> Result<f64, String> {
    if value.is_finite() && range.contains(&value) {
        Ok(value)
    } else {
        Err(format!(
            "{flag}: expected {expected}, got {}",
            daq_core::check::readable(value)
        ))
    }
}

/// The range of a flag's seconds: above 0, at most `max` (inclusive).
pub fn above_zero(max: f64) -> (std::ops::Bound<f64>, std::ops::Bound<f64>) {
    (
        std::ops::Bound::Excluded(0.0),
        std::ops::Bound::Included(max),
    )
}

/// The seconds given to `flag` as a `Duration`: above 0 and at most
/// [`SECONDS_MAX`], or one message naming the flag (see [`number_in`]).
pub fn seconds(flag: &str, value: f64) -> Result<std::time::Duration, String> {
    let s = number_in(
        flag,
        value,
        above_zero(SECONDS_MAX),
        "seconds above 0 and at most a year",
    )?;
    Ok(std::time::Duration::from_secs_f64(s))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_out_of_range_or_not_finite_are_refused_by_flag() {
        for bad in [f64::NAN, f64::INFINITY, -1.0, 0.0, 1e300] {
            let e = seconds("--duration", bad).unwrap_err();
            assert!(
                e.starts_with("--duration: expected seconds above 0 and at most a year, got "),
                "{e}"
            );
        }
        assert_eq!(seconds("--duration", 1.5).unwrap().as_millis(), 1500);
        assert_eq!(seconds("--duration", 1e-300).unwrap().as_nanos(), 0);
        assert_eq!(number_in("--p", 1.0, 0.0..=1.0, "p").unwrap(), 1.0);
        assert!(number_in("--p", 1.5, 0.0..=1.0, "p").is_err());
    }
}
