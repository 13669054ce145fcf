//! The serial driver against the board emulator over a pseudo-terminal,
//! without the daemon: handshake, refusal, counting on a bad wire,
//! watchdog (fed only by answers to recent samples, running while the
//! bridge drives), the board's own faults latched by class, and
//! reconnection.
//!
//! This test's loop is a normal thread on what may be a loaded machine:
//! where the watchdog is not what a test judges, it asks for a watchdog
//! no scheduling stall of such a machine reaches ([`TOLERANT_MS`]), and
//! every assertion that depends on scheduling prints what it judged.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use drivers::board_sim::{BoardSim, BoardSimConfig, InjectedFault, SimEvent, WireFaults};
use drivers::protocol::{
    Command, FrameDecoder, HostHello, MAX_ENCODED, Message, PROTOCOL_VERSION, encode, fault_code,
    status,
};
use drivers::serial::{SerialConfig, SerialError, SerialRig};
use drivers::{BoardFaults, Encoder, ErrorKind, LoadCells, Rig, VoltageOutput};
use serialport::SerialPort;

/// The emulators' clocks want the CPU: one test at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn link(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("daq-serial-{}-{name}", std::process::id()))
}

/// The watchdog of the tests that do not judge it, ms: a loaded 2-CPU
/// machine holds a normal thread off its CPU for tens of milliseconds,
/// never for a second.
const TOLERANT_MS: u16 = 1000;

/// The watchdog of the tests that judge it, ms: what trips it there is a
/// silence the test makes, several times longer, and the stalls of a
/// loaded machine (8-25 ms seen) stay well below it.
const JUDGED_MS: u16 = 200;

fn serial_config(port: PathBuf) -> SerialConfig {
    SerialConfig {
        port,
        baud: 921_600,
        supply_v: 24.0,
        watchdog_ms: TOLERANT_MS,
        rate_hz: 1000,
        handshake_timeout: Duration::from_millis(1000),
        reconnect_interval: Duration::from_millis(50),
    }
}

/// As `serial_config`, with the watchdog the test judges.
fn judged_config(port: PathBuf) -> SerialConfig {
    SerialConfig {
        watchdog_ms: JUDGED_MS,
        ..serial_config(port)
    }
}

/// The emulator, taking any watchdog up to [`TOLERANT_MS`].
fn sim_config(link: &Path) -> BoardSimConfig {
    BoardSimConfig {
        link: Some(link.to_path_buf()),
        watchdog_max_ms: TOLERANT_MS,
        ..BoardSimConfig::default()
    }
}

fn sim(link: &Path, wire: WireFaults) -> BoardSim {
    BoardSim::start(
        BoardSimConfig {
            wire,
            ..sim_config(link)
        },
        |_| {},
    )
    .unwrap()
}

