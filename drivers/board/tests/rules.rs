//! The board logic against each rule of docs/protocol.md (B1-B9, the
//! duty clamp, the status bits, the fault reports), and against a host
//! that cannot be trusted: any bytes, a frame cut off, a flood of
//! COMMANDs, another version, a watchdog out of range.

mod common;

use common::{Bench, raw_frame};
use daq_board::protocol::{
    BoardHello, FaultReport, Message, PROTOCOL_VERSION, message_type, status,
};
use daq_board::{BoardConfig, Event};

fn config() -> BoardConfig {
    BoardConfig::default()
}

fn board_hello(watchdog_ms: u16) -> Message {
    let d = config();
    Message::BoardHello(BoardHello {
        protocol_version: PROTOCOL_VERSION,
        board_id: d.board_id,
        sample_rate_hz: d.sample_rate_hz,
        channels: 4,
        pwm_max: d.pwm_max,
        watchdog_ms,
    })
}

fn fault(code: u16, detail: u32) -> Message {
    Message::Fault(FaultReport { code, detail })
}

/// In session with `watchdog_ms`, driving at 100 since the first sample.
fn driving(watchdog_ms: u16) -> Bench {
    let mut b = Bench::new(config());
    assert_eq!(b.hello(watchdog_ms), [board_hello(watchdog_ms)]);
    b.quiet_period();
    assert_eq!(b.command(100, true), []);
    assert_eq!(b.pins.bridge, Some(100), "B5a: applied on receipt");
    b
}

#[test]
fn b1_every_hello_is_answered_and_opens_the_bridge_and_old_commands_answer_nothing() {
    let mut b = driving(5);
    b.quiet_period();
    b.quiet_period();
    let old = b.newest.unwrap().seq;
    assert_eq!(
        b.hello(5),
        [board_hello(5)],
        "a repeated hello is answered too"
    );
    assert_eq!(b.pins.bridge, None, "the hello opened the bridge");
    assert_eq!(b.board.output(), None);
    // The host's old COMMAND, late: seq 2 is not yet numbered in the new session.
    assert_eq!(b.answer(old, 300, true), []);
    assert_eq!(b.pins.bridge, None);
    let s = b.quiet_period();
    assert_eq!((s.seq, s.status), (0, 0), "B2: seq from 0, nothing drives");
}

#[test]
fn b2_the_first_sample_comes_at_the_next_period_and_seq_counts_from_0() {
    let mut b = Bench::new(config());
    assert_eq!(b.period(), [], "nothing before a hello");
    b.hello(5);
    for want in 0..5 {
        assert_eq!(b.quiet_period().seq, want);
    }
}

#[test]
fn b3_another_version_gets_hello_then_fault_5_each_time_then_silence_with_the_bridge_open() {
    let mut b = driving(5);
    for _ in 0..3 {
        assert_eq!(
            b.hello_version(2, 5),
            [board_hello(5), fault(5, 2)],
            "B1 and B3: every refused hello is answered so"
        );
        assert_eq!(b.pins.bridge, None);
    }
    for _ in 0..200 {
        assert_eq!(b.period(), [], "silence: no SAMPLE, no FAULT");
    }
    // Nothing a host sends in that silence drives.
    for seq in 0..10 {
        assert_eq!(b.answer(seq, 500, true), []);
    }
    assert_eq!(b.pins.drives, [100]);
    assert_eq!(b.hello(5), [board_hello(5)]);
    assert_eq!(b.quiet_period().seq, 0);
}

#[test]
fn b4_seq_counts_samples_the_board_could_not_send_and_samples_dropped_says_so() {
    let mut b = Bench::new(config());
    b.hello(5);
    b.quiet_period();
    b.wire.full = true;
    for _ in 0..3 {
        assert_eq!(b.period(), []);
    }
    b.wire.full = false;
    let s = b.quiet_period();
    assert_eq!(s.seq, 4);
    assert_eq!(s.status, status::SAMPLES_DROPPED);
    assert_eq!(s.timestamp_us, 5000, "the board's clock at the sample");
    assert_eq!(
        b.quiet_period().status,
        0,
        "set in the first sample after them only"
    );
}

