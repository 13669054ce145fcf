//! A record that shrinks while it is mapped (another process truncates or
//! rewrites it): reading a page past its new end raises SIGBUS, which would
//! end the reader with "Bus error" and nothing else. While a record is
//! mapped, its range and a message naming it are registered here; a SIGBUS
//! inside a registered range writes that message and ends the process with
//! exit status 1 (write(2) and _exit(2) only: async-signal-safe), after
//! removing the output half written from it, if one is registered
//! (unlink(2), async-signal-safe too). A SIGBUS anywhere else goes to the
//! handler there was before (Rust's own stack guard), or to the default
//! action.
//!
//! Why a handler and not reads into bounded buffers: the scanner hands out
//! messages that borrow the mapped bytes, so a record of gigabytes is read
//! without copying it; reading it whole instead would take its size in
//! memory, and a buffered scanner would be a rewrite of every check it
//! makes. The handler changes none of that.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicUsize, Ordering};

/// How many records can be mapped at once with a message (more are still
/// read; a shrink of one of those ends the process by the default action).
const SLOTS: usize = 16;

struct Slot {
    used: AtomicBool,
    start: AtomicUsize,
    end: AtomicUsize,
    message: AtomicPtr<u8>,
    message_len: AtomicUsize,
}

static REGISTERED: [Slot; SLOTS] = [const {
    Slot {
        used: AtomicBool::new(false),
        start: AtomicUsize::new(0),
        end: AtomicUsize::new(0),
        message: AtomicPtr::new(std::ptr::null_mut()),
        message_len: AtomicUsize::new(0),
    }
}; SLOTS];

/// The SIGBUS action before ours.
static PREVIOUS: OnceLock<libc::sigaction> = OnceLock::new();

/// A file that a shrink would leave half written (recover's output), as a
/// NUL-terminated path, or null: the handler removes it before it exits.
static PARTIAL: AtomicPtr<libc::c_char> = AtomicPtr::new(std::ptr::null_mut());

/// While it lives, a shrink of a registered record also removes `path`.
pub(crate) struct Partial;

/// Has the handler remove `path` too (the output being written from a
/// record), until the returned [`Partial`] drops.
pub(crate) fn remove_if_shrunk(path: &std::path::Path) -> Partial {
    use std::os::unix::ffi::OsStrExt;
    if let Ok(c) = std::ffi::CString::new(path.as_os_str().as_bytes()) {
        free(PARTIAL.swap(c.into_raw(), Ordering::AcqRel));
    }
    Partial
}

impl Drop for Partial {
    fn drop(&mut self) {
        free(PARTIAL.swap(std::ptr::null_mut(), Ordering::AcqRel));
    }
}

fn free(path: *mut libc::c_char) {
    if !path.is_null() {
        // SAFETY: every pointer stored in PARTIAL came from
        // CString::into_raw, and was swapped out here once.
        drop(unsafe { std::ffi::CString::from_raw(path) });
    }
}

/// A record's map, registered: dropping it ends the registration, then
/// unmaps.
pub(crate) struct Guarded {
    slot: Option<usize>,
    map: memmap2::Mmap,
}

impl std::ops::Deref for Guarded {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        &self.map
    }
}

/// Registers `map` (a record's) with the line to write if it shrinks:
/// `PROGRAM: FILE: it shrank while being read ...`.
pub(crate) fn guard(map: memmap2::Mmap, path: &std::path::Path) -> Guarded {
    static INSTALL: std::sync::Once = std::sync::Once::new();
    INSTALL.call_once(install);
    let program = std::env::args_os()
        .next()
        .map(std::path::PathBuf::from)
        .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| "daq".into());
    let message = format!(
        "{program}: {}: it shrank while being read (another process truncated or rewrote it); read it again once nothing writes it\n",
        path.display()
    );
    let Some(slot) = REGISTERED.iter().position(|s| {
        s.used
            .compare_exchange(false, true, Ordering::AcqRel, Ordering::Relaxed)
            .is_ok()
    }) else {
        return Guarded { slot: None, map };
    };
    let s = &REGISTERED[slot];
    let message = Box::<[u8]>::from(message.into_bytes());
    s.message_len.store(message.len(), Ordering::Release);
    s.message
        .store(Box::into_raw(message).cast::<u8>(), Ordering::Release);
    let start = map.as_ptr() as usize;
    s.end.store(start + map.len(), Ordering::Release);
    s.start.store(start, Ordering::Release);
    Guarded {
        slot: Some(slot),
        map,
    }
}

