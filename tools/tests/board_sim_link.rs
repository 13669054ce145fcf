//! `daq-board-sim --link PATH` replaces only a link of its own: a path
//! that holds anything else (a user's file, a folder, a link elsewhere) is
//! refused by name with exit 2 and kept as it was (issue 25).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("daq-link-{}-{name}", std::process::id()))
}

fn board_sim(link: &Path, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_daq-board-sim"))
        .arg("--link")
        .arg(link)
        .args(extra)
        .output()
        .unwrap()
}

/// Exit 2, one line naming `--link` and the path, and what it holds.
fn assert_refused(out: &Output, link: &Path, holds: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    let start = format!(
        "daq-board-sim: --link {}: exists and is {holds}",
        link.display()
    );
    assert!(err.starts_with(&start), "expected `{start}...`, got {err}");
    assert!(out.stdout.is_empty(), "nothing served: {:?}", out.stdout);
}

#[test]
fn an_existing_regular_file_is_refused_and_kept() {
    let file = temp("notes.txt");
    std::fs::write(&file, "the lab's notes\n").unwrap();
    let out = board_sim(&file, &["--duration", "0.1"]);
    assert_refused(&out, &file, "a regular file");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "the lab's notes\n");
    std::fs::remove_file(&file).unwrap();
}

#[test]
fn a_folder_and_a_link_elsewhere_are_refused_and_kept() {
    let dir = temp("dir");
    std::fs::create_dir_all(&dir).unwrap();
    assert_refused(&board_sim(&dir, &["--duration", "0.1"]), &dir, "a folder");
    assert!(dir.is_dir());
    let target = temp("target.txt");
    std::fs::write(&target, "kept\n").unwrap();
    let link = temp("elsewhere");
    let _ = std::fs::remove_file(&link);
    std::os::unix::fs::symlink(&target, &link).unwrap();
    assert_refused(
        &board_sim(&link, &["--duration", "0.1"]),
        &link,
        "a link to",
    );
    assert_eq!(std::fs::read_link(&link).unwrap(), target);
    assert_eq!(std::fs::read_to_string(&target).unwrap(), "kept\n");
    for p in [&link, &target] {
        std::fs::remove_file(p).unwrap();
    }
    std::fs::remove_dir(&dir).unwrap();
}

#[test]
fn a_stale_link_of_an_earlier_emulator_is_replaced_and_removed_at_exit() {
    let link = temp("stale");
    let _ = std::fs::remove_file(&link);
    std::os::unix::fs::symlink("/dev/pts/999999", &link).unwrap();
    let out = board_sim(&link, &["--duration", "0.2", "--quiet"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains(&format!("(link {})", link.display())),
        "served on the link: {stdout}"
    );
    assert!(
        std::fs::symlink_metadata(&link).is_err(),
        "the emulator's own link is gone at exit"
    );
}

#[test]
fn the_link_of_a_running_emulator_is_refused_and_kept() {
    let link = temp("running");
    let _ = std::fs::remove_file(&link);
    let mut first = Command::new(env!("CARGO_BIN_EXE_daq-board-sim"))
        .arg("--link")
        .arg(&link)
        .args(["--duration", "600", "--quiet"])
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let pty = loop {
        if let Ok(target) = std::fs::read_link(&link) {
            break target;
        }
        assert!(
            first.try_wait().unwrap().is_none(),
            "the first emulator ended"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    let out = board_sim(&link, &["--duration", "0.1"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    assert!(
        err.starts_with(&format!(
            "daq-board-sim: --link {}: is the link of a running daq-board-sim (to {}",
            link.display(),
            pty.display()
        )),
        "{err}"
    );
    assert_eq!(
        std::fs::read_link(&link).unwrap(),
        pty,
        "the first's link kept"
    );
    // SAFETY: kill(2) of our own child, by its id.
    unsafe { libc::kill(first.id() as i32, libc::SIGTERM) };
    assert!(first.wait().unwrap().success());
    assert!(
        std::fs::symlink_metadata(&link).is_err(),
        "removed by its owner"
    );
}
