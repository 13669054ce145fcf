//! Files written whole or not at all: each is written under a temporary
//! name beside its own (`.NAME.part`) and renamed when complete, and an
//! interrupt (SIGINT, SIGTERM) is only noted, for the program to stop at
//! its next file boundary: it finishes the file it is writing or removes
//! the partial one, never leaves a truncated or empty file under a name
//! the user reads.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The name a file is written under before it is renamed to `path`:
/// `.NAME.part` beside it.
pub fn partial_name(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "file".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.part"))
}

/// Moves the complete file written at [`partial_name`]`(path)` to `path`
/// (replacing what was there); on failure the partial file is removed.
pub fn commit(path: &Path) -> std::io::Result<()> {
    let part = partial_name(path);
    std::fs::rename(&part, path).inspect_err(|_| {
        let _ = std::fs::remove_file(&part);
    })
}

/// Removes the partial file of `path`, if there is one (an interrupted
/// write, or one a killed run left).
pub fn discard(path: &Path) {
    let _ = std::fs::remove_file(partial_name(path));
}

/// Creates the partial file of `path` ([`partial_name`]) to write: always
/// a new file (`O_EXCL`), so a link planted at that name is not followed
/// and a file already there is neither written nor removed: it is named in
/// the error, for the user to look at and remove.
pub fn create_part(path: &Path) -> Result<std::fs::File, String> {
    let part = partial_name(path);
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&part)
        .map_err(|e| {
            if e.kind() == std::io::ErrorKind::AlreadyExists {
                format!(
                    "{}: cannot write: its temporary name {} exists (left by an interrupted run, or not this program's); it is kept: remove it and run again",
                    path.display(),
                    part.display()
                )
            } else {
                format!("{}: cannot create: {e}", path.display())
            }
        })
}

/// Writes `bytes` to `path` whole: to a new partial file
/// ([`create_part`]), then renamed.
pub fn write(path: &Path, bytes: impl AsRef<[u8]>) -> Result<(), String> {
    use std::io::Write;
    let mut file = create_part(path)?;
    file.write_all(bytes.as_ref()).map_err(|e| {
        discard(path);
        format!("{}: cannot write: {e}", path.display())
    })?;
    drop(file);
    commit(path).map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

/// SIGINT and SIGTERM noted, not acted on: the program asks
/// [`Interrupt::signal`] between files.
#[derive(Debug, Clone)]
pub struct Interrupt {
    int: Arc<AtomicBool>,
    term: Arc<AtomicBool>,
}

impl Interrupt {
    /// Takes SIGINT and SIGTERM from their default (ending the process at
    /// once) to a flag each.
    pub fn install() -> Result<Self, String> {
        let this = Self {
            int: Arc::new(AtomicBool::new(false)),
            term: Arc::new(AtomicBool::new(false)),
        };
        for (signal, flag) in [
            (signal_hook::consts::SIGINT, &this.int),
            (signal_hook::consts::SIGTERM, &this.term),
        ] {
            signal_hook::flag::register(signal, Arc::clone(flag))
                .map_err(|e| format!("cannot handle signals: {e}"))?;
        }
        Ok(this)
    }

    /// The signal that came, if one did: its name and the exit code that
    /// says it (128 + its number: 130 for SIGINT, 143 for SIGTERM).
    pub fn signal(&self) -> Option<(&'static str, u8)> {
        if self.int.load(Ordering::Relaxed) {
            Some(("SIGINT", 130))
        } else if self.term.load(Ordering::Relaxed) {
            Some(("SIGTERM", 143))
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_is_under_its_name_only_once_whole() {
        let dir = std::env::temp_dir().join(format!("whole-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("summary.json");
        // A file at the temporary name (an interrupted run's, or anyone's)
        // is named and kept, never written over or removed.
        std::fs::write(partial_name(&path), b"{\"half").unwrap();
        let e = write(&path, b"{}").unwrap_err();
        assert!(
            e.contains("its temporary name") && e.contains("is kept"),
            "{e}"
        );
        assert_eq!(std::fs::read(partial_name(&path)).unwrap(), b"{\"half");
        assert!(!path.exists());
        std::fs::remove_file(partial_name(&path)).unwrap();
        write(&path, b"{}").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"{}");
        assert!(!partial_name(&path).exists());
        let taken = dir.join("taken");
        std::fs::create_dir_all(taken.join("inside")).unwrap();
        let e = write(&taken, b"x").unwrap_err();
        assert!(
            e.starts_with(&format!("{}: cannot write: ", taken.display())),
            "{e}"
        );
        assert!(!partial_name(&taken).exists());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
