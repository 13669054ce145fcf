//! Records hold every tick or say exactly what they lack, tried with the
//! `daqd` and `daq-log` binaries: a lockstep record (the daemon's own
//! recorder, and daq-log waited for) holds every sample; a recorder that is
//! stopped for two seconds in a timer-paced run reports the ticks it lost,
//! and one that joins late and leaves early says how many it missed at
//! either end.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use daq_record::{RecordReport, read_recording};

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("loss-{}-{name}", std::process::id()))
}

fn daq_log() -> Command {
    let daqd = PathBuf::from(env!("CARGO_BIN_EXE_daqd"));
    let log = daqd.with_file_name("daq-log");
    assert!(
        log.exists(),
        "{} is not built (cargo test --workspace builds it)",
        log.display()
    );
    Command::new(log)
}

/// `daq-log record` on `prefix` into `path`, its report to `json`, with
/// `extra` options; its standard error piped.
fn spawn_logger(prefix: &str, extra: &[&str], json: &Path, path: &Path) -> Logger {
    Logger(Some(
        daq_log()
            .args(["record", "--ipc-prefix", prefix])
            .args(extra)
            .arg("--report-json")
            .arg(json)
            .arg(path)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    ))
}

/// A running daq-log, killed if the test ends before it did (a failed
/// assertion would otherwise leave it running, holding the test's output
/// open).
struct Logger(Option<std::process::Child>);

impl Logger {
    /// Waits for its end and takes what it wrote.
    fn finish(mut self) -> std::process::Output {
        self.0.take().unwrap().wait_with_output().unwrap()
    }
}

impl std::ops::Deref for Logger {
    type Target = std::process::Child;
    fn deref(&self) -> &Self::Target {
        self.0.as_ref().unwrap()
    }
}

impl std::ops::DerefMut for Logger {
    fn deref_mut(&mut self) -> &mut Self::Target {
        self.0.as_mut().unwrap()
    }
}

impl Drop for Logger {
    fn drop(&mut self) {
        if let Some(child) = &mut self.0 {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// Every sequence number from 1 to `last`, once, in order.
fn assert_every_tick(path: &Path, last: u64) {
    let rec = read_recording(path, false).unwrap();
    let seqs: Vec<u64> = rec.states.iter().map(|s| s.seq).collect();
    eprintln!(
        "{}: {} ticks, seq {:?}..{:?}",
        path.display(),
        seqs.len(),
        seqs.first(),
        seqs.last()
    );
    assert_eq!(seqs.len() as u64, last, "ticks in the record");
    assert!(
        seqs.iter().zip(1..).all(|(s, i)| *s == i),
        "the ticks are not 1..={last} in order"
    );
}

fn report(path: &Path) -> RecordReport {
    let text = std::fs::read_to_string(path).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    RecordReport {
        states: v["states"].as_u64().unwrap(),
        gaps: v["gaps"].as_u64().unwrap(),
        missing: v["missing"].as_u64().unwrap(),
        first_seq: v["first_seq"].as_u64(),
        last_seq: v["last_seq"].as_u64(),
        daemon_last_seq: v["daemon_last_seq"].as_u64(),
        ..RecordReport::default()
    }
}

#[test]
fn a_lockstep_record_of_20_s_holds_every_one_of_its_20001_samples() {
    let path = temp("lockstep.mcap");
    let summary = temp("lockstep.json");
    let out = Command::new(env!("CARGO_BIN_EXE_daqd"))
        .args(["--pacing", "lockstep", "--duration", "20", "--quiet"])
        .args(["--ipc-prefix", &format!("loss-{}-own/", std::process::id())])
        .arg("--record")
        .arg(&path)
        .arg("--summary-json")
        .arg(&summary)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stderr}");
    assert!(out.status.success());
    assert!(stderr.contains("record lacks 0 ticks"), "{stderr}");
    assert_every_tick(&path, 20_001);
    let _ = std::fs::remove_file(&path);
    let _ = std::fs::remove_file(&summary);
}

#[test]
fn daq_log_waited_for_by_a_lockstep_daemon_holds_every_sample() {
    let prefix = format!("loss-{}-ext/", std::process::id());
    let path = temp("external.mcap");
    let json = temp("external.json");
    let daemon = Command::new(env!("CARGO_BIN_EXE_daqd"))
        .args(["--pacing", "lockstep", "--duration", "20", "--quiet"])
        .args(["--wait-for-subscribers", "1", "--ipc-prefix", &prefix])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let log = spawn_logger(&prefix, &[], &json, &path);
    let daemon = daemon.wait_with_output().unwrap();
    eprintln!("daqd: {}", String::from_utf8_lossy(&daemon.stderr));
    assert!(daemon.status.success());
    // The daemon is done: stop the logger as an operator would.
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(log.id() as i32, libc::SIGINT) };
    let out = log.finish();
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stderr}");
    assert!(out.status.success());
    assert_every_tick(&path, 20_001);
    let r = report(&json);
    assert_eq!(
        (r.before_join(), r.missing, r.after_leave()),
        (0, 0, Some(0))
    );
    let _ = std::fs::remove_file(&path);
    let _ = std::fs::remove_file(&json);
}

