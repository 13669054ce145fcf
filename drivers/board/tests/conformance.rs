//! docs/protocol.md's "Conformance" sequences, read out of the page, run
//! against the board logic itself: fed the host's frames, stepped a period
//! at a time, it sends exactly the board's frames in the same periods,
//! field for field (a SAMPLE's `adc` is the hardware's reading: the bench
//! reads back the doc's own). A `!! overcurrent N mA` line sets the
//! current sense to N mA, above the bench's 2000 mA limit.

mod common;

use common::Bench;
use daq_board::BoardConfig;
use daq_board::protocol::{FrameDecoder, Message};

/// One line of a sequence.
enum Step {
    Host(Vec<u8>),
    Board(Message),
    Period(u32),
    Overcurrent(u32),
}

/// The frames of a line: the hex bytes up to the first word that is not one.
fn hex_bytes(rest: &str) -> Vec<u8> {
    rest.split_whitespace()
        .take_while(|w| w.len() == 2 && u8::from_str_radix(w, 16).is_ok())
        .map(|w| u8::from_str_radix(w, 16).unwrap())
        .collect()
}

fn decode_one(bytes: &[u8], at: usize) -> Message {
    let mut decoder = FrameDecoder::new();
    let got: Vec<_> = bytes.iter().filter_map(|b| decoder.push(*b)).collect();
    match got.as_slice() {
        [Ok(m)] => *m,
        other => panic!("docs/protocol.md:{at}: expected one valid frame, got {other:?}"),
    }
}

/// The ```frames blocks of the page.
fn sequences() -> Vec<Vec<Step>> {
    let doc = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../docs/protocol.md"
    ))
    .expect("docs/protocol.md");
    let mut out = Vec::new();
    let mut block: Option<Vec<Step>> = None;
    for (n, line) in doc.lines().enumerate() {
        let at = n + 1;
        let line = line.split(" # ").next().unwrap_or("").trim_end();
        match (&mut block, line) {
            (None, "```frames") => block = Some(Vec::new()),
            (Some(_), "```") => out.push(block.take().unwrap()),
            (Some(steps), text) => {
                let step = if let Some(p) = text.strip_prefix("-- period ") {
                    Step::Period(p.parse().expect("a period number"))
                } else if let Some(ma) = text.strip_prefix("!! overcurrent ") {
                    Step::Overcurrent(ma.trim_end_matches(" mA").parse().expect("N mA"))
                } else if let Some(rest) = text.strip_prefix("host ") {
                    Step::Host(hex_bytes(rest))
                } else if let Some(rest) = text.strip_prefix("board ") {
                    Step::Board(decode_one(&hex_bytes(rest), at))
                } else {
                    panic!("docs/protocol.md:{at}: not a step: {text}")
                };
                steps.push(step);
            }
            (None, _) => {}
        }
    }
    out
}

#[test]
fn the_board_logic_sends_exactly_the_boards_frames_of_each_sequence() {
    let sequences = sequences();
    assert!(sequences.len() >= 5, "found {} sequences", sequences.len());
    for (i, sequence) in sequences.iter().enumerate() {
        let mut bench = Bench::new(BoardConfig {
            current_limit_ma: Some(2000),
            ..BoardConfig::default()
        });
        let mut expected: Vec<Message> = Vec::new();
        let mut sent: Vec<Message> = Vec::new();
        let mut at = String::from("at the start");
        let compare = |expected: &mut Vec<Message>, sent: &mut Vec<Message>, at: &str| {
            assert_eq!(sent, expected, "sequence {} ({at})", i + 1);
            expected.clear();
            sent.clear();
        };
        let mut periods = 0;
        for step in sequence {
            match step {
                Step::Board(m) => expected.push(*m),
                Step::Host(bytes) => {
                    compare(&mut expected, &mut sent, &at);
                    sent.extend(bench.bytes(bytes));
                    at = format!("after host frame {bytes:02x?}");
                }
                Step::Period(n) => {
                    compare(&mut expected, &mut sent, &at);
                    periods += 1;
                    assert_eq!(*n, periods, "sequence {}: periods in order", i + 1);
                    // The next period's sample, read ahead for the cells.
                    expected_adc(sequence, step, &mut bench);
                    sent.extend(bench.period());
                    at = format!("period {n}");
                }
                Step::Overcurrent(ma) => {
                    compare(&mut expected, &mut sent, &at);
                    bench.pins.current_ma = *ma;
                }
            }
        }
        compare(&mut expected, &mut sent, &at);
        println!(
            "sequence {}: {} steps, {periods} periods, the board logic as the doc",
            i + 1,
            sequence.len()
        );
    }
}

/// Sets the bench's cells to the `adc` of the first SAMPLE the doc shows
/// after the period step `at`.
fn expected_adc(sequence: &[Step], at: &Step, bench: &mut Bench) {
    let start = sequence
        .iter()
        .position(|s| std::ptr::eq(s, at))
        .expect("the step is in its sequence");
    let next = sequence[start + 1..]
        .iter()
        .take_while(|s| !matches!(s, Step::Period(_)))
        .find_map(|s| match s {
            Step::Board(Message::Sample(sample)) => Some(sample.adc),
            _ => None,
        });
    if let Some(adc) = next {
        bench.pins.adc = adc;
    }
}
