//! docs/protocol.md's "Conformance" sequences, read out of the page
//! itself: every frame decodes to exactly the message written beside it
//! and encodes back to the same bytes (the host codec), and the emulator's
//! firmware, stepped a period at a time and fed the host's frames, sends
//! exactly the board's frames in the same periods (every field but a
//! SAMPLE's `adc`, the emulated cells' noise).

use drivers::board_sim::{BoardSimConfig, Firmware, InjectedFault};
use drivers::protocol::{FrameDecoder, MAX_ENCODED, Message, encode, fault_code, status};

/// One line of a sequence.
#[derive(Debug, Clone, PartialEq)]
enum Step {
    /// A frame from the host: its bytes and what the doc says they are.
    Host(Vec<u8>, String),
    /// A frame from the board.
    Board(Vec<u8>, String),
    /// The board's next sample instant.
    Period(u32),
    /// The bridge's current passes its limit (mA).
    Overcurrent(u32),
}

/// The ```frames blocks of the page, each a list of steps; a line that
/// does not parse fails the test, naming it.
fn sequences(doc: &str) -> Vec<Vec<Step>> {
    let mut out = Vec::new();
    let mut block: Option<Vec<Step>> = None;
    for (n, line) in doc.lines().enumerate() {
        let at = n + 1;
        match (&mut block, line.trim_end()) {
            (None, "```frames") => block = Some(Vec::new()),
            (Some(_), "```") => out.push(block.take().unwrap()),
            (Some(steps), text) => steps
                .push(parse(text).unwrap_or_else(|e| panic!("docs/protocol.md:{at}: {e}: {text}"))),
            (None, _) => {}
        }
    }
    assert!(
        block.is_none(),
        "docs/protocol.md: a ```frames block is not closed"
    );
    out
}

fn parse(line: &str) -> Result<Step, String> {
    let line = line.split(" # ").next().unwrap_or("").trim_end();
    if let Some(n) = line.strip_prefix("-- period ") {
        return n
            .parse()
            .map(Step::Period)
            .map_err(|_| format!("expected a period number, got {n:?}"));
    }
    if let Some(rest) = line.strip_prefix("!! overcurrent ") {
        let ma = rest
            .strip_suffix(" mA")
            .and_then(|n| n.parse().ok())
            .ok_or_else(|| format!("expected `N mA`, got {rest:?}"))?;
        return Ok(Step::Overcurrent(ma));
    }
    let (side, rest) = line
        .split_once(' ')
        .ok_or("expected `host`, `board`, `-- period N` or `!! overcurrent N mA`")?;
    let mut bytes = Vec::new();
    let mut words = rest.split_whitespace().peekable();
    while let Some(w) = words.peek() {
        let Ok(b) = u8::from_str_radix(w, 16) else {
            break;
        };
        if w.len() != 2 {
            break;
        }
        bytes.push(b);
        words.next();
    }
    let said = words.collect::<Vec<_>>().join(" ");
    if bytes.is_empty() || said.is_empty() {
        return Err("expected hex bytes, then what they are".into());
    }
    match side {
        "host" => Ok(Step::Host(bytes, said)),
        "board" => Ok(Step::Board(bytes, said)),
        other => Err(format!("expected `host` or `board`, got {other:?}")),
    }
}

fn status_text(bits: u16) -> String {
    let names = [
        (status::OUTPUT_ENABLED, "OUTPUT_ENABLED"),
        (status::OVERCURRENT, "OVERCURRENT"),
        (status::WATCHDOG_TRIPPED, "WATCHDOG_TRIPPED"),
        (status::ADC_OVERRANGE, "ADC_OVERRANGE"),
        (status::SAMPLES_DROPPED, "SAMPLES_DROPPED"),
    ];
    if bits == 0 {
        return "0".into();
    }
    names
        .iter()
        .filter(|(bit, _)| bits & bit != 0)
        .map(|(_, name)| *name)
        .collect::<Vec<_>>()
        .join("+")
}

fn code_text(code: u16) -> &'static str {
    match code {
        fault_code::OVERCURRENT => "overcurrent",
        fault_code::WATCHDOG => "watchdog",
        fault_code::ADC => "ADC failure",
        fault_code::ENCODER => "encoder failure",
        fault_code::VERSION => "version refused",
        _ => "unknown",
    }
}

