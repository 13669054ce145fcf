//! Any bytes from the host into the board logic, with sample periods in
//! between: it must never panic, never drive the bridge outside a session
//! or with a trip latched, never drive more often than fresh COMMANDs
//! came, tell its hardware exactly what it believes the bridge does, and
//! send only valid frames, one SAMPLE a period in a session with `seq`
//! +1 each.
//!
//! The input's first byte sets how many host bytes come between two
//! sample periods (1 to 64), its second the current the sense reads
//! (x 20 mA, against a 2000 mA limit); the rest is what the host sends.

#![no_main]

use drivers::CELL_COUNT;
use drivers::board::{
    Board, BoardConfig, CellAdc, Clock, CurrentSense, Event, HBridge, Outbox, Quadrature,
    SensorFailed,
};
use drivers::protocol::{FrameDecoder, Message};
use libfuzzer_sys::fuzz_target;

#[derive(Default)]
struct Pins {
    bridge: Option<i16>,
    drives: u64,
    current_ma: u32,
    us: u32,
}

impl Quadrature for Pins {
    fn count(&mut self) -> Result<i32, SensorFailed> {
        Ok(self.us as i32)
    }
}
impl CellAdc for Pins {
    fn read(&mut self, raw: &mut [i32; CELL_COUNT]) -> Result<(), SensorFailed> {
        *raw = [self.us as i32 & 0xffff; CELL_COUNT];
        Ok(())
    }
}
impl HBridge for Pins {
    fn drive(&mut self, duty: i16) {
        self.bridge = Some(duty);
        self.drives += 1;
    }
    fn open(&mut self) {
        self.bridge = None;
    }
}
impl CurrentSense for Pins {
    fn current_ma(&mut self) -> u32 {
        self.current_ma
    }
}
impl Clock for Pins {
    fn now_us(&mut self) -> u32 {
        self.us
    }
}

#[derive(Default)]
struct Wire {
    decoder: FrameDecoder,
    fresh_commands: u64,
    samples: Vec<u32>,
}

impl Outbox for Wire {
    fn send(&mut self, message: &Message, frame: &[u8]) -> bool {
        let got: Vec<_> = frame.iter().filter_map(|b| self.decoder.push(*b)).collect();
        assert_eq!(got, [Ok(*message)], "the board sends only valid frames");
        if let Message::Sample(s) = message {
            self.samples.push(s.seq);
        }
        true
    }
    fn event(&mut self, event: Event) {
        if let Event::Command { fresh: true, .. } = event {
            self.fresh_commands += 1;
        }
    }
}

fn check(board: &Board, pins: &Pins, wire: &Wire) {
    assert_eq!(pins.bridge, board.output(), "the hardware is told what the board believes");
    if board.output().is_some() {
        assert!(board.in_session(), "drives only in a session");
        assert_eq!(board.trips(), 0, "drives only with nothing latched");
    }
    assert!(pins.drives <= wire.fresh_commands, "only fresh COMMANDs drive");
    if let Some(d) = board.output() {
        assert!(d.unsigned_abs() <= board.config().pwm_max, "the duty is clamped");
    }
}

fuzz_target!(|data: &[u8]| {
    let [spacing, current, host @ ..] = data else {
        return;
    };
    let config = BoardConfig {
        current_limit_ma: Some(2000),
        ..BoardConfig::default()
    };
    let mut board = Board::new(config).expect("the default configuration is valid");
    let mut pins = Pins {
        current_ma: u32::from(*current) * 20,
        ..Pins::default()
    };
    let mut wire = Wire::default();
    for chunk in host.chunks(usize::from(spacing % 64) + 1) {
        board.on_bytes(chunk, &mut pins, &mut wire);
        check(&board, &pins, &wire);
        let before = wire.samples.len();
        let session = board.in_session();
        pins.us = pins.us.wrapping_add(1000);
        board.period(&mut pins, &mut wire);
        check(&board, &pins, &wire);
        assert_eq!(wire.samples.len(), before + usize::from(session), "one SAMPLE a period in a session");
        if let [.., a, b] = wire.samples[..]
            && session
            && before > 0
        {
            assert!(b == 0 || b == a.wrapping_add(1), "seq +1 a period (or 0 for a new session)");
        }
    }
});
