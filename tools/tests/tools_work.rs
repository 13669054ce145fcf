//! `daq-export`, `daq-plot` and `daq-replay` on a good recording: the rows,
//! the figure and the republished samples are all there, and the recorded
//! configuration reaches a subscriber that comes after the replay began; a
//! record of a replay is the original run's, marked a replay.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

use daq_ipc::replay::ReplayOrigin;
use daq_ipc::{self as ipc, IpcConfig, TickState, flags};
use daq_record::{Recorder, Split};

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("daq-tools-{}-{name}", std::process::id()))
}

/// A recording of 3 s (3000 ticks) of a made-up swing.
fn recording(name: &str) -> PathBuf {
    recording_with(name, None)
}

/// [`recording`], with `metadata` as the `daqd` metadata record.
fn recording_with(name: &str, metadata: Option<BTreeMap<String, String>>) -> PathBuf {
    let path = temp(name);
    let mut recorder = Recorder::create(&path, Split::default()).unwrap();
    if let Some(m) = metadata {
        recorder.set_metadata(m).unwrap();
    }
    for seq in 1..=3000u64 {
        let t = seq as f64 * 1e-3;
        recorder
            .state(&TickState {
                seq,
                time_ns: 5_000_000_000 + seq * 1_000_000,
                q: 0.1 * (6.0 * t).sin() * (-t).exp(),
                v_applied: -2.0 * (6.0 * t).sin(),
                pxc: 0.003 * (6.0 * t).cos(),
                pxm: if seq % 100 == 0 {
                    f64::NAN
                } else {
                    0.004 * (6.0 * t).cos()
                },
                flags: flags::OUTPUT_ENABLED,
                ..TickState::default()
            })
            .unwrap();
    }
    recorder.finish().unwrap();
    path
}

