//! `daq-plot` on a daemon record with a fault: the title says how the run
//! was set up and when, and the time axis shows the state changes and the
//! fault, with the fault's cause, so that the fall is explained in the
//! figure. The SVG is text: the test reads the labels out of it.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;

use daq::Config;
use daq_core::control::ControllerMode;
use daq_core::supervisor::{State, fault};
use daq_ipc::{Event, Health, TickState, event_kind, flags, stop_code};
use daq_record::{Recorder, Split};
use drivers::mock::DisturbanceConfig;

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("daq-plot-story-{}-{name}", std::process::id()))
}

fn event(seq: u64, kind: u32, code: u32, tick_seq: u64) -> Event {
    Event {
        seq,
        kind,
        code,
        tick_seq,
        time_ns: tick_seq * 1_000_000,
        state: if tick_seq >= 4200 { 3 } else { 2 },
        ..Event::default()
    }
}

/// 6 s of a daemon record: armed at 0, balancing at 0.2 s, a timing fault
/// at 4.2 s (9 deadlines missed, an 8.5 ms stall), then the fall; the
/// operational controller without compensation against the E3 strike.
fn faulted_record(name: &str) -> PathBuf {
    let path = temp(name);
    let mut config = Config::embedded_default().unwrap();
    config.control.mode = ControllerMode::Operational;
    config.control.compensation = false;
    config.mock.disturbance = DisturbanceConfig::E3;
    let mut recorder = Recorder::create(&path, Split::default()).unwrap();
    recorder
        .set_metadata(BTreeMap::from([
            ("config".to_owned(), config.to_toml()),
            ("daemon_version".to_owned(), "0.1.0".to_owned()),
            (
                "wall_clock_start".to_owned(),
                "2025-12-13T19:00:00.000Z".to_owned(),
            ),
        ]))
        .unwrap();
    for seq in 1..=6000u64 {
        let fallen = seq >= 4200;
        let t = (seq as f64 - 4200.0).max(0.0) * 1e-3;
        recorder
            .state(&TickState {
                seq,
                time_ns: seq * 1_000_000,
                state: if fallen { 3 } else { 2 },
                faults: if fallen { fault::TIMING } else { 0 },
                q: (0.02 + 0.8 * t * t).min(1.57),
                flags: flags::OPERATIONAL | if fallen { 0 } else { flags::OUTPUT_ENABLED },
                ..TickState::default()
            })
            .unwrap();
        if seq % 1000 == 0 {
            let mut health = Health {
                seq: seq / 1000,
                time_ns: seq * 1_000_000,
                ticks: seq,
                ..Health::default()
            };
            if fallen {
                health.faults = fault::TIMING;
                health.trip_bits = fault::TIMING;
                health.trip_tick_seq = 4200;
                health.trip_misses = 9;
                health.trip_longest_stall_ns = 8_500_000;
            }
            recorder.health(&health).unwrap();
        }
    }
    for e in [
        event(1, event_kind::STATE, State::Armed as u32, 1),
        event(2, event_kind::STATE, State::Balancing as u32, 200),
        event(3, event_kind::STATE, State::Fault as u32, 4200),
        event(4, event_kind::FAULT, fault::TIMING, 4200),
        event(5, event_kind::STOP, stop_code::SIGNAL, 6000),
    ] {
        recorder.event(&e).unwrap();
    }
    recorder.finish().unwrap();
    path
}

fn plot_svg(rec: &PathBuf, name: &str) -> String {
    let svg = temp(name);
    let out = Command::new(env!("CARGO_BIN_EXE_daq-plot"))
        .arg(rec)
        .arg("-o")
        .arg(&svg)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&svg).unwrap();
    let _ = std::fs::remove_file(svg);
    text
}

#[test]
fn a_fault_and_the_runs_setup_are_in_the_figure() {
    let rec = faulted_record("fault.mcap");
    let text = plot_svg(&rec, "fault.svg");
    let _ = std::fs::remove_file(&rec);
    for wanted in [
        // The title: the file, then how the run was set up and when.
        "fault.mcap",
        "operational controller, compensation off, simulated rig, E3 strike",
        "started 2025-12-13T19:00:00.000Z",
        "daqd 0.1.0",
        // The marks on the time axis.
        " armed ",
        " balancing ",
        " FAULT: timing fault ",
        " stop: signal ",
        // The fault's cause, with its figures and the key of its limit.
        "4.20 s: timing fault: 9 deadlines missed in a row, the longest stall 8.5 ms; limit supervisor.timing_fault_ticks = ",
    ] {
        assert!(text.contains(wanted), "the figure lacks `{wanted}`");
    }
    // The state change into FAULT is the fault's own mark, not a second
    // label beside it.
    assert!(!text.contains(" FAULT </text>"), "a second FAULT label");
}

#[test]
fn a_record_without_metadata_or_events_is_titled_by_its_file_name() {
    let path = temp("bare.mcap");
    let mut recorder = Recorder::create(&path, Split::default()).unwrap();
    for seq in 1..=100u64 {
        recorder
            .state(&TickState {
                seq,
                time_ns: seq * 1_000_000,
                ..TickState::default()
            })
            .unwrap();
    }
    recorder.finish().unwrap();
    let text = plot_svg(&path, "bare.svg");
    let _ = std::fs::remove_file(&path);
    assert!(text.contains(&path.display().to_string()), "{text:.400}");
    assert!(
        !text.contains("controller"),
        "no setup line without metadata"
    );
    assert!(!text.contains("FAULT"), "no marks without events");
}