/// What the doc writes beside a frame: every field.
fn describe(m: &Message) -> String {
    match m {
        Message::BoardHello(h) => format!(
            "BOARD_HELLO version {}, id {:#010x}, {} Hz, {} channels, pwm_max {}, watchdog {} ms",
            h.protocol_version, h.board_id, h.sample_rate_hz, h.channels, h.pwm_max, h.watchdog_ms
        ),
        Message::Sample(s) => format!(
            "SAMPLE seq {}, t {} us, encoder {}, adc {} {} {} {}, status {}",
            s.seq,
            s.timestamp_us,
            s.encoder,
            s.adc[0],
            s.adc[1],
            s.adc[2],
            s.adc[3],
            status_text(s.status)
        ),
        Message::Fault(f) => format!(
            "FAULT code {} ({}), detail {}",
            f.code,
            code_text(f.code),
            f.detail
        ),
        Message::HostHello(h) => format!(
            "HOST_HELLO version {}, watchdog {} ms",
            h.protocol_version, h.watchdog_ms
        ),
        Message::Command(c) => format!(
            "COMMAND answers {}, duty {}, enable {}",
            c.answers_seq,
            c.duty,
            u8::from(c.enable)
        ),
        Message::ClearFault => "CLEAR_FAULT".into(),
    }
}

/// The one message of a line's bytes (leading 0x00 allowed).
fn decode_one(bytes: &[u8]) -> Message {
    let mut decoder = FrameDecoder::new();
    let got: Vec<_> = bytes.iter().filter_map(|b| decoder.push(*b)).collect();
    match got.as_slice() {
        [Ok(m)] => *m,
        other => panic!("{}: expected one valid frame, got {other:?}", hex(bytes)),
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// What the emulator sent, frame by frame.
fn frames(bytes: &[u8]) -> Vec<Message> {
    let mut decoder = FrameDecoder::new();
    bytes
        .iter()
        .filter_map(|b| decoder.push(*b))
        .map(|f| f.expect("the emulator sends valid frames"))
        .collect()
}

/// A SAMPLE's `adc` is the emulated cells' noise: not compared.
fn without_adc(m: Message) -> Message {
    match m {
        Message::Sample(mut s) => {
            s.adc = [0; 4];
            Message::Sample(s)
        }
        other => other,
    }
}

fn page() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/protocol.md"))
        .expect("docs/protocol.md")
}

#[test]
fn every_frame_of_the_conformance_sequences_is_what_the_doc_says_it_is() {
    let sequences = sequences(&page());
    println!("{} sequences", sequences.len());
    assert_eq!(
        sequences.len(),
        7,
        "normal, stall, fault, reconnect, refusal, repeated hello, clear in flight"
    );
    let mut checked = 0;
    for step in sequences.iter().flatten() {
        let (Step::Host(bytes, said) | Step::Board(bytes, said)) = step else {
            continue;
        };
        let message = decode_one(bytes);
        assert_eq!(&describe(&message), said, "{}", hex(bytes));
        // And back: the frame is the encoding of that message (after the
        // leading 0x00 a sender may put before it).
        let mut wire = [0u8; MAX_ENCODED];
        let n = encode(&message, &mut wire).unwrap();
        let body = &bytes[bytes.iter().take_while(|b| **b == 0).count()..];
        assert_eq!(hex(&wire[..n]), hex(body), "{said}");
        checked += 1;
    }
    println!("{checked} frames decoded and encoded back");
}

#[test]
fn the_emulator_sends_exactly_the_boards_frames_of_each_sequence() {
    for (i, sequence) in sequences(&page()).iter().enumerate() {
        let mut firmware = Firmware::new(BoardSimConfig::default(), |_| {}).unwrap();
        let mut periods = 0;
        // What the board is to send next, and what it has sent, in the
        // current period or after the current host frame.
        let mut expected = Vec::new();
        let mut sent = Vec::new();
        let compare = |expected: &mut Vec<Message>, sent: &mut Vec<Message>, at: &str| {
            let want: Vec<_> = expected.drain(..).map(without_adc).collect();
            let got: Vec<_> = sent.drain(..).map(without_adc).collect();
            assert_eq!(
                got.iter().map(describe).collect::<Vec<_>>(),
                want.iter().map(describe).collect::<Vec<_>>(),
                "sequence {} ({at}): the emulator sent otherwise than the doc",
                i + 1
            );
        };
        let mut at = String::from("at the start");
        for step in sequence {
            match step {
                Step::Board(bytes, _) => expected.push(decode_one(bytes)),
                Step::Host(bytes, said) => {
                    compare(&mut expected, &mut sent, &at);
                    firmware.receive(bytes);
                    sent.extend(frames(&firmware.take_sent()));
                    at = format!("after {said}");
                }
                Step::Period(n) => {
                    compare(&mut expected, &mut sent, &at);
                    periods += 1;
                    assert_eq!(*n, periods, "sequence {}: periods out of order", i + 1);
                    firmware.period();
                    sent.extend(frames(&firmware.take_sent()));
                    at = format!("period {n}");
                }
                Step::Overcurrent(ma) => {
                    compare(&mut expected, &mut sent, &at);
                    firmware.inject(InjectedFault {
                        report: Some((fault_code::OVERCURRENT, *ma)),
                        status: status::OVERCURRENT,
                    });
                }
            }
        }
        compare(&mut expected, &mut sent, &at);
        println!(
            "sequence {}: {} steps, {periods} periods, emulator as the doc; {:?}",
            i + 1,
            sequence.len(),
            firmware.counters()
        );
    }
}