#[test]
fn b5_only_answers_to_the_last_3_samples_drive_and_enable_0_always_opens() {
    let mut b = Bench::new(config());
    b.hello(50);
    assert_eq!(b.answer(0, 100, true), [], "before the first sample: stale");
    assert_eq!(b.pins.bridge, None);
    for _ in 0..5 {
        b.quiet_period();
    }
    // Numbered 0..=4: fresh are 2, 3, 4.
    for (seq, fresh) in [
        (0, false),
        (1, false),
        (2, true),
        (3, true),
        (4, true),
        (5, false),
    ] {
        b.answer(seq, 0, false);
        b.wire.events.clear();
        b.answer(seq, 100 + seq as i16, true);
        assert_eq!(
            b.wire.events.first(),
            Some(&Event::Command {
                answers_seq: seq,
                fresh
            }),
            "seq {seq}"
        );
        assert_eq!(
            b.pins.bridge,
            fresh.then_some(100 + seq as i16),
            "seq {seq}"
        );
        // enable = 0 from a stale one opens the bridge.
        b.answer(seq.wrapping_add(1000), 0, false);
        assert_eq!(b.pins.bridge, None, "seq {seq}");
    }
}

#[test]
fn b5_the_duty_is_clamped_to_pwm_max_with_its_sign() {
    let mut b = driving(5);
    b.command(i16::MAX, true);
    assert_eq!(b.pins.bridge, Some(4095));
    b.command(i16::MIN, true);
    assert_eq!(b.pins.bridge, Some(-4095));
}

#[test]
fn b5_a_command_with_enable_other_than_0_or_1_is_discarded() {
    let mut b = driving(5);
    let seq = b.newest.unwrap().seq;
    let mut payload = seq.to_le_bytes().to_vec();
    payload.extend_from_slice(&0i16.to_le_bytes());
    payload.push(2);
    assert_eq!(b.bytes(&raw_frame(message_type::COMMAND, &payload)), []);
    assert_eq!(b.wire.events.last(), Some(&Event::Rejected));
    assert_eq!(b.pins.bridge, Some(100), "as if it had not come");
}

#[test]
fn b5a_the_first_sample_after_a_command_shows_it() {
    let mut b = driving(5);
    assert_eq!(b.quiet_period().status, status::OUTPUT_ENABLED);
    b.command(0, false);
    assert_eq!(b.quiet_period().status, 0);
}

#[test]
fn b6_the_watchdog_does_not_run_before_the_first_drive() {
    let mut b = Bench::new(config());
    b.hello(1);
    for _ in 0..2000 {
        let s = b.quiet_period();
        assert_eq!(s.status, 0);
    }
    assert!(
        b.wire
            .events
            .iter()
            .all(|e| !matches!(e, Event::WatchdogTripped { .. }))
    );
}

#[test]
fn b6_the_watchdog_trips_at_the_first_sample_instant_watchdog_ms_after_the_last_fresh_command() {
    for watchdog_ms in [1u16, 2, 5, 20, 100] {
        let mut b = driving(watchdog_ms);
        // The drive answered sample 0 in period 1; the samples 1 to
        // watchdog_ms are still within the watchdog.
        for _ in 0..watchdog_ms {
            let s = b.quiet_period();
            assert_eq!(
                s.status,
                status::OUTPUT_ENABLED,
                "{watchdog_ms} ms, seq {}",
                s.seq
            );
        }
        let trip = b.period();
        assert_eq!(b.pins.bridge, None, "{watchdog_ms} ms");
        match trip.as_slice() {
            [Message::Fault(f), Message::Sample(s)] => {
                assert_eq!((f.code, f.detail), (2, u32::from(watchdog_ms)));
                assert_eq!(s.seq, u32::from(watchdog_ms) + 1);
                assert_eq!(s.status, status::WATCHDOG_TRIPPED);
            }
            other => panic!("{watchdog_ms} ms: expected FAULT 2 then the sample, got {other:?}"),
        }
        assert_eq!(b.quiet_period().status, status::WATCHDOG_TRIPPED, "latched");
    }
}

