//! Bad recordings given to `daq-export`, `daq-plot` and `daq-replay`: one
//! line naming the file and the problem, a non-zero exit, no panic. And an
//! existing record in the way of `daq-experiment`: refused, kept.

// The daemon's tests' helpers: a closed pipe.
#[path = "../../daq/tests/common/mod.rs"]
mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use daq_ipc::TickState;
use daq_record::{Recorder, Split};

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("daq-bad-{}-{name}", std::process::id()))
}

fn tools() -> [(&'static str, &'static str); 3] {
    [
        ("daq-export", env!("CARGO_BIN_EXE_daq-export")),
        ("daq-plot", env!("CARGO_BIN_EXE_daq-plot")),
        ("daq-replay", env!("CARGO_BIN_EXE_daq-replay")),
    ]
}

fn assert_refused(file: &Path, problem: &str) {
    for (name, exe) in tools() {
        let mut cmd = Command::new(exe);
        cmd.arg(file);
        if name == "daq-replay" {
            cmd.args(["--ipc-prefix", &format!("bad-{}/", std::process::id())]);
        }
        if name == "daq-plot" {
            cmd.arg("-o").arg(temp("never.png"));
        }
        let out = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.code(),
            Some(1),
            "{name} on {}: {err}",
            file.display()
        );
        assert_eq!(err.lines().count(), 1, "{name}: one line: {err}");
        assert!(
            err.starts_with(&format!("{name}: {}: ", file.display())),
            "{name}: {err}"
        );
        assert!(err.contains(problem), "{name}: {err}");
        assert!(!err.contains("panicked"));
    }
}

#[test]
fn a_file_that_is_not_mcap_is_refused_by_name() {
    let path = temp("notes.txt");
    std::fs::write(&path, "these are not the samples you are looking for\n").unwrap();
    assert_refused(&path, "not an MCAP file");
    let _ = std::fs::remove_file(path);
}

/// A whole record of `ticks` ticks, 1 ms apart.
fn recording(name: &str, ticks: u64) -> PathBuf {
    let path = temp(name);
    let mut recorder = Recorder::create(&path, Split::default()).unwrap();
    for seq in 1..=ticks {
        recorder
            .state(&TickState {
                seq,
                time_ns: seq * 1_000_000,
                q: 0.001 * seq as f64,
                ..TickState::default()
            })
            .unwrap();
    }
    recorder.finish().unwrap();
    path
}

