//! Recording: the daemon in lockstep, the logger on the bus, the file read
//! back (with this project's reader, with the embedded schemas only, and by
//! the official Python reader), and a file cut mid-chunk.

use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

use daq_ipc::{self as ipc, TickState};
use daq_record::{LogOptions, RecorderThread, STATE_TOPIC, Split, read_recording, recover};
use drivers::mock::DisturbanceConfig;
use tests::{Daemon, daemon_config};

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("daq-rec-{}-{name}", std::process::id()))
}

/// Runs the daemon in lockstep for `seconds` with the logger and a test
/// subscriber on the bus; returns what the subscriber saw.
fn record_run(name: &str, seconds: f64, real_time: bool) -> (PathBuf, Vec<TickState>) {
    let mut config = daemon_config(name);
    config.mock.disturbance = DisturbanceConfig::E3;
    if real_time {
        config.loop_.pacing = daq::config::PacingConfig::Timer;
        config.loop_.priority = 0;
        config.supervisor.timing_fault_ticks = 50;
    }
    let path = temp(&format!("{name}.mcap"));
    let ipc_config = config.ipc.clone();
    let options = LogOptions {
        path: path.clone(),
        split: Split::default(),
        buffer: ipc_config.state_buffer,
        duration: None,
    };
    let logger = RecorderThread::spawn(&ipc_config, &options).unwrap();
    let node = ipc::node(&ipc_config, "rec_test").unwrap();
    let subscriber =
        ipc::open_state_subscriber(&node, &ipc_config, ipc_config.state_buffer).unwrap();
    // In lockstep the daemon waits for one subscriber; both are there by now.
    let (seen, summary) = Daemon::start(config, seconds).collect(&subscriber);
    let report = logger.finish().unwrap();
    assert_eq!(
        report.states, summary.published,
        "the logger got every tick"
    );
    assert_eq!(report.gaps, 0);
    (path, seen)
}

#[test]
fn a_lockstep_run_is_recorded_completely_and_exactly() {
    let (path, published) = record_run("roundtrip", 4.0, false);
    let rec = read_recording(&path, false).unwrap();
    assert!(rec.truncated.is_none());
    assert_eq!(rec.states.len(), 4001);
    for (i, s) in rec.states.iter().enumerate() {
        assert_eq!(
            s.seq,
            i as u64 + 1,
            "every sequence number exactly once, in order"
        );
    }
    assert_eq!(published.len(), rec.states.len());
    for (r, p) in rec.states.iter().zip(&published) {
        // Equal field by field (NaN equal to NaN): compare their JSON.
        assert_eq!(
            serde_json::to_string(r).unwrap(),
            serde_json::to_string(p).unwrap(),
            "seq {}",
            p.seq
        );
    }
    assert!(rec.events.iter().any(|e| e.kind == ipc::event_kind::STOP));
    assert!(!rec.health.is_empty());
    for key in [
        "config",
        "calibration",
        "daemon_version",
        "wall_clock_start",
    ] {
        assert!(rec.metadata.contains_key(key), "metadata {key}");
    }
    assert!(
        rec.metadata["config"].contains("[control"),
        "the effective config"
    );
    let _ = std::fs::remove_file(path);
}

#[test]
fn every_message_validates_against_its_embedded_schema() {
    let (path, _) = record_run("schema", 1.0, false);
    let bytes = std::fs::read(&path).unwrap();
    let mut checked = 0;
    let mut seqs = Vec::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let schema = message
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        assert_eq!(schema.encoding, "jsonschema");
        assert_eq!(message.channel.message_encoding, "json");
        let schema_json: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
        let validator = jsonschema::validator_for(&schema_json).unwrap();
        let value: serde_json::Value = serde_json::from_slice(&message.data).unwrap();
        assert!(
            validator.is_valid(&value),
            "{} message {value} against {}",
            message.channel.topic,
            schema.name
        );
        if message.channel.topic == STATE_TOPIC {
            // Decoded from the schema's field names alone.
            seqs.push(value["seq"].as_u64().unwrap());
        }
        checked += 1;
    }
    assert_eq!(seqs, (1..=1001).collect::<Vec<u64>>());
    assert!(checked > 1001);
    let _ = std::fs::remove_file(path);
}

