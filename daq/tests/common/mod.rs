//! Helpers that several of daq's integration tests share (each test binary
//! uses some of them, so the others are unused there).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// A small tmpfs mounted on a folder of its own, to fill: unmounted and
/// its folder removed when dropped, however the test ends.
pub struct SmallTmpfs(PathBuf);

impl SmallTmpfs {
    /// A tmpfs of `size` (mount's `size=`, e.g. `64k`) on a new folder
    /// `name` (made unique by this process's id) in the temporary folder.
    /// Needs root: the tests that use it are `#[ignore]`d with the reason
    /// and named `as_root_...`; run otherwise, they fail naming it.
    pub fn mount(name: &str, size: &str) -> Self {
        // SAFETY: geteuid cannot fail.
        assert!(
            unsafe { libc::geteuid() } == 0,
            "mounting a small tmpfs needs root: run this test as root (.ci/run does)"
        );
        let dir = std::env::temp_dir().join(format!("{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mounted = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&dir)
            .status();
        if !mounted.as_ref().is_ok_and(|st| st.success()) {
            let _ = std::fs::remove_dir(&dir);
            panic!("mount -t tmpfs on {} failed: {mounted:?}", dir.display());
        }
        Self(dir)
    }

    /// Where it is mounted.
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for SmallTmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
        let _ = std::fs::remove_dir(&self.0);
    }
}

/// Runs `command` with its standard output a pipe closed at once, as `|
/// head -1` closes it, and requires that it did not panic (exit 101).
pub fn ends_quietly_on_a_closed_pipe(command: &mut Command) {
    let mut child = command
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_ne!(out.status.code(), Some(101), "{command:?}: {stderr}");
    assert!(!stderr.contains("panicked"), "{command:?}: {stderr}");
}

/// Ends a child a test started as an operator would: SIGTERM, so that a
/// daqd removes its stop socket from the iceoryx2 root (SIGKILL leaves it
/// behind), then SIGKILL if it has not ended within 10 s; and reaps it.
pub fn end_child(child: &mut std::process::Child) {
    // SAFETY: kill(2) on the pid of our own child, not yet reaped.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    while matches!(child.try_wait(), Ok(None)) && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
}