#[test]
fn a_truncated_recording_is_refused_by_name() {
    let path = recording("whole.mcap", 3000);
    let bytes = std::fs::read(&path).unwrap();
    let cut = temp("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    assert_refused(&cut, "truncated");
    // `daq-log info` tells what the complete chunks hold, and that the
    // record is not whole: a non-zero exit, recover named.
    let out = Command::new(env!("CARGO_BIN_EXE_daq-log"))
        .arg("info")
        .arg(&cut)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(text.contains("TRUNCATED"), "{text}");
    assert_eq!(out.status.code(), Some(1), "{text}{err}");
    assert!(
        err.starts_with(&format!("daq-log: {}: truncated: ", cut.display()))
            && err.contains("daq-log recover"),
        "{err}"
    );
    for p in [path, cut] {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
fn a_missing_file_is_refused_by_name() {
    assert_refused(Path::new("/nonexistent/run.mcap"), "cannot read");
}

#[test]
fn daq_board_sim_refuses_bad_options_by_name() {
    let missing = temp("missing.toml");
    let cases: [(&[&str], String); 4] = [
        (
            &["--flip-rate", "2"],
            "--flip-rate: expected a probability from 0 to 1, got 2".into(),
        ),
        (
            &["--garbage-per-s", "-1"],
            "--garbage-per-s: expected a rate >= 0 per second, got -1".into(),
        ),
        (
            &["--scenario", "e9"],
            "--scenario: unknown scenario `e9`: expected none, e1, e2 or e3".into(),
        ),
        (
            &["--config", missing.to_str().unwrap()],
            format!("{}: cannot read", missing.display()),
        ),
    ];
    for (args, message) in cases {
        let out = Command::new(env!("CARGO_BIN_EXE_daq-board-sim"))
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: one line: {err}");
        assert!(
            err.starts_with(&format!("daq-board-sim: {message}")),
            "{args:?}: {err}"
        );
    }
}

#[test]
fn a_closed_pipe_ends_daq_log_info_quietly() {
    // `daq-log info FILE | head -1`: the pipe closes after one line.
    let path = recording("piped.mcap", 10);
    let out = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "'{}' info '{}' | head -1",
            env!("CARGO_BIN_EXE_daq-log"),
            path.display()
        ))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let _ = std::fs::remove_file(&path);
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn daq_experiment_refuses_to_replace_an_existing_record() {
    let dir = temp("experiments");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let precious = dir.join("e1.mcap");
    std::fs::write(&precious, "precious\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_daq-experiment"))
        .arg("e1")
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(
        err,
        format!(
            "daq-experiment: {}: exists: a record is never overwritten (--overwrite replaces it, or name another --out)\n",
            precious.display()
        )
    );
    assert_eq!(std::fs::read_to_string(&precious).unwrap(), "precious\n");
    assert!(!dir.join("e1.csv").exists(), "nothing run");
    let _ = std::fs::remove_dir_all(dir);
}

/// daq-plot writes PNG or SVG, by the output's extension: any other name
/// (a `.jpg` it wrote as JPEG unasked, no extension it failed on with the
/// encoder's debug dump) is refused before the record is read, in one
/// line naming it, and nothing is written.
#[test]
fn a_figure_named_neither_png_nor_svg_is_refused_by_name() {
    let rec = recording("format.mcap", 10);
    for name in ["format.jpg", "format", "format.png.bak"] {
        let out_path = temp(name);
        let out = Command::new(env!("CARGO_BIN_EXE_daq-plot"))
            .arg(&rec)
            .arg("-o")
            .arg(&out_path)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{err}");
        assert_eq!(
            err.trim_end(),
            format!(
                "daq-plot: -o {}: expected a name ending in .png or .svg (the figure's format is taken from it)",
                out_path.display()
            )
        );
        assert!(!out_path.exists(), "{name} was written");
    }
    // The extension in any case.
    let svg = temp("format.SVG");
    let out = Command::new(env!("CARGO_BIN_EXE_daq-plot"))
        .arg(&rec)
        .arg("-o")
        .arg(&svg)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(std::fs::read_to_string(&svg).unwrap().starts_with("<svg"));
    for p in [rec, svg] {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
fn a_closed_pipe_ends_the_board_emulator_quietly() {
    // `daq-board-sim | head -1`, the pipe closed before its first line.
    common::ends_quietly_on_a_closed_pipe(
        Command::new(env!("CARGO_BIN_EXE_daq-board-sim")).args(["--duration", "0.5", "--quiet"]),
    );
}

#[test]
fn a_replay_as_fast_as_possible_with_nothing_waiting_says_a_recorder_loses_ticks() {
    let record = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/golden/e1.mcap");
    let prefix = format!("replay0_{}/", std::process::id());
    let run = |extra: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_daq-replay"))
            .arg(&record)
            .args(["--speed", "0", "--ipc-prefix", &prefix])
            .args(extra)
            .output()
            .unwrap();
        assert!(out.status.success(), "{out:?}");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let warned = "daq-replay: --speed 0 without --wait-for-subscribers: nothing waits for a subscriber, so one that reads slower than the replay (a recorder) loses ticks";
    assert!(run(&[]).contains(warned));
    // At the recorded pace it does not: a reader keeps up with 1 kHz.
    let paced = Command::new(env!("CARGO_BIN_EXE_daq-replay"))
        .arg(&record)
        .args(["--speed", "100", "--ipc-prefix", &prefix])
        .output()
        .unwrap();
    assert!(paced.status.success(), "{paced:?}");
    assert!(!String::from_utf8_lossy(&paced.stderr).contains("nothing waits"));
}

#[test]
fn a_replay_waiting_for_more_subscribers_than_can_come_is_refused_at_once() {
    let record = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/golden/e1.mcap");
    let out = Command::new(env!("CARGO_BIN_EXE_daq-replay"))
        .arg(&record)
        .args(["--wait-for-subscribers", "9", "--ipc-prefix"])
        .arg(format!("replay9_{}/", std::process::id()))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(
        err.trim_end(),
        "daq-replay: --wait-for-subscribers: 9 can never come: [ipc] max_subscribers is 8"
    );
}