#[test]
fn a_file_cut_mid_chunk_still_yields_every_complete_chunk() {
    let (path, _) = record_run("truncated", 4.5, true);
    let bytes = std::fs::read(&path).unwrap();
    // Where the chunks are and how many messages each holds, from the
    // whole file's chunk index.
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let chunks: Vec<(u64, u64, usize)> = summary
        .chunk_indexes
        .iter()
        .map(|index| {
            let messages = summary.stream_chunk(&bytes, index).unwrap().count();
            (index.chunk_start_offset, index.chunk_length, messages)
        })
        .collect();
    assert!(
        chunks.len() >= 3,
        "chunks closed every second: {}",
        chunks.len()
    );
    // Cut in the middle of the third chunk.
    let (start, len, _) = chunks[2];
    let cut = (start + len / 2) as usize;
    let cut_path = temp("cut.mcap");
    std::fs::write(&cut_path, &bytes[..cut]).unwrap();
    let expected: usize = chunks[..2].iter().map(|c| c.2).sum();
    // This project's reader refuses it by default, with the file named ...
    let err = read_recording(&cut_path, false).unwrap_err().to_string();
    assert!(
        err.starts_with(&format!("{}: truncated", cut_path.display())),
        "{err}"
    );
    // ... reads its complete chunks when asked (exactly those: the cut
    // chunk cannot be verified, so none of its messages is read) ...
    let lenient = read_recording(&cut_path, true).unwrap();
    let got =
        lenient.states.len() + lenient.health.len() + lenient.events.len() + lenient.gap_reports;
    assert_eq!(
        got, expected,
        "{got} messages read, {expected} in the complete chunks"
    );
    assert!(lenient.damage.is_empty(), "cut, not damaged");
    assert!(lenient.truncated.is_some());
    let full = read_recording(&path, false).unwrap();
    assert!(lenient.states.len() < full.states.len());
    for (a, b) in lenient.states.iter().zip(&full.states) {
        assert_eq!(
            serde_json::to_string(a).unwrap(),
            serde_json::to_string(b).unwrap()
        );
    }
    // ... and recovery writes them to a whole file.
    let saved = temp("saved.mcap");
    let r = recover(&cut_path, &saved).unwrap();
    assert!(r.was_truncated);
    assert_eq!(r.messages as usize, got);
    let whole = read_recording(&saved, false).unwrap();
    assert_eq!(whole.states.len(), lenient.states.len());
    assert_eq!(whole.metadata, lenient.metadata);
    for p in [path, cut_path, saved] {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
fn the_official_python_reader_decodes_the_file() {
    require_python_mcap();
    let (path, _) = record_run("python", 1.0, false);
    let script = r#"
import json, sys
from mcap.reader import make_reader
r = make_reader(open(sys.argv[1], "rb"), validate_crcs=True)
seqs = [json.loads(m.data)["seq"] for _, c, m in r.iter_messages(topics=["rig/state"])]
meta = {m.name: m.metadata for m in r.iter_metadata()}
print(len(seqs), seqs[0], seqs[-1], "config" in meta["daqd"])
"#;
    let out = tests::run_ok(Command::new("python3").args(["-c", script]).arg(&path));
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).trim(),
        "1001 1 1001 True"
    );
    let _ = std::fs::remove_file(path);
}

/// python3 must have the official `mcap` package (a missing one fails
/// the test).
fn require_python_mcap() {
    tests::require_python_module("mcap", "mcap");
}

