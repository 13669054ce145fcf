//! The emulated board's firmware (`drivers::board_sim::Firmware`, the
//! code `daq-board-sim` runs, stepped here period by period with no clock)
//! against the rules of docs/protocol.md: the watchdog runs only while the
//! bridge drives and trips exactly when the doc says, a HOST_HELLO opens
//! the bridge but clears no trip, CLEAR_FAULT clears without driving, out
//! of range duties are clamped, a host of another version is refused, the
//! requested watchdog is clamped and announced, and each session starts
//! with the body upright.

use drivers::board_sim::{BoardSimConfig, Firmware, InjectedFault};
use drivers::protocol::{
    BoardHello, Command, FaultReport, FrameDecoder, HostHello, MAX_ENCODED, Message,
    PROTOCOL_VERSION, Sample, encode, fault_code, status,
};

/// A host on the firmware's wire.
struct Bench {
    firmware: Firmware,
    decoder: FrameDecoder,
    /// The newest sample seen.
    newest: Option<Sample>,
}

impl Bench {
    fn new(config: BoardSimConfig) -> Self {
        Self {
            firmware: Firmware::new(config, |_| {}).unwrap(),
            decoder: FrameDecoder::new(),
            newest: None,
        }
    }

    /// Sends `message`; returns what the board answered at once.
    fn send(&mut self, message: Message) -> Vec<Message> {
        let mut frame = [0u8; MAX_ENCODED];
        let n = encode(&message, &mut frame).unwrap();
        self.firmware.receive(&frame[..n]);
        self.sent()
    }

    fn hello(&mut self, watchdog_ms: u16) -> Vec<Message> {
        self.send(Message::HostHello(HostHello {
            protocol_version: PROTOCOL_VERSION,
            watchdog_ms,
        }))
    }

    /// A COMMAND answering the newest sample.
    fn command(&mut self, duty: i16, enable: bool) -> Vec<Message> {
        let answers_seq = self.newest.expect("a sample to answer").seq;
        self.send(Message::Command(Command {
            answers_seq,
            duty,
            enable,
        }))
    }

    /// One sample period; what the board sent in it.
    fn period(&mut self) -> Vec<Message> {
        self.firmware.period();
        self.sent()
    }

    fn sent(&mut self) -> Vec<Message> {
        let bytes = self.firmware.take_sent();
        let mut out = Vec::new();
        for b in bytes {
            if let Some(frame) = self.decoder.push(b) {
                let message = frame.expect("the board sends only valid frames");
                if let Message::Sample(s) = message {
                    self.newest = Some(s);
                }
                out.push(message);
            }
        }
        out
    }

    /// The one sample of a period with nothing else in it.
    fn quiet_period(&mut self) -> Sample {
        match self.period().as_slice() {
            [Message::Sample(s)] => *s,
            other => panic!("expected a sample alone, got {other:?}"),
        }
    }
}

fn board_hello(watchdog_ms: u16) -> Message {
    let d = BoardSimConfig::default();
    Message::BoardHello(BoardHello {
        protocol_version: PROTOCOL_VERSION,
        board_id: d.board_id,
        sample_rate_hz: d.rate_hz,
        channels: 4,
        pwm_max: d.pwm_max,
        watchdog_ms,
    })
}

/// A bench in session with the watchdog `watchdog_ms`, driving since the
/// first sample's answer.
fn driving(watchdog_ms: u16) -> Bench {
    let mut bench = Bench::new(BoardSimConfig::default());
    assert_eq!(bench.hello(watchdog_ms), [board_hello(watchdog_ms)]);
    bench.quiet_period();
    assert_eq!(bench.command(100, true), []);
    bench
}

#[test]
fn the_watchdog_does_not_run_before_the_first_drive_however_long_the_host_waits() {
    let mut bench = Bench::new(BoardSimConfig::default());
    bench.hello(5);
    // 100 s of samples and not one COMMAND.
    for _ in 0..100_000 {
        let s = bench.quiet_period();
        assert_eq!(s.status, 0, "seq {}", s.seq);
    }
    // Then answers with the bridge open, then silence again.
    for _ in 0..100 {
        bench.command(0, false);
        bench.quiet_period();
    }
    for _ in 0..10_000 {
        assert_eq!(bench.quiet_period().status, 0);
    }
    let c = bench.firmware.counters();
    println!("{c:?}");
    assert_eq!((c.fault_reports, c.watchdog_trips), (0, 0));
    // The first drive is obeyed: nothing was latched.
    bench.command(100, true);
    assert_eq!(bench.quiet_period().status, status::OUTPUT_ENABLED);
}

