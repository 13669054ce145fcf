//! `daq-log record` names the files it writes: with `--keep-total` alone
//! the record is split-named (`stem-0000.mcap`), and the start message says
//! that name, not the one given; a `--report-json` it could not write is
//! refused before it records.

use std::path::PathBuf;
use std::process::Command;

#[test]
fn keep_total_without_a_split_names_the_file_it_writes() {
    let dir = std::env::temp_dir().join(format!("daq-log-naming-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let given: PathBuf = dir.join("z.mcap");
    let written = dir.join("z-0000.mcap");
    // No daemon on this prefix: it records nothing and says so (exit 1),
    // but first says where it records.
    let prefix = format!("naming-{}/", std::process::id());
    let out = Command::new(env!("CARGO_BIN_EXE_daq-log"))
        .args(["record", "--keep-total", "10G", "--duration", "1s"])
        .args(["--ipc-prefix", &prefix])
        .arg(&given)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stderr}");
    assert!(
        stderr.contains(&format!(
            "daq-log: recording {prefix} to {}\n",
            written.display()
        )),
        "the start message names another file than the one written: {stderr}"
    );
    assert!(!given.exists(), "z.mcap was written");
    // Nothing recorded: no bytes per tick of no tick.
    assert!(
        stderr.contains("daq-log: 0 ticks, 0 health, 0 events; 0 gaps (0 ticks missing); ")
            && !stderr.contains("per tick"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_report_it_cannot_write_is_refused_before_it_records() {
    let dir = std::env::temp_dir().join(format!("daq-log-report-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let report = dir.join("no-such-folder").join("r.json");
    let record = dir.join("r.mcap");
    let out = Command::new(env!("CARGO_BIN_EXE_daq-log"))
        .args(["record", "--duration", "1s", "--report-json"])
        .arg(&report)
        .args(["--ipc-prefix", &format!("report-{}/", std::process::id())])
        .arg(&record)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert_eq!(
        stderr.trim_end(),
        format!(
            "daq-log: --report-json {}: cannot write: No such file or directory (os error 2)",
            report.display()
        ),
        "refused at once, before waiting for a daemon"
    );
    assert!(!record.exists());
    let _ = std::fs::remove_dir_all(&dir);
}
