//! The serial driver against the board emulator over a pseudo-terminal,
//! without the daemon: handshake, refusal, counting on a bad wire,
//! watchdog, and reconnection.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Duration;

use drivers::board_sim::{BoardSim, BoardSimConfig, SimEvent, WireFaults};
use drivers::serial::{SerialConfig, SerialError, SerialRig};
use drivers::{Encoder, ErrorKind, LoadCells, Rig, VoltageOutput};
use serialport::SerialPort;

/// The emulators' clocks want the CPU: one test at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn link(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("daq-serial-{}-{name}", std::process::id()))
}

fn serial_config(port: PathBuf) -> SerialConfig {
    SerialConfig {
        port,
        baud: 921_600,
        supply_v: 24.0,
        watchdog_ms: 50,
        rate_hz: 1000,
        handshake_timeout: Duration::from_millis(1000),
        reconnect_interval: Duration::from_millis(50),
    }
}

fn sim(link: &Path, wire: WireFaults) -> BoardSim {
    BoardSim::start(
        BoardSimConfig {
            link: Some(link.to_path_buf()),
            wire,
            ..BoardSimConfig::default()
        },
        |_| {},
    )
    .unwrap()
}

/// Runs `n` periods of a plain PD on the angle; returns the samples that
/// came.
fn run(rig: &mut SerialRig, n: usize) -> usize {
    let mut got = 0;
    for _ in 0..n {
        if rig.wait_for_sample(2_000_000).is_ok() {
            got += 1;
        }
        match rig.read_counts() {
            Ok(c) => {
                let mut raw = [0; 4];
                rig.read_raw(&mut raw).unwrap();
                let q = f64::from(c) * std::f64::consts::TAU / 4000.0;
                let _ = rig.set_voltage(-60.0 * q);
            }
            Err(_) => {
                let _ = rig.disable();
            }
        }
    }
    got
}

#[test]
fn handshake_streams_and_answers_every_sample() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = link("plain");
    let board = sim(&path, WireFaults::default());
    let mut rig = SerialRig::open(serial_config(path.clone())).unwrap();
    assert!(rig.describe().contains("0x5eed0001"), "{}", rig.describe());
    assert!(!rig.is_enabled(), "a new session never drives by itself");
    let got = run(&mut rig, 1000);
    let link = rig.link().unwrap();
    // The last command may still be on its way to the board.
    let start = std::time::Instant::now();
    while board.counters().commands < got as u64 && start.elapsed() < Duration::from_secs(1) {
        std::thread::sleep(Duration::from_millis(1));
    }
    let counters = board.counters();
    // This test's loop is a normal thread on a shared machine: a wait it
    // oversleeps finds two samples and takes the newer (counted late), so
    // not every period brings a fresh one. None is lost on a clean wire,
    // and every one the loop took was answered.
    assert!(got > 900, "{got} of 1000 periods brought a sample");
    assert_eq!((link.crc_errors, link.framing_errors), (0, 0), "{link:?}");
    assert_eq!((link.lost_samples, counters.samples_lost), (0, 0));
    assert!(counters.commands >= got as u64, "{counters:?}");
    assert!(counters.output_enabled);
}

#[test]
fn a_board_of_another_protocol_version_is_refused_by_name() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = link("version");
    let _board = BoardSim::start(
        BoardSimConfig {
            link: Some(path.clone()),
            protocol_version: 2,
            ..BoardSimConfig::default()
        },
        |_| {},
    )
    .unwrap();
    let Err(e) = SerialRig::open(serial_config(path.clone())) else {
        panic!("a version-2 board was accepted");
    };
    assert_eq!(
        e,
        SerialError::Version {
            path: path.display().to_string(),
            board: 2
        }
    );
    assert!(e.to_string().contains("protocol version 2"), "{e}");
}

#[test]
fn a_missing_port_and_a_silent_port_are_named() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let e = SerialRig::open(serial_config("/dev/no-such-board".into()))
        .err()
        .unwrap();
    assert!(
        e.to_string()
            .starts_with("/dev/no-such-board: cannot open the DAQ board's port"),
        "{e}"
    );
    // A pty nobody answers on.
    let (_master, slave) = serialport::TTYPort::pair().unwrap();
    let mut config = serial_config(slave.name().unwrap().into());
    config.handshake_timeout = Duration::from_millis(300);
    let e = SerialRig::open(config).err().unwrap();
    assert!(
        e.to_string().contains("no BOARD_HELLO within 300 ms"),
        "{e}"
    );
}

