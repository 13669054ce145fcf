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
