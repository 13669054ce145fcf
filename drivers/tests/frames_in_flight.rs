//! docs/protocol.md's "Frames in flight" from the host's side: the serial
//! driver against a scripted board on a pseudo-terminal that sends what a
//! delaying link delivers. H10: a BOARD_HELLO after the first starts the
//! session anew (seq from 0 is no step back), and latches a fault only
//! when it announces otherwise or comes while the host drives. H11: after
//! CLEAR_FAULT the trip bits of the samples sent before the board read it
//! latch nothing, however many; from the first that shows the trip clear
//! they latch again, and a board that never shows it clear latches again
//! after the bound.

use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::{FromRawFd, OwnedFd};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use drivers::protocol::{
    BoardHello, FrameDecoder, MAX_ENCODED, Message, PROTOCOL_VERSION, Sample, encode, status,
};
use drivers::serial::{SerialConfig, SerialRig};
use drivers::{BoardFaults, Rig, VoltageOutput};

/// The board's end of a pty: the test writes its frames and reads the
/// host's.
struct ScriptedBoard {
    master: File,
    /// The pty's other end, held open so that the master never hangs up.
    _slave: OwnedFd,
    path: PathBuf,
    decoder: FrameDecoder,
    /// The board's clock, us: one period a sample.
    t_us: u32,
}

const HELLO: BoardHello = BoardHello {
    protocol_version: PROTOCOL_VERSION,
    board_id: 0x5eed_0001,
    sample_rate_hz: 1000,
    channels: 4,
    pwm_max: 4095,
    watchdog_ms: 50,
};

impl ScriptedBoard {
    fn new() -> Self {
        let (mut master, mut slave) = (0, 0);
        let mut name = [0 as libc::c_char; 128];
        // SAFETY: openpty fills two descriptors and a NUL-terminated name
        // into the buffers given; no termios or window size is set.
        let rc = unsafe {
            libc::openpty(
                &mut master,
                &mut slave,
                name.as_mut_ptr(),
                std::ptr::null(),
                std::ptr::null(),
            )
        };
        assert_eq!(rc, 0, "openpty: {}", std::io::Error::last_os_error());
        // SAFETY: `name` is NUL-terminated by openpty; the descriptors are
        // new and owned here alone.
        let (path, master, slave) = unsafe {
            (
                std::ffi::CStr::from_ptr(name.as_ptr())
                    .to_string_lossy()
                    .into_owned(),
                File::from_raw_fd(master),
                OwnedFd::from_raw_fd(slave),
            )
        };
        Self {
            master,
            _slave: slave,
            path: PathBuf::from(path),
            decoder: FrameDecoder::new(),
            t_us: 0,
        }
    }

    fn send(&mut self, message: &Message) {
        let mut frame = [0u8; MAX_ENCODED];
        let n = encode(message, &mut frame).unwrap();
        self.master.write_all(&frame[..n]).unwrap();
    }

    fn sample(&mut self, seq: u32, status: u16) {
        self.t_us += 1000;
        self.send(&Message::Sample(Sample {
            seq,
            timestamp_us: self.t_us,
            encoder: 0,
            adc: [3400; 4],
            status,
        }));
    }

    /// Reads the host's frames until one that `want` accepts came.
    fn wait_for(&mut self, what: &str, want: impl Fn(&Message) -> bool) {
        let end = Instant::now() + Duration::from_secs(10);
        let mut buf = [0u8; 256];
        loop {
            assert!(Instant::now() < end, "the host sent no {what}");
            let n = self.master.read(&mut buf).unwrap();
            if buf[..n]
                .iter()
                .filter_map(|b| self.decoder.push(*b))
                .any(|m| m.is_ok_and(|m| want(&m)))
            {
                return;
            }
        }
    }

    /// A host opening the port: its HOST_HELLO, answered.
    fn answer_hello(&mut self) -> SerialRig {
        let path = self.path.clone();
        std::thread::scope(|scope| {
            let host = scope.spawn(|| SerialRig::open(config(path)).unwrap());
            self.wait_for("HOST_HELLO", |m| matches!(m, Message::HostHello(_)));
            self.send(&Message::BoardHello(HELLO));
            host.join().unwrap()
        })
    }
}

