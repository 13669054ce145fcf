//! `docs/ipc.md` is the contract for subscribers in other languages: every
//! payload's table there (field, offset, type) must match the Rust
//! definitions exactly, and the sizes too.

use std::mem::{offset_of, size_of};

use daq_ipc::{Command, ConfigText, Event, Health, Reply, TickState};

macro_rules! layout {
    ($t:ty: $($f:ident),+ $(,)?) => {
        (stringify!($t), size_of::<$t>(), vec![$((stringify!($f), offset_of!($t, $f))),+])
    };
}

/// A payload's name, size and (field, offset) list.
type Layout<S> = (S, usize, Vec<(S, usize)>);

fn layouts() -> Vec<Layout<&'static str>> {
    vec![
        layout!(TickState: version, state, seq, time_ns, tick, counts, q, qd, u, tau_hat, v_cmd, v_applied, pxc, pxm, pym,
            cell_force, cell_raw, faults, warnings, flags, wake_latency_ns, work_ns, skipped, truth_q, truth_qd,
            truth_tau_p, truth_zmp, calibration_hash),
        layout!(Health: version, state, seq, time_ns, ticks, overruns, skipped, missing_samples, sensor_errors,
            publish_failures, wake_us, work_us, wake_log2_us, faults, rt_granted, link_state, board_status, link_frames,
            link_crc_errors, link_framing_errors, link_lost_samples, link_late_samples, link_reconnects, board_faults,
            board_clock_ppm, trip_bits, trip_misses, trip_tick_seq, trip_q, trip_qd, trip_longest_stall_ns,
            trip_sensor_fails, trip_zmp_ticks, trip_board, trip_reserved),
        layout!(Event: version, kind, seq, time_ns, tick_seq, state, faults, code, reserved),
        layout!(ConfigText: version, len, calibration_hash, daemon_version, text),
        layout!(Command: version, kind, a, b, c, text),
        layout!(Reply: version, accepted, state, faults, reason),
    ]
}

/// The `| offset | field | type | ... |` rows under `### Name (N bytes)`.
fn documented() -> Vec<Layout<String>> {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/ipc.md"))
        .expect("docs/ipc.md");
    let mut out: Vec<Layout<String>> = Vec::new();
    for line in doc.lines() {
        if let Some(rest) = line.strip_prefix("### ") {
            let (name, size) = rest.split_once(" (").expect("### Name (N bytes)");
            let size = size.trim_end_matches(" bytes)").parse().expect("size");
            out.push((name.to_owned(), size, Vec::new()));
        } else if let Some(last) = out.last_mut()
            && line.starts_with("| ")
        {
            let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
            if let Ok(offset) = cells[0].parse::<usize>() {
                last.2.push((cells[1].trim_matches('`').to_owned(), offset));
            }
        }
    }
    out
}

#[test]
fn docs_ipc_md_matches_every_payload_layout() {
    let doc = documented();
    for (name, size, fields) in layouts() {
        let (_, doc_size, doc_fields) = doc
            .iter()
            .find(|(n, _, _)| n == name)
            .unwrap_or_else(|| panic!("docs/ipc.md has no table for {name}"));
        assert_eq!(*doc_size, size, "{name}: size");
        let doc_fields: Vec<(&str, usize)> =
            doc_fields.iter().map(|(f, o)| (f.as_str(), *o)).collect();
        assert_eq!(doc_fields, fields, "{name}: fields and offsets");
    }
}