#[test]
fn a_recorder_stopped_for_two_seconds_reports_the_ticks_it_lost() {
    let prefix = format!("loss-{}-stall/", std::process::id());
    let path = temp("stalled.mcap");
    let json = temp("stalled.json");
    let mut daemon = Command::new(env!("CARGO_BIN_EXE_daqd"))
        .args(["--duration", "8", "--quiet", "--ipc-prefix", &prefix])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let mut log = spawn_logger(&prefix, &["--duration", "4s"], &json, &path);
    // Only once it says it records (it has subscribed: on a loaded machine
    // that may take seconds) does a second of reading begin.
    let mut said = String::new();
    let mut stderr_lines = std::io::BufReader::new(log.stderr.take().unwrap());
    while !said.contains("recording") {
        said.clear();
        let n = std::io::BufRead::read_line(&mut stderr_lines, &mut said).unwrap();
        assert!(n > 0, "daq-log ended before it recorded");
    }
    std::thread::sleep(Duration::from_millis(1000));
    // Two seconds without reading: more than its 1024-tick buffer.
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(log.id() as i32, libc::SIGSTOP) };
    let resume = Instant::now() + Duration::from_secs(2);
    while Instant::now() < resume {
        std::thread::sleep(Duration::from_millis(10));
    }
    // SAFETY: as above.
    unsafe { libc::kill(log.id() as i32, libc::SIGCONT) };
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut stderr_lines, &mut rest).unwrap();
    assert!(log.wait().unwrap().success());
    let stderr = format!("{said}{rest}");
    eprintln!("{stderr}");
    assert!(daemon.wait().unwrap().success());
    let r = report(&json);
    eprintln!("{}", r.coverage_text());
    // It joined 1.5 s late, lost about 1 s of ticks while stopped (2 s
    // less its buffer), and left before the daemon's end.
    assert!(r.before_join() > 0, "{}", r.coverage_text());
    assert!(r.gaps >= 1 && r.missing > 0, "{}", r.coverage_text());
    assert_eq!(r.after_leave(), None, "{}", r.coverage_text());
    assert!(stderr.contains("before the recorder joined"), "{stderr}");
    let rec = read_recording(&path, false).unwrap();
    assert_eq!(rec.states.len() as u64, r.states);
    // The file says the same of itself.
    let info = daq_log().arg("info").arg(&path).output().unwrap();
    let info = String::from_utf8_lossy(&info.stdout);
    eprintln!("{info}");
    let lacks = info
        .lines()
        .find(|l| l.trim_start().starts_with("lacks:"))
        .expect("daq-log info says what the record lacks");
    assert!(lacks.contains("before the recorder joined"), "{lacks}");
    assert!(lacks.contains("the daemon was still running"), "{lacks}");
    let _ = std::fs::remove_file(&path);
    let _ = std::fs::remove_file(&json);
}