fn config(port: PathBuf) -> SerialConfig {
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

/// How long the host waits for a sample the board has already sent: a
/// hang guard, not a figure (a loaded machine delivers a pty's bytes late).
const SENT_SAMPLE_WAIT_NS: u64 = 10_000_000_000;

/// The board sends `seqs` with `status`, the host takes each.
fn stream(board: &mut ScriptedBoard, rig: &mut SerialRig, seqs: std::ops::Range<u32>, status: u16) {
    for seq in seqs {
        board.sample(seq, status);
        rig.wait_for_sample(SENT_SAMPLE_WAIT_NS).unwrap();
    }
}

#[test]
fn a_later_board_hello_starts_the_session_anew_and_latches_only_under_a_drive_or_a_change() {
    let mut board = ScriptedBoard::new();
    let mut rig = board.answer_hello();
    stream(&mut board, &mut rig, 0..20, 0);
    // The answers to two more hellos the link held back: seq from 0 again.
    for _ in 0..2 {
        board.send(&Message::BoardHello(HELLO));
        stream(&mut board, &mut rig, 0..5, 0);
    }
    stream(&mut board, &mut rig, 5..300, 0);
    let link = rig.link().unwrap();
    println!(
        "two later BOARD_HELLOs while not driving: faults {}, {} lost samples",
        rig.board_faults(),
        link.lost_samples
    );
    assert_eq!(rig.board_faults(), BoardFaults::NONE);
    assert_eq!(link.lost_samples, 0, "{link:?}");

    // One while the host drives: the board opened the bridge under it.
    rig.set_voltage(1.0).unwrap();
    board.send(&Message::BoardHello(HELLO));
    stream(&mut board, &mut rig, 0..5, 0);
    println!("a BOARD_HELLO while driving: {}", rig.board_faults());
    assert_eq!(rig.board_faults(), BoardFaults::SAMPLING);
    rig.disable().unwrap();
    rig.clear_fault().unwrap();

    // One that announces another board's figures.
    board.send(&Message::BoardHello(BoardHello {
        pwm_max: 1000,
        ..HELLO
    }));
    stream(&mut board, &mut rig, 0..5, 0);
    println!("a BOARD_HELLO of other figures: {}", rig.board_faults());
    assert_eq!(rig.board_faults(), BoardFaults::PROTOCOL);
}

#[test]
fn trip_bits_in_flight_after_clear_fault_latch_nothing_until_the_board_shows_it_read_it() {
    let mut board = ScriptedBoard::new();
    let mut rig = board.answer_hello();
    let tripped = status::WATCHDOG_TRIPPED;
    stream(&mut board, &mut rig, 0..10, 0);
    stream(&mut board, &mut rig, 10..20, tripped);
    assert_eq!(rig.board_faults(), BoardFaults::WATCHDOG);

    // 200 samples in flight (twenty times what the driver once allowed)
    // still show the trip after the CLEAR_FAULT went out.
    rig.clear_fault().unwrap();
    board.wait_for("CLEAR_FAULT", |m| matches!(m, Message::ClearFault));
    stream(&mut board, &mut rig, 20..220, tripped);
    println!(
        "200 tripped samples in flight after CLEAR_FAULT: {}",
        rig.board_faults()
    );
    assert_eq!(rig.board_faults(), BoardFaults::NONE);
    // The first that shows the trip clear: the board read it. A trip bit
    // after it is a new trip, latched.
    stream(&mut board, &mut rig, 220..230, 0);
    assert_eq!(rig.board_faults(), BoardFaults::NONE);
    stream(&mut board, &mut rig, 230..231, status::OVERCURRENT);
    println!(
        "a trip bit after the board showed the clear: {}",
        rig.board_faults()
    );
    assert_eq!(rig.board_faults(), BoardFaults::BRIDGE);

    // A board that never shows it clear did not read it: after the
    // handshake's second of samples the bits latch again.
    rig.clear_fault().unwrap();
    stream(&mut board, &mut rig, 231..1231, status::OVERCURRENT);
    assert_eq!(rig.board_faults(), BoardFaults::NONE, "within the bound");
    stream(&mut board, &mut rig, 1231..1233, status::OVERCURRENT);
    println!(
        "still tripped 1000 samples after CLEAR_FAULT: {}",
        rig.board_faults()
    );
    assert_eq!(rig.board_faults(), BoardFaults::BRIDGE);
}