/// Runs `n` periods of a plain PD on the angle; returns the samples that
/// came. A period without a sample asks for the last voltage again, as
/// the daemon does until its supervisor's limit (the driver sends no drive
/// for it: docs/protocol.md).
fn run(rig: &mut SerialRig, n: usize) -> usize {
    let mut got = 0;
    let mut volts = 0.0;
    for _ in 0..n {
        if rig.wait_for_sample(2_000_000).is_ok() {
            got += 1;
        }
        if let Ok(c) = rig.read_counts() {
            let mut raw = [0; 4];
            rig.read_raw(&mut raw).unwrap();
            let q = f64::from(c) * std::f64::consts::TAU / 4000.0;
            volts = -60.0 * q;
        }
        let _ = rig.set_voltage(volts);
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
    // oversleeps finds several samples and takes the newest (the others
    // counted late), so not every period brings a fresh one. None is lost
    // on a clean wire, every one the loop took was answered, and the board
    // drove from the first drive to the end (a period without a sample
    // sends no drive, and the board holds its duty).
    println!(
        "{got} of 1000 periods brought a sample ({} late); link {link:?}; board {counters:?}",
        link.late_samples
    );
    assert!(got > 0, "no sample came");
    assert_eq!((link.crc_errors, link.framing_errors), (0, 0), "{link:?}");
    assert_eq!(
        (link.lost_samples, counters.samples_lost),
        (0, 0),
        "{link:?} {counters:?}"
    );
    assert!(counters.commands >= got as u64, "{counters:?}");
    assert_eq!(counters.watchdog_trips, 0, "{counters:?}");
    assert!(counters.output_enabled, "{counters:?}");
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
    let board = BoardSim::start(sim_config(&path), move |e| seen.lock().unwrap().push(e)).unwrap();
    let mut rig = SerialRig::open(judged_config(path)).unwrap();
    run(&mut rig, 200);
    // The host goes quiet for three times the watchdog: it trips.
    std::thread::sleep(Duration::from_millis(3 * u64::from(JUDGED_MS)));
    let c = board.counters();
    let trips: Vec<_> = events
        .lock()
        .unwrap()
        .iter()
        .filter_map(|e| match e {
            SimEvent::WatchdogTripped { since_ms } => Some(*since_ms),
            _ => None,
        })
        .collect();
    println!("watchdog {JUDGED_MS} ms: trips after {trips:?} ms without a fresh answer; {c:?}");
    assert!(!c.output_enabled && c.latched, "{c:?}");
    assert!(
        !trips.is_empty() && trips.iter().all(|ms| *ms >= u32::from(JUDGED_MS)),
        "{trips:?}"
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
    let got = run(&mut rig, 100);
    let c = board.counters();
    let events = events.lock().unwrap();
    let cleared = events
        .iter()
        .position(|e| *e == SimEvent::FaultCleared)
        .expect("the board cleared its trip");
    println!("after the clear: {got} samples in 100 periods; events {events:?}; {c:?}");
    assert!(
        events[cleared..].contains(&SimEvent::OutputEnabled),
        "the board did not drive after the clear"
    );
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

/// One period of the loop that drives on: waits for the board's sample and
/// asks for `volts` whether one came or not (as the daemon does on its last
/// good reading until its supervisor trips). Returns whether a sample came.
fn drive_one(rig: &mut SerialRig, volts: f64) -> bool {
    let got = rig.wait_for_sample(2_000_000).is_ok();
    let _ = rig.set_voltage(volts);
    got
}

#[test]
fn a_host_may_set_up_as_long_as_it_likes_before_it_drives() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = link("start");
    let events = Arc::new(Mutex::new(Vec::new()));
    let seen = Arc::clone(&events);
    let board = BoardSim::start(sim_config(&path), move |e| seen.lock().unwrap().push(e)).unwrap();
    // The watchdog the test judges: it must not run before the first drive.
    let mut rig = SerialRig::open(judged_config(path)).unwrap();
    // A daemon setting up between the hello and its first tick (locking
    // its memory, creating its services, a latency probe): the loop does
    // not wait yet. The helper thread answers what it can meanwhile, with
    // the bridge open; the board's watchdog does not run.
    let before = board.counters();
    std::thread::sleep(Duration::from_millis(400));
    let c = board.counters();
    let (sent, answered) = (
        c.samples_sent - before.samples_sent,
        c.commands - before.commands,
    );
    println!(
        "before the loop's first wait: {sent} samples sent, {answered} commands ({} stale), {} FAULT reports, {} watchdog trips",
        c.stale_commands, c.fault_reports, c.watchdog_trips
    );
    assert!(sent > 0 && answered > 0, "{c:?}");
    assert_eq!((c.fault_reports, c.watchdog_trips), (0, 0), "{c:?}");
    assert!(!c.output_enabled && !c.latched, "{c:?}");
    // The loop takes the session over, with nothing latched, and drives.
    run(&mut rig, 300);
    let c = board.counters();
    let link = rig.link().unwrap();
    let events = events.lock().unwrap();
    println!("after 300 periods of the loop: {link:?}; {c:?}; events {events:?}");
    assert_eq!(rig.board_faults(), BoardFaults::NONE);
    assert_eq!((link.reconnects, link.lost_samples), (0, 0), "{link:?}");
    assert_eq!(
        events[0],
        SimEvent::Session {
            host_version: PROTOCOL_VERSION,
            watchdog_ms: JUDGED_MS
        }
    );
    assert!(events.contains(&SimEvent::OutputEnabled), "{events:?}");
}

#[test]
fn a_host_answering_only_stale_samples_trips_the_boards_watchdog() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = link("stale");
    let events = Arc::new(Mutex::new(Vec::new()));
    let seen = Arc::clone(&events);
    let board = BoardSim::start(sim_config(&path), move |e| {
        seen.lock().unwrap().push((Instant::now(), e))
    })
    .unwrap();
    // A host of its own on the raw port, to answer as it likes.
    let mut port = serialport::new(path.display().to_string(), 921_600)
        .timeout(Duration::from_millis(10))
        .open_native()
        .unwrap();
    let mut frame = [0u8; MAX_ENCODED];
    let mut send = |port: &mut serialport::TTYPort, m: Message| {
        let n = encode(&m, &mut frame).unwrap();
        port.write_all(&frame[..n]).unwrap();
    };
    send(
        &mut port,
        Message::HostHello(HostHello {
            protocol_version: PROTOCOL_VERSION,
            watchdog_ms: JUDGED_MS,
        }),
    );
    let mut decoder = FrameDecoder::new();
    let mut buf = [0u8; 512];
    // Reads what came; the newest sample's seq, and whether a watchdog
    // FAULT or a sample showing the trip came.
    let mut read = |port: &mut serialport::TTYPort, newest: &mut Option<u32>| {
        let (mut fault, mut shown) = (false, false);
        let n = port.read(&mut buf).unwrap_or(0);
        for &b in &buf[..n] {
            match decoder.push(b) {
                Some(Ok(Message::Sample(s))) => {
                    *newest = Some(s.seq);
                    shown |= s.status & status::WATCHDOG_TRIPPED != 0;
                }
                Some(Ok(Message::Fault(f))) => fault |= f.code == fault_code::WATCHDOG,
                _ => {}
            }
        }
        (fault, shown)
    };
    // 300 ms answering every sample as it comes: the board drives.
    let mut newest = None;
    let start = Instant::now();
    while start.elapsed() < Duration::from_millis(300) {
        let before = newest;
        read(&mut port, &mut newest);
        if let Some(seq) = newest
            && newest != before
        {
            send(
                &mut port,
                Message::Command(Command {
                    answers_seq: seq,
                    duty: 0,
                    enable: true,
                }),
            );
        }
    }
    let c = board.counters();
    assert!(c.output_enabled && c.watchdog_trips == 0, "{c:?}");
    // Then it goes on answering every sample that comes, as briskly, but
    // each time naming the last sample it took in: a host that drives
    // blind. Not one of those feeds the watchdog.
    let frozen = newest.unwrap();
    let froze = Instant::now();
    let (mut fault, mut shown, mut commands) = (false, false, 0u64);
    while froze.elapsed() < Duration::from_millis(3 * u64::from(JUDGED_MS)) {
        let before = newest;
        let (f, s) = read(&mut port, &mut newest);
        fault |= f;
        shown |= s;
        if newest != before {
            send(
                &mut port,
                Message::Command(Command {
                    answers_seq: frozen,
                    duty: 0,
                    enable: true,
                }),
            );
            commands += 1;
        }
    }
    let c = board.counters();
    let events = events.lock().unwrap();
    let trip = events.iter().find_map(|(at, e)| match e {
        SimEvent::WatchdogTripped { since_ms } => Some((*at, *since_ms)),
        _ => None,
    });
    println!(
        "{commands} commands answering sample {frozen} after it: {} counted stale; trip {:?} after the freeze ({:?} ms without a fresh answer, watchdog {JUDGED_MS} ms)",
        c.stale_commands,
        trip.map(|(at, _)| at.saturating_duration_since(froze)),
        trip.map(|(_, ms)| ms)
    );
    assert!(commands > 200, "{commands}");
    assert_eq!(c.watchdog_trips, 1, "{c:?}");
    assert!(!c.output_enabled && c.latched, "{c:?}");
    assert!(c.stale_commands + 5 >= commands, "{c:?}");
    let (_, since_ms) = trip.expect("a watchdog trip event");
    assert!(since_ms >= u32::from(JUDGED_MS), "{since_ms}");
    assert!(fault, "no FAULT 2 reached the host");
    assert!(shown, "no sample showed WATCHDOG_TRIPPED");
}

#[test]
fn with_no_new_sample_the_driver_does_not_drive_so_a_stall_trips_the_boards_watchdog() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = link("blind");
    let events = Arc::new(Mutex::new(Vec::new()));
    let seen = Arc::clone(&events);
    let board = BoardSim::start(sim_config(&path), move |e| {
        seen.lock().unwrap().push((Instant::now(), e))
    })
    .unwrap();
    let mut rig = SerialRig::open(judged_config(path)).unwrap();
    run(&mut rig, 300);
    // The board stops sending for 2 s but reads on; the loop asks to drive
    // every period all the same.
    let before = board.counters();
    board.stall(2000);
    let stalled = Instant::now();
    let mut periods = 0;
    while stalled.elapsed() < Duration::from_millis(4 * u64::from(JUDGED_MS)) {
        drive_one(&mut rig, 0.5);
        periods += 1;
    }
    let c = board.counters();
    let trip = events.lock().unwrap().iter().find_map(|(at, e)| match e {
        SimEvent::WatchdogTripped { since_ms } => Some((*at, *since_ms)),
        _ => None,
    });
    println!(
        "stall: {periods} periods asked to drive, {} commands reached the board ({} stale); trip {:?} after the stall began, {:?} ms without a fresh answer (watchdog {JUDGED_MS} ms)",
        c.commands - before.commands,
        c.stale_commands - before.stale_commands,
        trip.map(|(at, _)| at.saturating_duration_since(stalled)),
        trip.map(|(_, ms)| ms)
    );
    assert_eq!(c.watchdog_trips, 1, "{c:?}");
    assert!(!c.output_enabled && c.latched, "{c:?}");
    // When the samples come back they show the trip: the driver latches it
    // and refuses to drive until clear_fault.
    let back = Instant::now();
    while !rig.board_faults().contains(BoardFaults::WATCHDOG) {
        assert!(
            back.elapsed() < Duration::from_secs(60),
            "the trip never reached the driver (a hang guard, not a figure)"
        );
        drive_one(&mut rig, 0.5);
    }
    let _ = rig.wait_for_sample(2_000_000);
    assert_eq!(
        rig.set_voltage(0.5).map_err(|e| e.kind()),
        Err(ErrorKind::Refused)
    );
}

