//! Any bytes into the frame decoder: it must never panic, never report a
//! frame longer than the protocol allows, and every message it accepts must
//! encode back to a frame that decodes to the same message.

#![no_main]

use drivers::protocol::{FrameDecoder, MAX_ENCODED, encode};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut decoder = FrameDecoder::new();
    for &byte in data {
        if let Some(Ok(message)) = decoder.push(byte) {
            let mut wire = [0u8; MAX_ENCODED];
            let n = encode(&message, &mut wire).expect("an accepted message encodes");
            let mut again = FrameDecoder::new();
            let back: Option<_> = wire[..n].iter().find_map(|b| again.push(*b));
            assert_eq!(back, Some(Ok(message)));
        }
    }
    let s = decoder.stats();
    assert!(
        s.frames + s.crc_errors + s.cobs_errors + s.oversize + s.malformed <= data.len() as u64
    );
});
