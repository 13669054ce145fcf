//! One record never mixes two runs of the daemon: a daemon that restarts
//! on the prefix ends the current file and its new run goes to a file of
//! its own, with its own configuration; `--split-time` splits by the
//! ticks' time, so that no file spans more than asked.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use daq_ipc::{Event, TickState, event_kind};
use daq_record::{Recorder, Split, read_recording};

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("restart-{}-{name}", std::process::id()))
}

fn tick(seq: u64) -> TickState {
    TickState {
        seq,
        time_ns: seq * 1_000_000,
        tick: seq,
        ..TickState::default()
    }
}

fn config(text: &str) -> BTreeMap<String, String> {
    BTreeMap::from([("config".to_owned(), text.to_owned())])
}

/// The ticks' seqs of `path`, read with every check, and its config.
fn seqs_and_config(path: &Path) -> (Vec<u64>, Option<String>) {
    let rec = read_recording(path, false).unwrap();
    (
        rec.states.iter().map(|s| s.seq).collect(),
        rec.metadata.get("config").cloned(),
    )
}

/// Two runs of a daemon as a recorder sees them: run 1 (ticks 1..=3912,
/// a stop event), then the new daemon's configuration and its ticks from 1.
fn two_runs(recorder: &mut Recorder) {
    recorder.set_metadata(config("run 1")).unwrap();
    for seq in 1..=3912 {
        recorder.state(&tick(seq)).unwrap();
    }
    recorder
        .event(&Event {
            seq: 1,
            kind: event_kind::STOP,
            tick_seq: 3912,
            ..Event::default()
        })
        .unwrap();
    recorder.set_metadata(config("run 2")).unwrap();
    for seq in 1..=500 {
        recorder.state(&tick(seq)).unwrap();
    }
}