/// A record of many chunks, written with the logger's own writer: 60 s of
/// varied ticks fill its 4 MiB chunks (about 11 of them).
fn many_chunks(name: &str) -> PathBuf {
    let path = temp(name);
    let _ = std::fs::remove_file(&path);
    let mut recorder = daq_record::Recorder::create(&path, Split::default()).unwrap();
    recorder
        .set_metadata(std::collections::BTreeMap::from([(
            "config".to_owned(),
            "[control]\n".to_owned(),
        )]))
        .unwrap();
    for seq in 1..=60_000u64 {
        let t = seq as f64 * 1e-3;
        recorder
            .state(&TickState {
                seq,
                time_ns: seq * 1_000_000,
                tick: seq,
                q: 0.1 * (6.0 * t).sin(),
                qd: 0.6 * (6.0 * t).cos(),
                u: 0.05 * (3.0 * t).sin(),
                v_cmd: -2.0 * (6.0 * t).sin(),
                pxc: 0.003 * (6.0 * t).cos(),
                pxm: 0.004 * (6.1 * t).cos(),
                cell_force: [1.0 + t.sin(), 2.0 + t.cos(), 3.0 - t.sin(), 4.0 - t.cos()],
                cell_raw: [seq as i32, -(seq as i32), 7 * seq as i32, 11],
                wake_latency_ns: (seq * 7919 % 50_000) as u32,
                ..TickState::default()
            })
            .unwrap();
    }
    recorder.finish().unwrap();
    path
}

