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

/// The line a program that subscribes to the daemon prints before it
/// waits (on standard error): the services' prefix and the iceoryx2 root,
/// which must both be the daemon's (docs/ipc.md, N1 and N2).
pub fn waiting_on(program: &str, ipc: &daq_ipc::IpcConfig) -> String {
    format!(
        "{program}: waiting for daqd on prefix {} (iceoryx2 root {})",
        ipc.prefix_dir(),
        daq_ipc::stop::root_dir(ipc).display()
    )
}

/// Opens (creating it if need be, keeping what it holds) the file a
/// program writes only at its end, a summary or a report, so that one it
/// could not write is known at its start, not after the run.
pub fn check_writable(path: &std::path::Path) -> std::io::Result<()> {
    std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map(drop)
}