#[test]
fn every_fault_report_and_trip_bit_latches_its_class_until_clear_fault() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = link("classes");
    let board = sim(&path, WireFaults::default());
    let mut rig = SerialRig::open(serial_config(path)).unwrap();
    let cases = [
        (
            "FAULT 1 with its bit",
            InjectedFault::firmware(1),
            BoardFaults::BRIDGE,
        ),
        (
            "FAULT 1 alone",
            InjectedFault::report_only(1),
            BoardFaults::BRIDGE,
        ),
        (
            "FAULT 2 with its bit",
            InjectedFault::firmware(2),
            BoardFaults::WATCHDOG,
        ),
        (
            "FAULT 2 alone",
            InjectedFault::report_only(2),
            BoardFaults::WATCHDOG,
        ),
        (
            "FAULT 3",
            InjectedFault::report_only(3),
            BoardFaults::LOAD_CELLS,
        ),
        (
            "FAULT 4",
            InjectedFault::report_only(4),
            BoardFaults::ENCODER,
        ),
        (
            "FAULT 5",
            InjectedFault::report_only(5),
            BoardFaults::PROTOCOL,
        ),
        (
            "FAULT 77",
            InjectedFault::report_only(77),
            BoardFaults::PROTOCOL,
        ),
        (
            "OVERCURRENT alone",
            InjectedFault::status_only(status::OVERCURRENT),
            BoardFaults::BRIDGE,
        ),
        (
            "WATCHDOG_TRIPPED alone",
            InjectedFault::status_only(status::WATCHDOG_TRIPPED),
            BoardFaults::WATCHDOG,
        ),
    ];
    for (name, fault, class) in cases {
        run(&mut rig, 100);
        assert!(board.counters().output_enabled, "{name}: not driving");
        assert_eq!(rig.board_faults(), BoardFaults::NONE, "{name}");
        board.inject(fault);
        let mut periods = 0;
        while rig.board_faults().is_empty() {
            assert!(periods < 5000, "{name}: never latched");
            run(&mut rig, 1);
            periods += 1;
        }
        assert_eq!(rig.board_faults(), class, "{name}");
        // Latched: driving is refused, the bridge opens, and it stays so.
        let mut refused = 0;
        for _ in 0..50 {
            let _ = rig.wait_for_sample(2_000_000);
            if rig.set_voltage(1.0).map_err(|e| e.kind()) == Err(ErrorKind::Refused) {
                refused += 1;
            }
        }
        std::thread::sleep(Duration::from_millis(5));
        let c = board.counters();
        println!(
            "{name}: latched {} within {periods} periods; {refused} of 50 drives refused",
            rig.board_faults()
        );
        assert_eq!(refused, 50, "{name}");
        assert!(!c.output_enabled, "{name}: {c:?}");
        assert_eq!(rig.board_faults(), class, "{name}");
        rig.clear_fault().unwrap();
    }
    // The warning and the count latch nothing.
    board.inject(InjectedFault::status_only(
        status::ADC_OVERRANGE | status::SAMPLES_DROPPED,
    ));
    run(&mut rig, 300);
    assert_eq!(rig.board_faults(), BoardFaults::NONE);
    assert!(board.counters().output_enabled);
}

#[test]
fn a_board_that_renumbers_its_samples_without_a_hello_latches_a_sample_stream_fault() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // A reset (seq back to 0) and a jump of 2e9 (the outside tester's
    // board: 1 999 998 500 samples counted lost, no fault).
    for (name, next) in [("reset", None), ("jump", Some(2_000_000_000u32))] {
        let path = link(&format!("renumber-{name}"));
        let board = sim(&path, WireFaults::default());
        let mut rig = SerialRig::open(serial_config(path.clone())).unwrap();
        assert!(run(&mut rig, 300) > 0);
        assert_eq!(rig.board_faults(), BoardFaults::NONE, "{name}: before");
        let before = rig.link().unwrap().lost_samples;
        board.renumber(next.unwrap_or(0));
        run(&mut rig, 300);
        let stats = rig.link().unwrap();
        eprintln!(
            "{name}: faults {:?}, lost samples {} -> {}",
            rig.board_faults(),
            before,
            stats.lost_samples
        );
        assert!(
            rig.board_faults().intersects(BoardFaults::SAMPLING),
            "{name}: {:?}",
            rig.board_faults()
        );
        // The broken step is not counted as lost samples.
        assert!(stats.lost_samples - before < 1000, "{name}: {stats:?}");
    }
}
