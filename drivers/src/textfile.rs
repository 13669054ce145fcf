//! Reading the small text files the configuration names (a calibration, a
//! torque profile, the configuration itself) so that no file can hold or
//! exhaust the reader: only a regular file, of a bounded size.

use std::io::Read;
use std::path::Path;

fn not_regular(kind: &str) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::InvalidInput,
        format!("{kind}, not a regular file"),
    )
}

fn check_regular(meta: &std::fs::Metadata, limit: u64) -> std::io::Result<()> {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    let kind = if t.is_file() {
        None
    } else if t.is_dir() {
        Some("a directory")
    } else if t.is_fifo() {
        Some("a FIFO")
    } else if t.is_char_device() {
        Some("a character device")
    } else if t.is_block_device() {
        Some("a block device")
    } else if t.is_socket() {
        Some("a socket")
    } else {
        Some("not a file")
    };
    if let Some(kind) = kind {
        return Err(not_regular(kind));
    }
    if meta.len() > limit {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "{} bytes, more than the {limit} a file of this kind may have",
                meta.len()
            ),
        ));
    }
    Ok(())
}

/// Reads a text file of at most `limit` bytes, refusing anything but a
/// regular file (a FIFO, a device such as /dev/zero, a directory) before it
/// is opened. It is opened non-blocking, so that a FIFO put in its place
/// meanwhile cannot hold the caller, then checked again by the opened
/// descriptor's fstat, and read through a bounded reader.
///
/// ```
/// let e = drivers::textfile::read(std::path::Path::new("/dev/zero"), 1 << 20).unwrap_err();
/// assert_eq!(e.to_string(), "a character device, not a regular file");
/// ```
pub fn read(path: &Path, limit: u64) -> std::io::Result<String> {
    use std::os::unix::fs::OpenOptionsExt;
    check_regular(&std::fs::metadata(path)?, limit)?;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)?;
    check_regular(&file.metadata()?, limit)?;
    let mut bytes = Vec::new();
    file.take(limit + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("grew beyond {limit} bytes while it was read"),
        ));
    }
    String::from_utf8(bytes).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        )
    })
}
