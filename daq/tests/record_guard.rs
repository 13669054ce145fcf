//! `daqd --record` as a user meets it after a crash: a second run onto the
//! same path does not destroy the first record, and a record is readable by
//! its user and group only.

mod common;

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

#[test]
#[ignore = "needs root (a small tmpfs to fill): .ci/run runs it as root, cargo test -- --ignored as_root"]
fn as_root_a_record_onto_a_full_disk_says_enospc_while_running_and_still_writes_the_summary() {
    let disk = common::SmallTmpfs::mount("guard-full", "64k");
    let dir = disk.path().to_path_buf();
    let summary = std::env::temp_dir().join(format!("guard-{}-full.json", std::process::id()));
    let out = Command::new(env!("CARGO_BIN_EXE_daqd"))
        .args(["--duration", "3", "--ipc-prefix"])
        .arg(format!("guard-{}-full/", std::process::id()))
        .arg("--record")
        .arg(dir.join("r.mcap"))
        .arg("--summary-json")
        .arg(&summary)
        .output()
        .unwrap();
    drop(disk);
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stderr}");
    assert_eq!(
        out.status.code(),
        Some(1),
        "a failed record is a failed run"
    );
    // While running: its own line, and the status lines after it.
    let failed_at = stderr
        .find("RECORDING FAILED: No space left on device (os error 28)")
        .expect("the failure named while running");
    let summary_at = stderr.find("ticks (timer pacing)").expect("the summary");
    assert!(failed_at < summary_at);
    assert!(
        stderr[failed_at..summary_at]
            .lines()
            .any(|l| l.starts_with("t=") && l.ends_with(" RECORDING FAILED")),
        "no status line says so"
    );
    // What the record holds and lacks, the ticks after the failure
    // counted: the daemon knows its own last tick.
    assert!(stderr[summary_at..].contains("daqd: recorded "), "{stderr}");
    let lacks = stderr[summary_at..]
        .lines()
        .find(|l| l.starts_with("daqd: record lacks "))
        .expect("what the record lacks");
    assert!(
        lacks.contains(" after it failed: ") && lacks.contains("No space left on device"),
        "{lacks}"
    );
    let json = std::fs::read_to_string(&summary).expect("the summary JSON, written anyway");
    let _ = std::fs::remove_file(&summary);
    assert!(json.contains("os error 28"), "{json}");
    assert!(json.contains("\"output_off\": true"), "{json}");
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let record = &v["record"];
    assert!(
        record["failed"]
            .as_str()
            .is_some_and(|f| f.contains("os error 28")),
        "{json}"
    );
    let (published, last) = (v["published"].as_u64(), record["last_seq"].as_u64());
    assert_eq!(record["daemon_last_seq"].as_u64(), published, "{json}");
    assert!(
        published > last.or(Some(0)),
        "the ticks after the failure are lacking: {json}"
    );
}

#[test]
#[ignore = "needs root (a small tmpfs to fill): .ci/run runs it as root, cargo test -- --ignored as_root"]
fn as_root_a_summary_json_on_a_full_disk_is_named_with_enospc_and_the_run_fails() {
    let disk = common::SmallTmpfs::mount("guard-fullsum", "4k");
    let dir = disk.path().to_path_buf();
    // The disk's one block taken: the summary file can be created, not
    // written.
    let filler = std::fs::write(dir.join("filler"), vec![0; 64 << 10]);
    let summary = dir.join("s.json");
    let out = Command::new(env!("CARGO_BIN_EXE_daqd"))
        .args(["--duration", "0.5", "--quiet", "--ipc-prefix"])
        .arg(format!("guard-{}-fullsum/", std::process::id()))
        .arg("--summary-json")
        .arg(&summary)
        .output()
        .unwrap();
    let left = std::fs::metadata(&summary).map(|m| m.len());
    drop(disk);
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{filler:?}; {stderr}");
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    let line = stderr
        .lines()
        .find(|l| l.contains("cannot write the summary"))
        .expect("the summary's failure said");
    assert_eq!(
        line,
        format!(
            "daqd: {}: cannot write the summary: No space left on device (os error 28); the file is left empty or cut short: it holds no summary",
            summary.display()
        )
    );
    eprintln!("left: {left:?} bytes");
}

#[test]
fn a_daemon_refused_at_start_leaves_no_record_behind() {
    use std::process::Stdio;
    let prefix = format!("guard-{}-twice/", std::process::id());
    let mut first = Command::new(env!("CARGO_BIN_EXE_daqd"))
        .args(["--duration", "30", "--quiet", "--ipc-prefix", &prefix])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let path = std::env::temp_dir().join(format!("guard-{}-second.mcap", std::process::id()));
    let _ = std::fs::remove_file(&path);
    // The first has claimed the prefix once it serves its stop socket (it
    // creates its publisher before the socket). Started before that, the
    // second could claim it first (two starts race on a machine with CPUs
    // to spare) and the first would be the one refused.
    let socket = daq_ipc::stop::socket_path(&daq_ipc::IpcConfig {
        prefix: prefix.clone(),
        ..daq_ipc::IpcConfig::default()
    });
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    while std::os::unix::net::UnixStream::connect(&socket).is_err() {
        if let Ok(Some(status)) = first.try_wait() {
            panic!("the first daqd ended before it served: {status}");
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the first daqd never served"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    // The second daqd on the prefix is refused ("already has its
    // publisher").
    let out = Command::new(env!("CARGO_BIN_EXE_daqd"))
        .args([
            "--duration",
            "1",
            "--quiet",
            "--ipc-prefix",
            &prefix,
            "--record",
        ])
        .arg(&path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{:?}: {stderr}", out.status.code());
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains("already has its publisher"), "{stderr}");
    assert!(!path.exists(), "a refused daemon left {}", path.display());
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(first.id() as i32, libc::SIGTERM) };
    assert!(first.wait().unwrap().success());
}
