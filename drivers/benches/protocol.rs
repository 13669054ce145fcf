//! The wire protocol's cost and size: encode and decode rates, and the
//! bytes per 1 kHz tick in each direction with the link budget.
//!
//! `cargo bench -p drivers --bench protocol`

use std::hint::black_box;
use std::time::Instant;

use drivers::protocol::{Command, FrameDecoder, MAX_ENCODED, Message, Sample, encode};

fn sample(k: u32) -> Message {
    Message::Sample(Sample {
        seq: k,
        timestamp_us: k.wrapping_mul(1000),
        encoder: (k % 4000) as i32 - 2000,
        adc: [3412 + (k % 7) as i32, 3509, 3422 - (k % 5) as i32, 3341],
        status: 1,
    })
}

fn main() {
    if std::env::args().any(|a| a == "--test" || a == "--list") {
        return; // `cargo test --benches` smoke run: nothing to measure.
    }
    let n = 2_000_000u32;
    let mut out = [0u8; MAX_ENCODED];
    // Encode.
    let start = Instant::now();
    let mut bytes = 0usize;
    for k in 0..n {
        bytes += encode(black_box(&sample(k)), &mut out).unwrap();
        black_box(&out);
    }
    let encode_s = start.elapsed().as_secs_f64();
    let sample_bytes = bytes as f64 / f64::from(n);
    // Decode a stream of the same frames.
    let mut stream = Vec::with_capacity(bytes);
    for k in 0..n {
        let len = encode(&sample(k), &mut out).unwrap();
        stream.extend_from_slice(&out[..len]);
    }
    let mut decoder = FrameDecoder::new();
    let start = Instant::now();
    let mut frames = 0u64;
    for b in &stream {
        if let Some(Ok(m)) = decoder.push(*b) {
            black_box(m);
            frames += 1;
        }
    }
    let decode_s = start.elapsed().as_secs_f64();
    assert_eq!(frames, u64::from(n));
    let command_bytes = encode(
        &Message::Command(Command {
            answers_seq: 1,
            duty: -1200,
            enable: true,
        }),
        &mut out,
    )
    .unwrap() as f64;
    println!("protocol: {n} SAMPLE frames");
    println!(
        "  encode: {:.1} M frames/s ({:.0} ns per frame)",
        f64::from(n) / encode_s / 1e6,
        encode_s / f64::from(n) * 1e9
    );
    println!(
        "  decode: {:.1} M frames/s ({:.0} ns per frame, {:.0} MB/s of wire bytes)",
        f64::from(n) / decode_s / 1e6,
        decode_s / f64::from(n) * 1e9,
        stream.len() as f64 / decode_s / 1e6
    );
    println!(
        "  wire bytes per 1 kHz tick: board -> host {sample_bytes:.0} (SAMPLE), host -> board {command_bytes:.0} (COMMAND)"
    );
    let up = sample_bytes * 1000.0 * 10.0;
    for baud in [115_200.0, 460_800.0, 921_600.0] {
        println!(
            "  UART {baud:>9.0} baud: upstream uses {:5.1} % of the link{}",
            100.0 * up / baud,
            if up > baud { "  (does not fit)" } else { "" }
        );
    }
    println!(
        "  USB full speed (about 1 MB/s of bulk data): {:.1} % upstream, {:.1} % downstream",
        100.0 * sample_bytes * 1000.0 / 1e6,
        100.0 * command_bytes * 1000.0 / 1e6
    );
}