impl Drop for Guarded {
    fn drop(&mut self) {
        let Some(slot) = self.slot else {
            return;
        };
        let s = &REGISTERED[slot];
        s.start.store(0, Ordering::Release);
        s.end.store(0, Ordering::Release);
        let message = s.message.swap(std::ptr::null_mut(), Ordering::AcqRel);
        let len = s.message_len.load(Ordering::Acquire);
        if !message.is_null() {
            // SAFETY: the pointer came from Box::into_raw of a boxed slice of
            // `len` bytes in `guard`, and was swapped out here once.
            drop(unsafe { Box::from_raw(std::ptr::slice_from_raw_parts_mut(message, len)) });
        }
        s.used.store(false, Ordering::Release);
    }
}

fn install() {
    // SAFETY: a zeroed sigaction is valid (no handler, no flags, an empty
    // mask); the handler below is async-signal-safe.
    unsafe {
        let mut action: libc::sigaction = std::mem::zeroed();
        action.sa_sigaction = on_sigbus as *const () as usize;
        action.sa_flags = libc::SA_SIGINFO | libc::SA_ONSTACK;
        libc::sigemptyset(&mut action.sa_mask);
        let mut previous: libc::sigaction = std::mem::zeroed();
        if libc::sigaction(libc::SIGBUS, &action, &mut previous) == 0 {
            let _ = PREVIOUS.set(previous);
        }
    }
}

extern "C" fn on_sigbus(
    signal: libc::c_int,
    info: *mut libc::siginfo_t,
    context: *mut libc::c_void,
) {
    // SAFETY: the kernel passes a valid siginfo for an SA_SIGINFO handler.
    let address = unsafe { (*info).si_addr() } as usize;
    for s in &REGISTERED {
        let start = s.start.load(Ordering::Acquire);
        if start != 0 && address >= start && address < s.end.load(Ordering::Acquire) {
            let message = s.message.load(Ordering::Acquire);
            let partial = PARTIAL.load(Ordering::Acquire);
            // SAFETY: unlink(2), write(2) and _exit(2) are
            // async-signal-safe; the message lives while its range is
            // registered, the path while it is in PARTIAL.
            unsafe {
                if !partial.is_null() {
                    libc::unlink(partial);
                }
                if !message.is_null() {
                    libc::write(2, message.cast(), s.message_len.load(Ordering::Acquire));
                }
                libc::_exit(1);
            }
        }
    }
    // Not a record's page: the handler there was before, or the default
    // action (the faulting access runs again and ends the process).
    match PREVIOUS.get() {
        Some(p) if p.sa_sigaction > libc::SIG_IGN && p.sa_flags & libc::SA_SIGINFO != 0 => {
            // SAFETY: an SA_SIGINFO handler takes these three arguments.
            let handler: extern "C" fn(libc::c_int, *mut libc::siginfo_t, *mut libc::c_void) =
                unsafe { std::mem::transmute(p.sa_sigaction) };
            handler(signal, info, context);
        }
        Some(p) if p.sa_sigaction > libc::SIG_IGN => {
            // SAFETY: a plain handler takes the signal number.
            let handler: extern "C" fn(libc::c_int) =
                unsafe { std::mem::transmute(p.sa_sigaction) };
            handler(signal);
        }
        _ => {
            // SAFETY: signal(2) to the default action is async-signal-safe.
            unsafe { libc::signal(libc::SIGBUS, libc::SIG_DFL) };
        }
    }
}