#[test]
fn a_restart_without_splitting_goes_on_in_the_split_naming_one_run_a_file() {
    let path = temp("single.mcap");
    let next = temp("single-0001.mcap");
    for p in [&path, &next] {
        let _ = std::fs::remove_file(p);
    }
    let mut recorder = Recorder::create(&path, Split::default()).unwrap();
    two_runs(&mut recorder);
    let report = recorder.finish().unwrap();
    assert_eq!(report.files, vec![path.clone(), next.clone()]);
    assert_eq!((report.runs, report.restarts.len()), (2, 1));
    assert!(
        report.restarts[0]
            .why
            .contains("seq went back from 3912 to 1"),
        "{:?}",
        report.restarts
    );
    let (first, first_config) = seqs_and_config(&path);
    assert_eq!(first, (1..=3912).collect::<Vec<_>>());
    assert_eq!(first_config.as_deref(), Some("run 1"));
    let (second, second_config) = seqs_and_config(&next);
    assert_eq!(second, (1..=500).collect::<Vec<_>>());
    assert_eq!(second_config.as_deref(), Some("run 2"));
    for p in [path, next] {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
fn a_restart_with_splitting_starts_the_next_split_file_with_its_own_metadata() {
    let path = temp("split.mcap");
    let files = [temp("split-0000.mcap"), temp("split-0001.mcap")];
    for p in &files {
        let _ = std::fs::remove_file(p);
    }
    let split = Split {
        time: Some(Duration::from_secs(3600)),
        ..Split::default()
    };
    let mut recorder = Recorder::create(&path, split).unwrap();
    two_runs(&mut recorder);
    let report = recorder.finish().unwrap();
    assert_eq!(report.files, files.to_vec());
    assert_eq!(report.runs, 2);
    assert_eq!(seqs_and_config(&files[0]).1.as_deref(), Some("run 1"));
    assert_eq!(seqs_and_config(&files[1]).1.as_deref(), Some("run 2"));
    for p in &files {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
fn a_configuration_announced_mid_run_stays_in_that_runs_file() {
    let path = temp("calibrated.mcap");
    let _ = std::fs::remove_file(&path);
    let mut recorder = Recorder::create(&path, Split::default()).unwrap();
    recorder.set_metadata(config("before")).unwrap();
    for seq in 1..=1000 {
        if seq == 500 {
            recorder.set_metadata(config("calibrated")).unwrap();
        }
        recorder.state(&tick(seq)).unwrap();
    }
    let report = recorder.finish().unwrap();
    assert_eq!((report.files.len(), report.runs), (1, 1));
    let (seqs, config) = seqs_and_config(&path);
    assert_eq!(seqs.len(), 1000);
    assert_eq!(config.as_deref(), Some("calibrated"), "the last one wins");
    let _ = std::fs::remove_file(&path);
}

#[test]
fn split_time_splits_by_the_ticks_time_and_no_file_spans_more() {
    let path = temp("timed.mcap");
    let files: Vec<PathBuf> = (0..4)
        .map(|i| temp(&format!("timed-{i:04}.mcap")))
        .collect();
    for p in &files {
        let _ = std::fs::remove_file(p);
    }
    let split = Split {
        time: Some(Duration::from_secs(2)),
        ..Split::default()
    };
    let mut recorder = Recorder::create(&path, split).unwrap();
    // 7 s of ticks at 1 kHz, as fast as they come (no wall time passes).
    for seq in 1..=7000 {
        recorder.state(&tick(seq)).unwrap();
        recorder.maintain().unwrap();
    }
    let report = recorder.finish().unwrap();
    assert_eq!(report.files, files);
    let mut total = 0;
    for p in &files {
        let rec = read_recording(p, false).unwrap();
        let span = rec.states.last().unwrap().time_ns - rec.states[0].time_ns;
        eprintln!("{}: {} ticks, {span} ns", p.display(), rec.states.len());
        assert!(span < 2_000_000_000, "{} spans {span} ns", p.display());
        total += rec.states.len();
    }
    assert_eq!(total, 7000);
    for p in &files {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
fn daq_log_ends_the_file_where_the_daemon_restarted() {
    let daqd = PathBuf::from(env!("CARGO_BIN_EXE_daqd"));
    let log = daqd.with_file_name("daq-log");
    assert!(log.exists(), "{} is not built", log.display());
    let prefix = format!("restart-{}/", std::process::id());
    let path = temp("live.mcap");
    let next = temp("live-0001.mcap");
    let json = temp("live.json");
    for p in [&path, &next, &json] {
        let _ = std::fs::remove_file(p);
    }
    let mut logger = Command::new(&log)
        .args(["record", "--ipc-prefix", &prefix, "--report-json"])
        .arg(&json)
        .arg(&path)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let run = |extra: &[&str]| {
        let out = Command::new(&daqd)
            .args(["--pacing", "lockstep", "--duration", "2", "--quiet"])
            .args(["--wait-for-subscribers", "1", "--ipc-prefix", &prefix])
            .args(extra)
            .stderr(Stdio::piped())
            .output()
            .unwrap();
        eprintln!("daqd: {}", String::from_utf8_lossy(&out.stderr));
        assert!(out.status.success());
    };
    run(&[]);
    run(&["--controller", "operational", "--no-observer"]);
    // Both daemons are done (each waited for the logger, so it has every
    // tick): stop the logger as an operator would; it drains its buffers.
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(logger.id() as i32, libc::SIGINT) };
    let status = logger.wait().unwrap();
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut logger.stderr.take().unwrap(), &mut stderr).unwrap();
    eprintln!("{stderr}");
    assert!(status.success());
    assert!(
        stderr.contains(&format!(
            "the daemon on {prefix} restarted (seq went back from 2001 to 1): {} holds the first run; the next run goes to {}",
            path.display(),
            next.display()
        )),
        "{stderr}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(report["runs"], 2, "{report}");
    assert_eq!(report["restarts"].as_array().map(Vec::len), Some(1));
    let (first, first_config) = seqs_and_config(&path);
    let (second, second_config) = seqs_and_config(&next);
    assert_eq!(first, (1..=2001).collect::<Vec<_>>());
    assert_eq!(second, (1..=2001).collect::<Vec<_>>());
    let (first_config, second_config) = (first_config.unwrap(), second_config.unwrap());
    assert!(
        first_config.contains("\"joint\"") && second_config.contains("\"operational\""),
        "each file has its own run's configuration:\n{first_config}\n---\n{second_config}"
    );
    for p in [path, next, json] {
        let _ = std::fs::remove_file(p);
    }
}

/// `--split-size` is checked as chunks reach the file, not once a second:
/// ticks that come faster than a second fills the limit (lockstep) still
/// give files that exceed it by at most one chunk (an eighth of the limit,
/// uncompressed) and the summary.
#[test]
fn split_size_holds_at_any_rate_to_within_one_chunk() {
    let path = temp("size.mcap");
    let limit: u64 = 1 << 20;
    let split = Split {
        size: Some(limit),
        ..Split::default()
    };
    let mut recorder = Recorder::create(&path, split).unwrap();
    recorder.set_metadata(config("x = 1")).unwrap();
    // Within far less than a second of wall time: maintain() never syncs.
    for seq in 1..=150_000u64 {
        let x = seq as f64 * 1e-3;
        let tick = TickState {
            q: x.sin(),
            qd: x.cos(),
            u: (3.0 * x).sin(),
            v_cmd: x.sin() * 7.0,
            pxc: x.cos() * 1e-2,
            ..tick(seq)
        };
        recorder.state(&tick).unwrap();
    }
    let report = recorder.finish().unwrap();
    let sizes: Vec<u64> = report
        .files
        .iter()
        .map(|f| std::fs::metadata(f).unwrap().len())
        .collect();
    eprintln!("{sizes:?}");
    assert!(sizes.len() >= 3, "{sizes:?}");
    let bound = limit + limit / 8 + (64 << 10);
    assert!(sizes.iter().all(|&s| s <= bound), "{sizes:?} over {bound}");
    let mut seqs = Vec::new();
    for f in &report.files {
        seqs.extend(
            read_recording(f, false)
                .unwrap()
                .states
                .iter()
                .map(|s| s.seq),
        );
        let _ = std::fs::remove_file(f);
    }
    assert_eq!(seqs, (1..=150_000).collect::<Vec<_>>());
}

/// A restart with splitting names where the run before is by its files:
/// it ends in the last, spans them all, and a file `--keep-total` deleted
/// is said to be deleted, never said to hold the run.
#[test]
fn a_restart_names_the_run_by_its_files_and_a_deleted_file_as_deleted() {
    let dir = temp("runfiles");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let split = Split {
        time: Some(Duration::from_secs(2)),
        ..Split::default()
    };
    let mut recorder = Recorder::create(&dir.join("tm.mcap"), split).unwrap();
    for seq in (1..=5000).chain(1..=10) {
        recorder.state(&tick(seq)).unwrap();
    }
    let r = recorder.restarts_since(0)[0].clone();
    recorder.finish().unwrap();
    assert_eq!(
        r.run_text(1),
        format!(
            "the first run ends in {} (its files tm-0000..tm-0002)",
            dir.join("tm-0002.mcap").display()
        )
    );
    // --keep-total small enough to delete the run's only file at the
    // restart's roll.
    let kt = temp("keeptotal");
    let _ = std::fs::remove_dir_all(&kt);
    std::fs::create_dir_all(&kt).unwrap();
    let split = Split {
        keep_total: Some(1),
        ..Split::default()
    };
    let mut recorder = Recorder::create(&kt.join("kt.mcap"), split).unwrap();
    for seq in (1..=100).chain(1..=10) {
        recorder.state(&tick(seq)).unwrap();
    }
    let r = recorder.restarts_since(0)[0].clone();
    recorder.finish().unwrap();
    assert!(!kt.join("kt-0000.mcap").exists());
    assert_eq!(
        r.run_text(1),
        format!(
            "the first run was in {}, deleted by --keep-total",
            kt.join("kt-0000.mcap").display()
        )
    );
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&kt);
}