#[test]
fn once_driven_the_watchdog_trips_at_the_first_sample_instant_watchdog_ms_after_the_last_fresh_command()
 {
    for watchdog_ms in [1, 5, 50] {
        let mut bench = driving(watchdog_ms);
        // The COMMAND came within period 1; period 1 + watchdog_ms ends
        // less than watchdog_ms after it, the next at least watchdog_ms.
        for k in 0..watchdog_ms {
            let s = bench.quiet_period();
            assert_eq!(
                s.status,
                status::OUTPUT_ENABLED,
                "{watchdog_ms} ms: period {k}"
            );
        }
        let got = bench.period();
        println!("watchdog {watchdog_ms} ms: {got:?}");
        let [Message::Fault(f), Message::Sample(s)] = got.as_slice() else {
            panic!("{watchdog_ms} ms: expected FAULT 2 and a sample, got {got:?}");
        };
        assert_eq!(
            *f,
            FaultReport {
                code: fault_code::WATCHDOG,
                detail: u32::from(watchdog_ms)
            }
        );
        assert_eq!(s.status, status::WATCHDOG_TRIPPED);
        // Latched: reported once, shown in every sample, no drive obeyed.
        for _ in 0..100 {
            bench.command(100, true);
            assert_eq!(bench.quiet_period().status, status::WATCHDOG_TRIPPED);
        }
        assert_eq!(bench.firmware.counters().watchdog_trips, 1);
    }
}

#[test]
fn only_answers_to_the_last_3_samples_feed_the_watchdog() {
    // An answer to each newest sample, or to the one 2 before it, feeds it
    // for as long as it comes.
    for behind in [0, 2] {
        let mut bench = driving(5);
        for _ in 0..1000 {
            let s = bench.quiet_period();
            assert_eq!(s.status, status::OUTPUT_ENABLED, "{behind} behind");
            bench.send(Message::Command(Command {
                answers_seq: s.seq.wrapping_sub(behind),
                duty: 100,
                enable: true,
            }));
        }
    }
    // One 3 behind is stale: ignored, and the watchdog trips on time.
    let mut bench = driving(5);
    let mut periods = 0;
    loop {
        let got = bench.period();
        periods += 1;
        if got.contains(&Message::Fault(FaultReport {
            code: fault_code::WATCHDOG,
            detail: 5,
        })) {
            break;
        }
        assert!(periods <= 5, "{got:?}");
        let seq = bench.newest.unwrap().seq;
        bench.send(Message::Command(Command {
            answers_seq: seq.wrapping_sub(3),
            duty: 100,
            enable: true,
        }));
    }
    let c = bench.firmware.counters();
    println!("3 behind: tripped in period {periods} after the drive; {c:?}");
    assert_eq!(periods, 6);
    assert_eq!(c.stale_commands, 5);
    // A stale COMMAND with enable = 0 still opens the bridge.
    let mut bench = driving(5);
    bench.quiet_period();
    bench.send(Message::Command(Command {
        answers_seq: 1_000_000,
        duty: 0,
        enable: false,
    }));
    assert_eq!(bench.quiet_period().status, 0);
}

#[test]
fn a_host_hello_opens_the_bridge_but_clears_no_trip_and_clear_fault_clears_without_driving() {
    let mut bench = driving(5);
    bench.quiet_period();
    // A new HOST_HELLO while driving: the bridge opens, seq starts at 0.
    assert_eq!(bench.hello(5), [board_hello(5)]);
    let s = bench.quiet_period();
    assert_eq!((s.seq, s.status), (0, 0));
    // Driven again, then a silence: the trip survives the next session.
    bench.command(100, true);
    while !bench
        .period()
        .iter()
        .any(|m| matches!(m, Message::Fault(_)))
    {}
    bench.hello(5);
    let s = bench.quiet_period();
    assert_eq!((s.seq, s.status), (0, status::WATCHDOG_TRIPPED));
    // CLEAR_FAULT clears it; the bridge stays open and the watchdog with it.
    assert_eq!(bench.send(Message::ClearFault), []);
    for _ in 0..1000 {
        assert_eq!(bench.quiet_period().status, 0);
    }
    // A fresh drive after it is obeyed, and the watchdog starts from it.
    bench.command(100, true);
    for _ in 0..5 {
        assert_eq!(bench.quiet_period().status, status::OUTPUT_ENABLED);
    }
    assert!(matches!(
        bench.period().as_slice(),
        [Message::Fault(_), Message::Sample(_)]
    ));
    // An overcurrent trip likewise.
    let mut bench = driving(50);
    bench
        .firmware
        .inject(InjectedFault::firmware(fault_code::OVERCURRENT));
    let got = bench.period();
    assert!(
        matches!(got.as_slice(), [Message::Fault(f), Message::Sample(s)]
            if f.code == fault_code::OVERCURRENT && s.status == status::OVERCURRENT),
        "{got:?}"
    );
    bench.hello(50);
    assert_eq!(bench.quiet_period().status, status::OVERCURRENT);
    bench.send(Message::ClearFault);
    assert_eq!(bench.quiet_period().status, 0);
}