#[test]
fn bit_flips_and_garbage_are_counted_and_cost_exactly_the_samples_they_hit() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = link("flips");
    let board = sim(
        &path,
        WireFaults {
            bit_flip_rate: 2e-3,
            garbage_per_s: 20.0,
            drop_rate: 2e-3,
            seed: 11,
        },
    );
    let mut rig = SerialRig::open(serial_config(path)).unwrap();
    run(&mut rig, 3000);
    // Answer the last sample a few more times (the wire flips commands
    // too), and let the board read them.
    for _ in 0..3 {
        let _ = rig.disable();
    }
    std::thread::sleep(Duration::from_millis(50));
    let link = rig.link().unwrap();
    let counters = board.counters();
    assert!(counters.bytes_flipped_up > 50, "{counters:?}");
    assert!(counters.garbage_bursts > 20, "{counters:?}");
    assert!(link.crc_errors > 0 && link.framing_errors > 0, "{link:?}");
    // Every sample the wire spoiled, dropped or cut shows as a gap, and no
    // other: the decoder resynchronised after each.
    assert_eq!(
        link.lost_samples, counters.samples_lost_seen,
        "{link:?} {counters:?}"
    );
    assert!(counters.samples_lost_seen > 10, "{counters:?}");
    assert!(
        counters.rejected_frames > 0,
        "the host's commands were flipped too"
    );
}

#[test]
fn the_boards_watchdog_opens_the_bridge_and_only_a_clear_lets_it_drive_again() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = link("watchdog");
    let events = std::sync::Arc::new(Mutex::new(Vec::new()));
    let seen = std::sync::Arc::clone(&events);
    let board = BoardSim::start(
        BoardSimConfig {
            link: Some(path.clone()),
            ..BoardSimConfig::default()
        },
        move |e| seen.lock().unwrap().push(e),
    )
    .unwrap();
    let mut rig = SerialRig::open(serial_config(path)).unwrap();
    run(&mut rig, 200);
    assert!(board.counters().output_enabled);
    // The host goes quiet for 200 ms: the board's 50 ms watchdog trips.
    std::thread::sleep(Duration::from_millis(200));
    let c = board.counters();
    assert!(!c.output_enabled && c.latched, "{c:?}");
    assert!(
        events
            .lock()
            .unwrap()
            .iter()
            .any(|e| matches!(e, SimEvent::WatchdogTripped { since_ms } if *since_ms > 50))
    );
    // Driving is refused while the board shows the trip...
    let mut refused = false;
    for _ in 0..50 {
        let _ = rig.wait_for_sample(2_000_000);
        if let Err(e) = rig.set_voltage(1.0) {
            assert_eq!(e.kind(), ErrorKind::Refused);
            refused = true;
        }
    }
    assert!(refused && !board.counters().output_enabled);
    assert!(rig.link().unwrap().board_faults >= 1);
    // ...until it is cleared.
    rig.clear_fault().unwrap();
    run(&mut rig, 100);
    let c = board.counters();
    assert!(c.output_enabled && !c.latched, "{c:?}");
}

#[test]
fn after_a_hang_up_a_new_board_on_the_same_link_is_reconnected_but_not_driven() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = link("hangup");
    let board = sim(&path, WireFaults::default());
    let mut rig = SerialRig::open(serial_config(path.clone())).unwrap();
    run(&mut rig, 200);
    assert!(rig.is_enabled());
    board.hang_up();
    // Reads fail while it is gone.
    let mut disconnected = 0;
    for _ in 0..50 {
        if let Err(e) = rig.wait_for_sample(2_000_000)
            && e.kind() == ErrorKind::Disconnected
        {
            disconnected += 1;
        }
        let _ = rig.disable();
    }
    assert!(disconnected > 40, "{disconnected}");
    assert!(!rig.is_enabled());
    assert!(!rig.link().unwrap().connected);
    let board = sim(&path, WireFaults::default());
    let mut back = false;
    for _ in 0..2000 {
        if rig.wait_for_sample(2_000_000).is_ok() {
            back = true;
            break;
        }
    }
    assert!(back, "no reconnection within 2000 periods");
    let link = rig.link().unwrap();
    assert!(link.connected && link.reconnects == 1, "{link:?}");
    // Reconnected, the output stays off until the caller drives it.
    assert!(!rig.is_enabled());
    for _ in 0..20 {
        let _ = rig.wait_for_sample(2_000_000);
        let _ = rig.disable();
    }
    assert!(!board.counters().output_enabled);
}
