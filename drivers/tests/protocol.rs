//! The wire protocol: the documented test vectors, rejection of every
//! single-bit flip, resynchronisation through garbage with an exact count of
//! CRC errors, and oversize and truncated frames.

use drivers::protocol::{
    BoardHello, Command, FaultReport, FrameDecoder, FrameError, HostHello, MAX_ENCODED, Message,
    PROTOCOL_VERSION, Sample, encode, status,
};
use rand::{Rng, SeedableRng};

fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn wire(m: &Message) -> Vec<u8> {
    let mut out = [0u8; MAX_ENCODED];
    let n = encode(m, &mut out).unwrap();
    out[..n].to_vec()
}

fn decode_all(bytes: &[u8]) -> (Vec<Message>, FrameDecoder) {
    let mut d = FrameDecoder::new();
    let ok = bytes
        .iter()
        .filter_map(|b| d.push(*b))
        .filter_map(Result::ok)
        .collect();
    (ok, d)
}

/// The test vectors of docs/protocol.md.
fn vectors() -> Vec<(Message, &'static str)> {
    vec![
        (
            Message::BoardHello(BoardHello {
                protocol_version: PROTOCOL_VERSION,
                board_id: 0x0102_0304,
                sample_rate_hz: 1000,
                channels: 4,
                pwm_max: 4095,
                watchdog_ms: 5,
            }),
            "03 01 01 0b 04 03 02 01 e8 03 04 ff 0f 05 05 23 7c c6 a9 00",
        ),
        (
            Message::Sample(Sample {
                seq: 42,
                timestamp_us: 42_000,
                encoder: -3,
                adc: [3412, 3509, 3422, 3341],
                status: status::OUTPUT_ENABLED,
            }),
            "03 02 2a 01 01 03 10 a4 01 07 fd ff ff ff 54 0d 01 03 b5 0d 01 03 5e 0d 01 03 0d 0d 01 02 01 05 21 56 6a 74 00",
        ),
        (
            Message::Fault(FaultReport { code: 2, detail: 7 }),
            "03 03 02 02 07 01 01 05 3c 07 b7 c1 00",
        ),
        (
            Message::HostHello(HostHello {
                protocol_version: PROTOCOL_VERSION,
                watchdog_ms: 5,
            }),
            "03 81 01 02 05 05 d6 9f ac 93 00",
        ),
        (
            Message::Command(Command {
                answers_seq: 42,
                duty: -1200,
                enable: true,
            }),
            "03 82 2a 01 01 08 50 fb 01 d1 c2 e4 21 00",
        ),
        (Message::ClearFault, "06 83 dd 9b db c3 00"),
    ]
}

#[test]
fn the_crc_is_crc32c() {
    // The standard check value of CRC-32C (Castagnoli) over "123456789".
    assert_eq!(
        crc::Crc::<u32>::new(&crc::CRC_32_ISCSI).checksum(b"123456789"),
        0xE306_9283
    );
}

#[test]
fn test_vectors_encode_and_decode_as_documented() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/protocol.md"))
        .unwrap();
    for (message, expected) in vectors() {
        let bytes = wire(&message);
        assert_eq!(hex(&bytes), expected, "{message:?}");
        assert!(
            doc.contains(expected),
            "docs/protocol.md lacks the vector {expected}"
        );
        let (got, d) = decode_all(&bytes);
        assert_eq!(got, [message]);
        assert_eq!(d.stats().frames, 1);
    }
}

#[test]
fn every_single_bit_flip_of_a_valid_frame_is_rejected() {
    for (message, _) in vectors() {
        let bytes = wire(&message);
        for bit in 0..bytes.len() * 8 {
            let mut flipped = bytes.clone();
            flipped[bit / 8] ^= 1 << (bit % 8);
            // A flip that leaves the delimiter may split or merge frames:
            // end with a delimiter so that everything is judged.
            flipped.push(0);
            let (got, _) = decode_all(&flipped);
            assert!(
                got.is_empty(),
                "{message:?}: bit {bit} flipped still decoded to {got:?}"
            );
        }
    }
}

#[test]
fn garbage_between_frames_yields_exactly_the_frames_and_an_exact_crc_error_count() {
    for seed in 0..200u64 {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut stream = Vec::new();
        let mut sent = Vec::new();
        let mut expected_crc_errors = 0;
        for k in 0..40u32 {
            if rng.random_bool(0.5) {
                // A run of non-zero garbage, closed by a delimiter.
                let len = rng.random_range(1..=MAX_ENCODED);
                let garbage: Vec<u8> = (0..len).map(|_| rng.random_range(1..=255u8)).collect();
                let mut reference = garbage.clone();
                if let Ok(n) = cobs::decode_in_place(&mut reference)
                    && n >= 5
                {
                    expected_crc_errors += 1; // a random CRC matches with p = 2^-32
                }
                stream.extend_from_slice(&garbage);
                stream.push(0);
            }
            let m = Message::Sample(Sample {
                seq: k,
                timestamp_us: k * 1000,
                encoder: rng.random(),
                adc: [rng.random(), rng.random(), rng.random(), rng.random()],
                status: rng.random(),
            });
            stream.extend(wire(&m));
            sent.push(m);
        }
        let (got, d) = decode_all(&stream);
        assert_eq!(got, sent, "seed {seed}");
        assert_eq!(d.stats().crc_errors, expected_crc_errors, "seed {seed}");
        assert_eq!(d.stats().frames, 40);
    }
}

#[test]
fn oversized_and_truncated_frames_are_rejected_and_the_next_frame_decodes() {
    let next = Message::ClearFault;
    let mut stream = vec![0x55; 300];
    stream.push(0);
    let frame = wire(&Message::HostHello(HostHello {
        protocol_version: 1,
        watchdog_ms: 5,
    }));
    stream.extend_from_slice(&frame[..frame.len() / 2]); // cut short ...
    stream.push(0); // ... and delimited
    stream.extend(wire(&next));
    let mut d = FrameDecoder::new();
    let outcomes: Vec<_> = stream.iter().filter_map(|b| d.push(*b)).collect();
    assert_eq!(outcomes[0], Err(FrameError::Oversize));
    assert!(outcomes[1].is_err(), "{:?}", outcomes[1]);
    assert_eq!(outcomes[2], Ok(next));
    assert_eq!(d.stats().oversize, 1);
}

#[test]
fn a_command_with_a_bad_enable_byte_is_malformed() {
    // Build a frame by hand: right type, right length, enable = 2.
    let body = [0x82u8, 1, 0, 0, 0, 0x10, 0, 2];
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI).checksum(&body);
    let mut frame = body.to_vec();
    frame.extend_from_slice(&crc.to_le_bytes());
    let mut out = vec![0u8; 32];
    let n = cobs::encode(&frame, &mut out);
    out.truncate(n);
    out.push(0);
    let mut d = FrameDecoder::new();
    let r: Vec<_> = out.iter().filter_map(|b| d.push(*b)).collect();
    assert_eq!(r, [Err(FrameError::BadPayload(0x82))]);
}