/// Runs a tool and requires that it succeeded, showing its standard
/// error if not.
fn run_ok(command: &mut Command) {
    let out = command.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn export_writes_the_rows_of_the_time_range_with_a_header() {
    let rec = recording("export.mcap");
    let csv = temp("export.csv");
    run_ok(
        Command::new(env!("CARGO_BIN_EXE_daq-export"))
            .arg(&rec)
            .args(["--from", "1", "--to", "2", "-o"])
            .arg(&csv),
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    assert!(
        header.starts_with("seq,t_s,state,faults,counts,q_rad,qd_rad_s,u_N_m,tau_hat_N_m,v_cmd_V,"),
        "{header}"
    );
    assert!(header.ends_with(",true_tau_p_N_m,true_zmp_m"), "{header}");
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 1001, "t from 1 s to 2 s inclusive");
    assert!(rows[0].starts_with("1001,1.000000,"), "{}", rows[0]);
    for p in [rec, csv] {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
fn plot_draws_png_and_svg() {
    let rec = recording("plot.mcap");
    for ext in ["png", "svg"] {
        let fig = temp(&format!("plot.{ext}"));
        run_ok(
            Command::new(env!("CARGO_BIN_EXE_daq-plot"))
                .arg(&rec)
                .arg("-o")
                .arg(&fig),
        );
        let bytes = std::fs::read(&fig).unwrap();
        if ext == "png" {
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
            assert!(
                bytes.len() > 20_000,
                "a real picture: {} bytes",
                bytes.len()
            );
        } else {
            let text = String::from_utf8(bytes).unwrap();
            assert!(text.contains("<svg") && text.contains("p_xm measured"));
        }
        let _ = std::fs::remove_file(fig);
    }
    let _ = std::fs::remove_file(rec);
}

#[test]
fn replay_republishes_every_tick_on_the_bus() {
    let rec = recording("replay.mcap");
    // The daemon's own settings (a subscriber with others is refused);
    // replay waits for it, so its 1024-tick buffer loses nothing.
    let ipc_config = IpcConfig {
        prefix: format!("replay-{}/", std::process::id()),
        ..IpcConfig::default()
    };
    let node = ipc::node(&ipc_config, "replay_test").unwrap();
    let subscriber = ipc::open_state_subscriber(&node, &ipc_config, 1024).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_daq-replay"))
        .arg(&rec)
        .args([
            "--speed",
            "0",
            "--wait-for-subscribers",
            "1",
            "--ipc-prefix",
            &ipc_config.prefix,
        ])
        .spawn()
        .unwrap();
    let mut seqs = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(30);
    while seqs.len() < 3000 && Instant::now() < deadline {
        while let Ok(Some(s)) = subscriber.receive() {
            seqs.push(s.payload().seq);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(child.wait().unwrap().success());
    assert_eq!(seqs, (1..=3000).collect::<Vec<u64>>());
    let _ = std::fs::remove_file(rec);
}

/// A tool that subscribes after the replay began (a Foxglove bridge,
/// `daqctl echo config`) still gets the recorded configuration with its
/// calibration hash, as from the daemon (the config service keeps it).
#[test]
fn replay_announces_the_recorded_configuration_to_a_subscriber_that_comes_later() {
    let config = daq::Config::default().to_toml();
    let path = recording_with(
        "replay-config.mcap",
        Some(BTreeMap::from([
            ("config".to_owned(), config.clone()),
            ("calibration_hash".to_owned(), "00000000000000ab".to_owned()),
        ])),
    );
    let ipc_config = IpcConfig {
        prefix: format!("replay-config-{}/", std::process::id()),
        ..IpcConfig::default()
    };
    // In real time: 3 s of ticks, the subscriber comes after it began.
    let mut child = Command::new(env!("CARGO_BIN_EXE_daq-replay"))
        .arg(&path)
        .args(["--ipc-prefix", &ipc_config.prefix])
        .spawn()
        .unwrap();
    let node = ipc::node(&ipc_config, "replay_config_test").unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    let states = loop {
        match ipc::open_state_subscriber(&node, &ipc_config, 1024) {
            Ok(s) => break s,
            Err(e) if Instant::now() > deadline => panic!("no state service: {e}"),
            Err(_) => std::thread::sleep(Duration::from_millis(50)),
        }
    };
    // A tick has come: the configuration was announced before it.
    while !matches!(states.receive(), Ok(Some(_))) {
        assert!(Instant::now() < deadline, "no tick from the replay");
        std::thread::sleep(Duration::from_millis(5));
    }
    let subscriber = ipc::open_config_subscriber(&node, &ipc_config).unwrap();
    let announced = loop {
        if let Ok(Some(s)) = subscriber.receive() {
            break *s.payload();
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the replay ended without announcing the configuration"
        );
        std::thread::sleep(Duration::from_millis(5));
    };
    assert!(child.wait().unwrap().success());
    // The record's configuration, after the replay's mark (a TOML comment).
    let text = announced.toml();
    let (origin, toml) = ReplayOrigin::split(&text);
    assert_eq!(toml, config);
    assert_eq!(origin.unwrap().file, path.display().to_string());
    assert_eq!(announced.calibration_hash, 0xab);
    let _ = std::fs::remove_file(path);
}

/// daq-log recording a replay writes the replayed run's metadata: its
/// start, its daemon's version and calibration hash, and a `replay` key
/// that says it is a replay of that file (docs/recording.md).
#[test]
fn a_record_of_a_replay_carries_the_original_start_and_says_it_is_a_replay() {
    let original_start = "2021-03-04T05:06:07.890Z";
    let path = recording_with(
        "replayed.mcap",
        Some(BTreeMap::from([
            ("config".to_owned(), daq::Config::default().to_toml()),
            ("calibration_hash".to_owned(), "00000000000000cd".to_owned()),
            ("daemon_version".to_owned(), "0.0.7".to_owned()),
            ("wall_clock_start".to_owned(), original_start.to_owned()),
            (
                "wall_clock_start_unix_s".to_owned(),
                "1614834367.890".to_owned(),
            ),
        ])),
    );
    let out = temp("record-of-replay.mcap");
    let prefix = format!("replay-record-{}/", std::process::id());
    let mut log = Command::new(env!("CARGO_BIN_EXE_daq-log"))
        .args(["record", "--ipc-prefix", &prefix])
        .arg(&out)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Every tick to the recorder it waited for, as fast as it goes.
    let replay = Command::new(env!("CARGO_BIN_EXE_daq-replay"))
        .arg(&path)
        .args(["--speed", "0", "--wait-for-subscribers", "1"])
        .args(["--ipc-prefix", &prefix])
        .output()
        .unwrap();
    assert!(
        replay.status.success(),
        "{}",
        String::from_utf8_lossy(&replay.stderr)
    );
    // The replay is done: stop the logger as an operator would.
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(log.id() as i32, libc::SIGINT) };
    let logged = log.wait().unwrap();
    assert!(logged.success());
    let rec = daq_record::read_recording(&out, false).unwrap();
    assert_eq!(rec.states.len(), 3000);
    let m = &rec.metadata;
    assert_eq!(m["wall_clock_start"], original_start);
    assert_eq!(m["wall_clock_start_unix_s"], "1614834367.890");
    assert_eq!(m["daemon_version"], "0.0.7");
    assert_eq!(m["calibration_hash"], "00000000000000cd");
    assert_eq!(m["config"], daq::Config::default().to_toml());
    let replay: serde_json::Value = serde_json::from_str(&m["replay"]).unwrap();
    assert_eq!(replay["file"], path.display().to_string());
    assert_eq!(replay["replayer_version"], env!("CARGO_PKG_VERSION"));
    let replayed_at = replay["wall_clock_start"].as_str().unwrap();
    assert_ne!(replayed_at, original_start);
    let _ = std::fs::remove_file(path);
    let _ = std::fs::remove_file(out);
}
