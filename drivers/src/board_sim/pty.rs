//! The emulator's end of the wire: a pseudo-terminal whose slave side the
//! daemon opens as it would the board's USB serial port, and an optional
//! stable link to it (as udev makes `/dev/serial/by-id/...`).

use std::os::fd::{AsRawFd, RawFd};
use std::path::{Path, PathBuf};

use serialport::{SerialPort, TTYPort};

use super::BoardSimError;
use crate::fdio;

/// A pty pair. The emulator keeps the slave open as well: a master whose
/// slave nobody holds reads as hung up, and the emulator must outlive any
/// one daemon.
pub(crate) struct Pty {
    master: TTYPort,
    _slave: TTYPort,
    path: PathBuf,
    link: Option<PathBuf>,
}

impl Pty {
    /// Opens a pty; points `link` at its slave (replacing an older link
    /// atomically, as a re-plugged board's by-id link is).
    pub(crate) fn open(link: Option<&Path>) -> Result<Self, BoardSimError> {
        let (master, slave) =
            TTYPort::pair().map_err(|e| BoardSimError::Pty(format!("cannot open a pty: {e}")))?;
        let path = PathBuf::from(
            slave
                .name()
                .ok_or_else(|| BoardSimError::Pty("the pty has no slave path".into()))?,
        );
        fdio::set_nonblocking(master.as_raw_fd())
            .map_err(|e| BoardSimError::Pty(format!("cannot set the pty non-blocking: {e}")))?;
        if let Some(link) = link {
            let tmp = link.with_extension("daq-board-sim.tmp");
            for path in [link, tmp.as_path()] {
                check_link(path).map_err(|reason| BoardSimError::Link {
                    link: path.to_path_buf(),
                    reason,
                })?;
            }
            let _ = std::fs::remove_file(&tmp);
            std::os::unix::fs::symlink(&path, &tmp)
                .and_then(|()| std::fs::rename(&tmp, link))
                .map_err(|e| BoardSimError::Link {
                    link: link.to_path_buf(),
                    reason: e.to_string(),
                })?;
        }
        Ok(Self {
            master,
            _slave: slave,
            path,
            link: link.map(Path::to_path_buf),
        })
    }

    /// The master's descriptor (non-blocking).
    pub(crate) fn fd(&self) -> RawFd {
        self.master.as_raw_fd()
    }

    /// The slave's path.
    pub(crate) fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for Pty {
    /// An unplugged board's link disappears: remove ours if it still points
    /// at this pty.
    fn drop(&mut self) {
        if let Some(link) = &self.link
            && std::fs::read_link(link).is_ok_and(|target| target == self.path)
        {
            let _ = std::fs::remove_file(link);
        }
    }
}

/// Whether the emulator may (re)place its link at `path`: nothing is there,
/// or a dangling symbolic link to a pty (`/dev/pts/...`, as an emulator
/// that was killed left it). A link to a pty that exists is a running
/// emulator's (or its pty now serves another program): refused, as is
/// anything else (a file, a folder, another link), which is the user's.
pub fn check_link(path: &Path) -> Result<(), String> {
    match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(format!("cannot look at it: {e}")),
        Ok(m) if m.file_type().is_symlink() => match std::fs::read_link(path) {
            Ok(target) if target.starts_with("/dev/pts/") && target.exists() => Err(format!(
                "is the link of a running daq-board-sim (to {}, a pty in use); stop that one first, or give another path",
                target.display()
            )),
            Ok(target) if target.starts_with("/dev/pts/") => Ok(()),
            Ok(target) => Err(format!(
                "exists and is a link to {}, not one daq-board-sim made (a link to a pty, /dev/pts/N); it is kept",
                target.display()
            )),
            Err(e) => Err(format!("cannot read the link: {e}")),
        },
        Ok(m) => Err(format!(
            "exists and is {}, not a link daq-board-sim made (a link to a pty, /dev/pts/N); it is kept",
            if m.is_dir() {
                "a folder"
            } else if m.is_file() {
                "a regular file"
            } else {
                "a special file"
            }
        )),
    }
}
