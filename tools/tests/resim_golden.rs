//! Proves that the golden records (tests/golden/, made by
//! tests/golden/make.sh: daqd in lockstep E1-E3, a timer-paced run with
//! commands, a serial run against daq-board-sim) re-simulate bit for bit
//! through the daemon's own tick, that another configuration is told apart
//! at the first tick it changes, and that daq-resim says both.

use std::path::PathBuf;
use std::process::Command;

use daq_record::read_recording;
use tools::resim::{first_difference, gather, resimulate};

const GOLDEN: [&str; 5] = ["e1", "e2", "e3", "timer-commands", "serial"];

fn golden(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/golden")
        .join(format!("{name}.mcap"))
}

#[test]
fn every_golden_record_re_simulates_bit_for_bit() {
    for name in GOLDEN {
        let path = golden(name);
        let rec = read_recording(&path, false).unwrap_or_else(|e| panic!("{e}"));
        let inputs = gather(&path, &rec, None).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            inputs.ticks.len() > 1000,
            "{name}: {} ticks",
            inputs.ticks.len()
        );
        let replayed = resimulate(&inputs, true);
        assert_eq!(replayed.len(), inputs.ticks.len(), "{name}");
        assert_eq!(first_difference(&inputs.ticks, &replayed), None, "{name}");
    }
}

#[test]
fn the_timer_record_carries_the_commands_it_replays() {
    let path = golden("timer-commands");
    let rec = read_recording(&path, false).unwrap();
    let inputs = gather(&path, &rec, None).unwrap();
    let kinds: Vec<u32> = inputs.commands.values().flatten().copied().collect();
    use daq_ipc::command_kind as k;
    for kind in [k::SET_COMPENSATION, k::SET_CONTROLLER, k::DISARM, k::ARM] {
        assert!(
            kinds.contains(&kind),
            "command kind {kind} not in {kinds:?}"
        );
    }
}

#[test]
fn another_configuration_differs_from_the_first_tick_it_changes() {
    let path = golden("e2");
    let rec = read_recording(&path, false).unwrap();
    let own = gather(&path, &rec, None).unwrap();
    let mut other = own.config.clone();
    other.control.joint.kp *= 2.0;
    let inputs = gather(&path, &rec, Some(other)).unwrap();
    let replayed = resimulate(&inputs, false);
    let d = first_difference(&own.ticks, &replayed).expect("doubled kp changes the output");
    // u follows the gain from the first tick the body is off upright (the
    // sensors, so q, are the record's on both sides).
    let moved = own
        .ticks
        .iter()
        .find(|t| t.q != 0.0)
        .expect("E2 moves the body");
    assert_eq!((d.seq, d.field), (moved.seq, "u"), "{d:?}");
}

#[test]
fn daq_resim_says_identical_and_names_the_first_difference() {
    let bin = env!("CARGO_BIN_EXE_daq-resim");
    let path = golden("e1");
    let out = Command::new(bin).arg(&path).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{text}");
    assert!(
        text.ends_with("ticks re-simulated, all identical\n"),
        "{text}"
    );

    let dir = std::env::temp_dir().join(format!("resim-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = golden("e2");
    let rec = read_recording(&path, false).unwrap();
    let own = gather(&path, &rec, None).unwrap();
    let mut config = own.config.clone();
    config.control.compensation = false;
    let config_path = dir.join("no-observer.toml");
    std::fs::write(&config_path, config.to_toml()).unwrap();
    let csv = dir.join("out.csv");
    let out = Command::new(bin)
        .arg(&path)
        .arg("--config")
        .arg(&config_path)
        .arg("--csv")
        .arg(&csv)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{text}");
    assert!(
        text.contains("; the first difference from the record: tick seq 1 in "),
        "{text}"
    );
    let rows = std::fs::read_to_string(&csv).unwrap().lines().count();
    assert_eq!(rows, 1 + own.ticks.len(), "header and one row a tick");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_lockstep_runners_record_re_simulates_bit_for_bit() {
    // What daq-experiment writes: the lockstep runner's ticks, its
    // configuration and the `experiment` key (armed from the first tick).
    let e = daq::experiment::find("e3").unwrap();
    let config = e.configure(&daq::Config::default());
    let dir = std::env::temp_dir().join(format!("resim-lockstep-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("e3.mcap");
    let mut recorder = daq_record::Recorder::create(&path, daq_record::Split::default()).unwrap();
    recorder
        .set_metadata(std::collections::BTreeMap::from([
            ("config".to_owned(), config.to_toml()),
            ("experiment".to_owned(), "e3: test".to_owned()),
        ]))
        .unwrap();
    let mut sim = daq::Lockstep::new(&config).unwrap();
    sim.run(1.5, |t| recorder.state(&t.state).unwrap()).unwrap();
    recorder.finish().unwrap();
    let rec = read_recording(&path, false).unwrap();
    let inputs = gather(&path, &rec, None).unwrap();
    assert_eq!(inputs.ticks.len(), 1500);
    let replayed = resimulate(&inputs, true);
    assert_eq!(first_difference(&inputs.ticks, &replayed), None);
    std::fs::remove_dir_all(&dir).unwrap();
}