#[test]
fn b6_a_host_that_repeats_an_old_answer_does_not_keep_the_bridge_driving() {
    let mut b = driving(5);
    let heard = b.newest.unwrap().seq;
    let mut tripped = false;
    for _ in 0..10 {
        let sent = b.period();
        tripped |= sent.contains(&fault(2, 5));
        // A host that no longer hears: the same old sample answered.
        b.answer(heard, 100, true);
    }
    assert!(tripped, "the watchdog opened the bridge");
    assert_eq!(b.pins.bridge, None);
    assert_eq!(
        b.pins.drives,
        [100, 100, 100],
        "only while the answer was among the last 3"
    );
}

#[test]
fn b7_a_trip_survives_a_hello_and_clear_fault_clears_without_driving() {
    let mut b = driving(5);
    for _ in 0..6 {
        b.period();
    }
    assert_eq!(b.board.trips(), status::WATCHDOG_TRIPPED);
    b.hello(5);
    let s = b.quiet_period();
    assert_eq!(
        s.status,
        status::WATCHDOG_TRIPPED,
        "B2: the first sample shows it"
    );
    b.command(100, true);
    assert_eq!(b.pins.bridge, None, "a latched trip ignores drives");
    assert_eq!(b.send(Message::ClearFault), []);
    assert_eq!(b.pins.bridge, None, "CLEAR_FAULT does not drive");
    for _ in 0..20 {
        assert_eq!(b.quiet_period().status, 0, "nor start the watchdog");
    }
    b.command(100, true);
    assert_eq!(b.pins.bridge, Some(100), "the next fresh drive does");
}

#[test]
fn b8_the_current_limit_trips_while_driving_only_latched_with_fault_1() {
    let mut b = Bench::new(BoardConfig {
        current_limit_ma: Some(2000),
        ..config()
    });
    b.hello(50);
    b.pins.current_ma = 5000;
    b.quiet_period();
    assert_eq!(b.quiet_period().status, 0, "no trip with the bridge open");
    b.pins.current_ma = 0;
    b.command(100, true);
    b.quiet_period();
    b.pins.current_ma = 2500;
    b.command(100, true);
    match b.period().as_slice() {
        [Message::Fault(f), Message::Sample(s)] => {
            assert_eq!((f.code, f.detail), (1, 2500));
            assert_eq!(s.status, status::OVERCURRENT);
        }
        other => panic!("expected FAULT 1 then the sample, got {other:?}"),
    }
    assert_eq!(b.pins.bridge, None);
    b.pins.current_ma = 0;
    b.command(100, true);
    assert_eq!(b.pins.bridge, None, "latched");
    b.send(Message::ClearFault);
    assert_eq!(b.quiet_period().status, 0);
    b.command(100, true);
    assert_eq!(b.pins.bridge, Some(100));
}

#[test]
fn b8_a_comparator_trips_through_trip_overcurrent() {
    let mut b = driving(50);
    b.board.trip_overcurrent(3100, &mut b.pins, &mut b.wire);
    assert_eq!(b.pins.bridge, None);
    assert_eq!(b.period()[0], fault(1, 3100));
    b.board.trip_overcurrent(3100, &mut b.pins, &mut b.wire);
    assert_eq!(b.period().len(), 1, "once: nothing more while open");
}

#[test]
fn b9_the_requested_watchdog_is_clamped_and_the_applied_value_announced() {
    let mut b = Bench::new(BoardConfig {
        watchdog_min_ms: 3,
        watchdog_max_ms: 40,
        ..config()
    });
    for (asked, applied) in [
        (0, 3),
        (1, 3),
        (3, 3),
        (20, 20),
        (40, 40),
        (41, 40),
        (65535, 40),
    ] {
        assert_eq!(b.hello(asked), [board_hello(applied)], "asked {asked}");
        assert_eq!(b.board.watchdog_ms(), applied);
    }
}

#[test]
fn a_config_out_of_range_is_refused_by_field() {
    for (c, field) in [
        (
            BoardConfig {
                watchdog_min_ms: 0,
                ..config()
            },
            "watchdog_min_ms",
        ),
        (
            BoardConfig {
                watchdog_max_ms: 0,
                ..config()
            },
            "watchdog_max_ms",
        ),
        (
            BoardConfig {
                pwm_max: 0,
                ..config()
            },
            "pwm_max",
        ),
        (
            BoardConfig {
                pwm_max: 40000,
                ..config()
            },
            "pwm_max",
        ),
        (
            BoardConfig {
                sample_rate_hz: 0,
                ..config()
            },
            "sample_rate_hz",
        ),
        (
            BoardConfig {
                adc_bits: 1,
                ..config()
            },
            "adc_bits",
        ),
    ] {
        let e = daq_board::Board::new(c).unwrap_err();
        assert_eq!(e.field, field);
        assert!(
            e.to_string().starts_with(&format!("{field}: expected ")),
            "{e}"
        );
    }
}