#[test]
fn a_long_lockstep_record_keeps_every_health_report_too() {
    // 100 s of virtual time: more health reports (one a second) than a
    // health subscriber's 64-report buffer holds, while the ticks never
    // let the recorder rest.
    let path = temp("health.mcap");
    let out = Command::new(env!("CARGO_BIN_EXE_daqd"))
        .args(["--pacing", "lockstep", "--duration", "100", "--quiet"])
        .args([
            "--ipc-prefix",
            &format!("loss-{}-health/", std::process::id()),
        ])
        .arg("--record")
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rec = read_recording(&path, false).unwrap();
    eprintln!(
        "{} ticks, {} health reports, {} events",
        rec.states.len(),
        rec.health.len(),
        rec.events.len()
    );
    assert_eq!(rec.states.len(), 100_001);
    assert_eq!(rec.health.len(), 100, "one health report a second");
    let _ = std::fs::remove_file(&path);
}

/// A lockstep daemon waits for the recorder it waited for; stopped while
/// that recorder does not read, it gives up on it after 2 s and still
/// publishes its stop event, so the record says how many ticks came after
/// its last (it said "0 missing" and "still running" before).
#[test]
fn a_recorder_that_stops_reading_before_a_lockstep_daemon_stops_counts_what_came_after() {
    let prefix = format!("loss-{}-held/", std::process::id());
    let path = temp("held.mcap");
    let json = temp("held.json");
    let summary = temp("held-daemon.json");
    let log = spawn_logger(&prefix, &[], &json, &path);
    let daemon = Command::new(env!("CARGO_BIN_EXE_daqd"))
        .args(["--pacing", "lockstep", "--duration", "600", "--quiet"])
        .args(["--wait-for-subscribers", "1", "--ipc-prefix", &prefix])
        .arg("--summary-json")
        .arg(&summary)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: kill(2) on our own children's pids.
    unsafe { libc::kill(log.id() as i32, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(500));
    unsafe { libc::kill(daemon.id() as i32, libc::SIGINT) };
    let daemon = daemon.wait_with_output().unwrap();
    eprintln!("daqd: {}", String::from_utf8_lossy(&daemon.stderr));
    assert!(daemon.status.success());
    unsafe { libc::kill(log.id() as i32, libc::SIGCONT) };
    std::thread::sleep(Duration::from_millis(500));
    unsafe { libc::kill(log.id() as i32, libc::SIGINT) };
    let out = log.finish();
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stderr}");
    let r = report(&json);
    let d: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    let published = d["published"].as_u64().unwrap();
    eprintln!(
        "judged: daemon published {published} (publish failures {}), record {} ticks, {} missing, {:?} after it left",
        d["publish_failures"],
        r.states,
        r.missing,
        r.after_leave()
    );
    assert_eq!(
        r.daemon_last_seq,
        Some(published),
        "the stop event reached the record"
    );
    let after = r.after_leave().unwrap();
    assert!(
        after > 0,
        "the recorder stopped reading with ticks still to come"
    );
    assert_eq!(r.before_join() + r.states + r.missing + after, published);
    assert!(
        stderr.contains(&format!("{after} after it left")),
        "daq-log says it: {stderr}"
    );
    for f in [&path, &json, &summary] {
        let _ = std::fs::remove_file(f);
    }
}