#[test]
fn recover_keeps_every_intact_chunk_around_a_zeroed_one_and_python_verifies_the_copy() {
    require_python_mcap();
    let path = many_chunks("zeroed.mcap");
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let chunks: Vec<(usize, usize, usize)> = summary
        .chunk_indexes
        .iter()
        .map(|index| {
            let messages = summary.stream_chunk(&bytes, index).unwrap().count();
            (
                index.chunk_start_offset as usize,
                index.chunk_length as usize,
                messages,
            )
        })
        .collect();
    assert!(chunks.len() >= 5, "several chunks: {}", chunks.len());
    let total: usize = chunks.iter().map(|c| c.2).sum();
    // A crash (no summary, no footer: the file ends after the last chunk's
    // message indexes) on a disk that zeroed 256 bytes of a middle chunk.
    let middle = chunks.len() / 2;
    let (start, len, lost) = chunks[middle];
    let last = chunks.last().unwrap();
    let mut damaged = bytes[..last.0 + last.1].to_vec();
    let mid = start + len / 2;
    damaged[mid..mid + 256].fill(0);
    let input = temp("zeroed-in.mcap");
    let output = temp("zeroed-out.mcap");
    for p in [&input, &output] {
        let _ = std::fs::remove_file(p);
    }
    std::fs::write(&input, &damaged).unwrap();
    // The official reader with CRC checks refuses the damaged input ...
    let check = r#"
import sys
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.records import Message, DataEnd
f = sys.argv[1]
seek = sum(1 for _ in make_reader(open(f, "rb"), validate_crcs=True).iter_messages())
stream, data_end = 0, False
for r in StreamReader(open(f, "rb"), validate_crcs=True).records:
    stream += isinstance(r, Message)
    data_end = data_end or isinstance(r, DataEnd)
print(seek, stream, data_end)
"#;
    let out = Command::new("python3")
        .args(["-c", check])
        .arg(&input)
        .output()
        .unwrap();
    assert!(!out.status.success(), "python reads the damaged input");
    // ... recovery skips the damaged chunk alone ...
    let r = recover(&input, &output).unwrap();
    eprintln!(
        "{} chunks, {total} messages; chunk {} zeroed ({lost} messages); recover kept {} in {} chunks, skipped {:?}",
        chunks.len(),
        middle + 1,
        r.messages,
        r.chunks,
        r.skipped
    );
    assert!(r.was_truncated);
    assert_eq!(
        r.messages as usize,
        total - lost,
        "every intact chunk's messages"
    );
    assert_eq!(r.skipped.len(), 1, "{:?}", r.skipped);
    let skipped = &r.skipped[0];
    assert_eq!(skipped.part, daq_record::Part::Chunk(middle + 1));
    assert_eq!(
        (skipped.offset, skipped.bytes, skipped.messages),
        (start as u64, len as u64, Some(lost as u64))
    );
    // ... and the copy passes the official reader with CRC checks, seeking
    // (summary, chunk CRCs) and streaming (chunk and data section CRCs).
    let out = tests::run_ok(Command::new("python3").args(["-c", check]).arg(&output));
    let expected = format!("{} {} True", total - lost, total - lost);
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), expected);
    let saved = read_recording(&output, false).unwrap();
    assert_eq!(saved.states.len(), total - lost);
    assert_eq!(saved.metadata["config"], "[control]\n");
    for p in [path, input, output] {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
fn a_folder_records_into_time_named_split_files_and_keeps_the_total_bounded() {
    let dir = temp("folder");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // Older than anything recorded: a crashed record awaiting recovery and
    // a colleague's run, which --keep-total never deletes, and an earlier
    // run's split file, which it does.
    let foreign = [
        dir.join("crashed.mcap"),
        dir.join("rig-colleague-0000.mcap"),
    ];
    let earlier = dir.join("rig-20200101T000000Z-0000.mcap");
    for f in foreign.iter().chain([&earlier]) {
        std::fs::write(f, vec![0; 1 << 20]).unwrap();
    }
    let split = Split {
        size: Some(1),
        time: None,
        keep_total: Some(1),
    };
    let mut recorder = daq_record::Recorder::create(&dir, split).unwrap();
    let mut seq = 0;
    let start = Instant::now();
    // A new file every second (the size limit is always reached).
    while start.elapsed() < Duration::from_millis(3500) {
        for _ in 0..200 {
            seq += 1;
            recorder
                .state(&TickState {
                    seq,
                    time_ns: seq * 1_000_000,
                    ..TickState::default()
                })
                .unwrap();
        }
        recorder.maintain().unwrap();
        std::thread::sleep(Duration::from_millis(100));
    }
    let report = recorder.finish().unwrap();
    assert!(report.files.len() >= 3, "{:?}", report.files);
    for f in &report.files {
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            name.starts_with("rig-") && name.ends_with(".mcap") && name.contains('T'),
            "{name}"
        );
    }
    // Every split file but the last went over the total and was deleted;
    // the files the recorder did not name are all there.
    let mut left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .collect();
    left.sort();
    let mut expected = foreign.to_vec();
    expected.push(report.files.last().unwrap().clone());
    expected.sort();
    assert_eq!(left, expected);
    assert!(!earlier.exists());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn the_official_python_reader_validates_what_daq_experiment_writes() {
    require_python_mcap();
    let out_dir = temp("experiment");
    let _ = std::fs::remove_dir_all(&out_dir);
    tests::run_ok(
        Command::new(tests::workspace_binary("daq-experiment"))
            .arg("e1")
            .arg("--out")
            .arg(&out_dir),
    );
    let path = out_dir.join("e1.mcap");
    let ours = read_recording(&path, false).unwrap();
    let script = r#"
import sys
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.records import Message
f = sys.argv[1]
seek = sum(1 for _, c, m in make_reader(open(f, "rb"), validate_crcs=True).iter_messages(topics=[sys.argv[2]]))
stream = sum(isinstance(r, Message) for r in StreamReader(open(f, "rb"), validate_crcs=True).records)
print(seek, stream >= seek)
"#;
    let out = tests::run_ok(
        Command::new("python3")
            .args(["-c", script])
            .arg(&path)
            .arg(STATE_TOPIC),
    );
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).trim(),
        format!("{} True", ours.states.len())
    );
    assert!(ours.states.len() > 1000, "{} ticks", ours.states.len());
    // Its end said as a daemon's --duration says it: the record is whole to
    // the last tick (without it, `daq-log info` took the run for one left
    // while the daemon still ran).
    let last = ours.states.last().unwrap();
    let stops: Vec<_> = ours
        .events
        .iter()
        .filter(|e| e.kind == daq_ipc::event_kind::STOP)
        .map(|e| (e.code, e.tick_seq))
        .collect();
    assert_eq!(stops, [(daq_ipc::stop_code::DURATION, last.seq)]);
    let _ = std::fs::remove_dir_all(out_dir);
}