#[test]
fn sensor_failures_are_reported_before_the_sample_then_every_100_ms_after_a_clear_and_a_new_session()
 {
    let mut b = Bench::new(config());
    b.pins.encoder_fails = true;
    assert_eq!(b.period(), [], "outside a session: nothing");
    b.hello(5);
    let first = b.period();
    assert!(matches!(first.as_slice(), [Message::Fault(f), Message::Sample(_)] if f.code == 4));
    let mut reports = 0;
    for _ in 0..300 {
        reports += b
            .period()
            .iter()
            .filter(|m| matches!(m, Message::Fault(_)))
            .count();
    }
    assert_eq!(reports, 3, "every 100 ms at 1 kHz");
    b.send(Message::ClearFault);
    assert_eq!(
        b.period()[0],
        fault(4, 0),
        "again with the next sample after a clear"
    );
    b.hello(5);
    assert_eq!(b.period()[0], fault(4, 0), "and with a new session's first");
    b.pins.encoder_fails = false;
    b.pins.cells_fail = true;
    assert_eq!(b.period()[0], fault(3, 0), "another failure is news");
    b.pins.cells_fail = false;
    b.quiet_period();
}

#[test]
fn adc_overrange_shows_in_the_sample_at_the_rail_only() {
    let mut b = Bench::new(config());
    b.hello(5);
    for (adc, on) in [
        (32766, false),
        (32767, true),
        (-32768, true),
        (-32767, false),
    ] {
        b.pins.adc = [0, adc, 0, 0];
        assert_eq!(
            b.quiet_period().status & status::ADC_OVERRANGE != 0,
            on,
            "{adc}"
        );
    }
}

#[test]
fn a_flood_of_commands_applies_each_and_the_last_duty_holds() {
    let mut b = driving(5);
    for duty in 0..5000 {
        b.command(duty % 4000, true);
    }
    assert_eq!(b.pins.bridge, Some(4999 % 4000));
    assert_eq!(b.quiet_period().status, status::OUTPUT_ENABLED);
}

#[test]
fn a_host_that_vanishes_mid_frame_leaves_the_watchdog_to_open_the_bridge() {
    let mut b = driving(5);
    let mut frame = [0u8; 64];
    let seq = b.newest.unwrap().seq;
    let n = daq_board::protocol::encode(
        &Message::Command(daq_board::protocol::Command {
            answers_seq: seq,
            duty: 900,
            enable: true,
        }),
        &mut frame,
    )
    .unwrap();
    assert_eq!(b.bytes(&frame[..n - 3]), [], "cut before its end");
    assert_eq!(b.pins.bridge, Some(100), "a cut frame does nothing");
    let sent: Vec<_> = (0..6).flat_map(|_| b.period()).collect();
    assert!(sent.contains(&fault(2, 5)));
    assert_eq!(b.pins.bridge, None);
    // A new host ends the cut frame with 0x00 and says hello.
    b.bytes(&[0, 0, 0]);
    assert_eq!(b.hello(5), [board_hello(5)]);
}

#[test]
fn any_bytes_drive_nothing() {
    // A deterministic stream of noise, with valid hellos in it: nothing it
    // holds answers a sample the board numbered, so nothing drives.
    let mut b = Bench::new(config());
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    for period in 0..3000 {
        let mut noise = [0u8; 40];
        for byte in &mut noise {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            *byte = x as u8;
        }
        b.bytes(&noise);
        if period % 500 == 0 {
            b.bytes(&[0]);
            b.hello(5);
        }
        for m in b.period() {
            if let Message::Sample(s) = m {
                assert_eq!(s.status & status::OUTPUT_ENABLED, 0, "period {period}");
            }
        }
    }
    assert!(b.pins.drives.is_empty(), "{:?}", b.pins.drives);
    assert!(b.wire.events.contains(&Event::Rejected));
}