#[test]
#[ignore = "needs root (a small tmpfs to fill): .ci/run runs it as root, cargo test -- --ignored as_root"]
fn as_root_daq_log_onto_a_full_disk_reports_what_it_recorded_and_what_it_lacks() {
    let disk = common::SmallTmpfs::mount("loss-full", "64k");
    let dir = disk.path().to_path_buf();
    let prefix = format!("loss-{}-full/", std::process::id());
    let json = temp("full.json");
    let mut daemon = Command::new(env!("CARGO_BIN_EXE_daqd"))
        .args(["--duration", "30", "--quiet", "--ipc-prefix", &prefix])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // The report on a disk with room, the record on the full one: it
    // fails at its first sync, a second in.
    let log = spawn_logger(&prefix, &[], &json, &dir.join("r.mcap")).finish();
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(daemon.id() as i32, libc::SIGTERM) };
    let _ = daemon.wait();
    drop(disk);
    let stderr = String::from_utf8_lossy(&log.stderr);
    eprintln!("{stderr}");
    assert_eq!(log.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains(" ticks, "), "the counts: {stderr}");
    let lacks = stderr
        .lines()
        .find(|l| l.starts_with("daq-log: record lacks "))
        .expect("what the record lacks");
    assert!(
        lacks.contains("the daemon was still running when it failed")
            && lacks.contains("No space left on device"),
        "{lacks}"
    );
    // What it knows it lacks, and that the rest is gone: never "at least 0".
    assert!(
        lacks.contains(" ticks it received, and every tick after it failed: "),
        "{lacks}"
    );
    assert!(
        stderr
            .lines()
            .last()
            .is_some_and(|l| l.starts_with("daq-log: RECORDING FAILED: ")
                && l.contains("No space left on device (os error 28)")
                && l.contains("daq-log recover")),
        "{stderr}"
    );
    let text = std::fs::read_to_string(&json).expect("--report-json, written anyway");
    let _ = std::fs::remove_file(&json);
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert!(
        v["failed"]
            .as_str()
            .is_some_and(|f| f.contains("os error 28")),
        "{text}"
    );
}

#[test]
fn daq_log_with_no_daemon_says_so_exits_1_and_leaves_no_file() {
    let path = temp("nobody.mcap");
    let _ = std::fs::remove_file(&path);
    let prefix = format!("loss-{}-nobody/", std::process::id());
    let out = daq_log()
        .args(["record", "--ipc-prefix", &prefix, "--duration", "1s"])
        .arg(&path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stderr}");
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.lines().last().is_some_and(|l| l
            == format!(
                "daq-log: no tick recorded: no daemon published on `{prefix}` while daq-log ran; the empty record was removed"
            )),
        "{stderr}"
    );
    assert!(!stderr.contains("record lacks 0 ticks"), "{stderr}");
    assert!(!path.exists(), "an empty record blocks its name");
}

/// daq-log.service stopped before its daemon ever ticked: a stop, exit 0
/// (systemd would mark exit 1 "failed"), saying that nothing was recorded.
#[test]
fn daq_log_stopped_by_signal_before_any_tick_exits_0_and_says_so() {
    let path = temp("stopped-early.mcap");
    let _ = std::fs::remove_file(&path);
    let prefix = format!("loss-{}-early/", std::process::id());
    let child = daq_log()
        .args(["record", "--ipc-prefix", &prefix])
        .arg(&path)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Once it waits (its first line), SIGTERM as systemd sends it.
    let mut child = child;
    let mut stderr = std::io::BufReader::new(child.stderr.take().unwrap());
    let mut first = String::new();
    std::io::BufRead::read_line(&mut stderr, &mut first).unwrap();
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut stderr, &mut rest).unwrap();
    let status = child.wait().unwrap();
    eprintln!("{first}{rest}");
    assert_eq!(status.code(), Some(0), "{first}{rest}");
    assert!(
        rest.lines().last().is_some_and(|l| l
            == format!(
                "daq-log: no tick recorded: no daemon published on `{prefix}` while daq-log ran; the empty record was removed (stopped by signal)"
            )),
        "{rest}"
    );
    assert!(!path.exists());
}

#[test]
fn daq_log_refused_a_subscriber_slot_leaves_no_file() {
    let path = temp("no-slot.mcap");
    let _ = std::fs::remove_file(&path);
    let config = daq_ipc::IpcConfig {
        prefix: format!("loss-{}-slots/", std::process::id()),
        ..daq_ipc::IpcConfig::default()
    };
    let node = daq_ipc::node(&config, "test_holder").unwrap();
    let mut held = Vec::new();
    while let Ok(s) = daq_ipc::open_state_subscriber(&node, &config, 16) {
        held.push(s);
    }
    assert_eq!(held.len(), config.max_subscribers);
    let out = daq_log()
        .args(["record", "--ipc-prefix", &config.prefix, "--duration", "1s"])
        .arg(&path)
        .output()
        .unwrap();
    drop(held);
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stderr}");
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("subscriber slots ([ipc] max_subscribers) are taken"),
        "{stderr}"
    );
    assert!(!path.exists(), "a refused recorder left {}", path.display());
}
