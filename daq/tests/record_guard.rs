//! `daqd --record` as a user meets it after a crash: a second run onto the
//! same path does not destroy the first record, and a record is readable by
//! its user and group only.

use std::os::unix::fs::PermissionsExt;
use std::process::Command;

fn record(path: &std::path::Path, prefix: &str) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_daqd"))
        .args(["--pacing", "lockstep", "--duration", "0.5", "--quiet"])
        .args(["--ipc-prefix", prefix, "--record"])
        .arg(path)
        .output()
        .unwrap()
}

#[test]
fn a_second_record_onto_the_same_path_is_refused_and_the_first_kept() {
    let path = std::env::temp_dir().join(format!("guard-{}.mcap", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let prefix = format!("guard-{}/", std::process::id());
    let first = record(&path, &prefix);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let bytes = std::fs::read(&path).unwrap();
    let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
    eprintln!("first record: {} bytes, mode {mode:o}", bytes.len());
    assert_eq!(
        mode & 0o007,
        0,
        "a record is not for every user: mode {mode:o}"
    );
    let second = record(&path, &prefix);
    let stderr = String::from_utf8_lossy(&second.stderr);
    eprintln!("second run: {:?}: {stderr}", second.status.code());
    assert!(!second.status.success());
    assert!(stderr.contains("a record is never overwritten"), "{stderr}");
    assert_eq!(
        std::fs::read(&path).unwrap(),
        bytes,
        "the first record changed"
    );
    let _ = std::fs::remove_file(&path);
}