/// The body's angle after `periods` of `duty` from a new session.
fn angle_after(duty: i16, periods: usize) -> f64 {
    let mut bench = Bench::new(BoardSimConfig::default());
    bench.hello(50);
    bench.quiet_period();
    for _ in 0..periods {
        bench.command(duty, true);
        bench.quiet_period();
    }
    bench.firmware.counters().q_rad
}

#[test]
fn a_duty_out_of_range_is_clamped_to_full_scale() {
    let full = BoardSimConfig::default().pwm_max as i16;
    let (clamped, at_full) = (angle_after(i16::MAX, 100), angle_after(full, 100));
    let (clamped_neg, at_full_neg) = (angle_after(i16::MIN, 100), angle_after(-full, 100));
    println!(
        "after 100 ms: duty {} -> {clamped} rad, {full} -> {at_full} rad; {} -> {clamped_neg} rad, {} -> {at_full_neg} rad",
        i16::MAX,
        i16::MIN,
        -full
    );
    assert!(
        at_full > 0.0,
        "a positive duty drives towards positive counts"
    );
    assert_eq!(clamped, at_full);
    assert_eq!(clamped_neg, at_full_neg);
}

#[test]
fn a_host_of_another_version_gets_board_hello_then_fault_5_then_silence() {
    let mut bench = Bench::new(BoardSimConfig::default());
    let got = bench.send(Message::HostHello(HostHello {
        protocol_version: 7,
        watchdog_ms: 5,
    }));
    assert_eq!(
        got,
        [
            board_hello(5),
            Message::Fault(FaultReport {
                code: fault_code::VERSION,
                detail: 7
            })
        ]
    );
    for _ in 0..1000 {
        assert_eq!(bench.period(), []);
    }
    // No COMMAND drives outside a session.
    bench.send(Message::Command(Command {
        answers_seq: 0,
        duty: 100,
        enable: true,
    }));
    bench.period();
    assert!(!bench.firmware.counters().output_enabled);
    // A HOST_HELLO of its version starts a session.
    bench.hello(5);
    assert_eq!(bench.quiet_period().seq, 0);
}

#[test]
fn the_requested_watchdog_is_clamped_and_the_applied_value_announced() {
    let max = BoardSimConfig::default().watchdog_max_ms;
    for (asked, applied) in [(0, 1), (1, 1), (5, 5), (max, max), (u16::MAX, max)] {
        let mut bench = Bench::new(BoardSimConfig::default());
        assert_eq!(bench.hello(asked), [board_hello(applied)], "asked {asked}");
    }
}

#[test]
fn each_session_starts_with_the_body_upright_and_held_until_the_bridge_drives() {
    let mut bench = driving(50);
    for _ in 0..300 {
        bench.command(2000, true);
        bench.quiet_period();
    }
    let moved = bench.newest.unwrap().encoder;
    assert!(moved > 100, "the body did not move: {moved} counts");
    // A new session: upright again, and held while the host does not drive.
    bench.hello(50);
    for _ in 0..2000 {
        let s = bench.quiet_period();
        assert_eq!(s.encoder, 0, "seq {}", s.seq);
    }
    println!("{moved} counts after 300 ms of drive; 0 for the 2000 samples of the next session");
}

/// The emulator's operator (not a protocol rule): with the bridge open, a
/// CLEAR_FAULT finds the body stood up and held, as at a session's start.
#[test]
fn the_emulators_operator_stands_the_body_up_at_a_clear_fault_with_the_bridge_open() {
    let mut bench = driving(50);
    for _ in 0..300 {
        bench.command(2000, true);
        bench.quiet_period();
    }
    bench.command(0, false);
    let fallen = bench.quiet_period().encoder;
    assert!(fallen > 100, "the body did not move: {fallen} counts");
    bench.send(Message::ClearFault);
    for _ in 0..500 {
        let s = bench.quiet_period();
        assert_eq!(s.encoder, 0, "seq {}", s.seq);
    }
    println!("{fallen} counts before the clear; 0 for the 500 samples after it");
}
