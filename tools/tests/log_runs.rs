//! `daq-log info` on a record that holds two runs of the daemon (made
//! before daq-log split at restarts) says so: the tick seq goes back.

use std::collections::BTreeMap;
use std::process::Command;

use daq_ipc::TickState;
use daq_record::schema;

#[test]
fn info_names_a_restart_inside_a_record() {
    let path = std::env::temp_dir().join(format!("daq-log-runs-{}.mcap", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let file = std::fs::File::create(&path).unwrap();
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .create(std::io::BufWriter::new(file))
        .unwrap();
    let c = schema::STATE;
    let id = writer
        .add_schema(c.name, schema::SCHEMA_ENCODING, &(c.schema)())
        .unwrap();
    let channel = writer
        .add_channel(id, c.topic, schema::MESSAGE_ENCODING, &BTreeMap::new())
        .unwrap();
    let mut buffer = Vec::new();
    let seqs = (1..=3912u64).chain(1..=100);
    for (n, seq) in seqs.enumerate() {
        let time_ns = n as u64 * 1_000_000;
        schema::encode(
            &TickState {
                seq,
                time_ns,
                ..TickState::default()
            },
            &mut buffer,
        );
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: n as u32,
            log_time: time_ns,
            publish_time: time_ns,
        };
        writer.write_to_known_channel(&header, &buffer).unwrap();
    }
    writer.finish().unwrap();
    drop(writer);
    let out = Command::new(env!("CARGO_BIN_EXE_daq-log"))
        .arg("info")
        .arg(&path)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    eprintln!("{text}{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        text.contains("RUNS:    2 (the tick seq went back 1 time(s), first from 3912 to 1"),
        "{text}"
    );
    let _ = std::fs::remove_file(&path);
}

fn info(path: &std::path::Path) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_daq-log"))
        .arg("info")
        .arg(path)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    eprintln!("{text}{}", String::from_utf8_lossy(&out.stderr));
    text
}

/// A split file, and a later file of a run after a restart, holds ticks
/// that go on from the file before: `info` says it continues that file and
/// counts none of the earlier files' ticks as lacking.
#[test]
fn info_on_a_split_file_says_what_it_continues_and_lacks_nothing() {
    use daq_record::{Recorder, Split};
    let dir = std::env::temp_dir().join(format!("daq-log-split-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let split = Split {
        time: Some(std::time::Duration::from_secs(2)),
        ..Split::default()
    };
    let mut recorder = Recorder::create(&dir.join("t.mcap"), split).unwrap();
    recorder
        .set_metadata(BTreeMap::from([("config".into(), "x = 1".into())]))
        .unwrap();
    // Run 1: 7000 ticks 1 ms apart (t-0000..0003); run 2: 5000 (t-0004..0006).
    for seq in (1..=7000u64).chain(1..=5000) {
        let tick = TickState {
            seq,
            time_ns: (seq - 1) * 1_000_000,
            ..TickState::default()
        };
        recorder.state(&tick).unwrap();
    }
    let report = recorder.finish().unwrap();
    assert_eq!(report.files.len(), 7, "{:?}", report.files);
    let file = |n: u32| dir.join(format!("t-{n:04}.mcap"));
    let first = info(&file(0));
    assert!(
        first.contains("lacks:   0 ticks: 0 ticks before the recorder joined"),
        "{first}"
    );
    let fourth = info(&file(3));
    assert!(
        fourth.contains(
            "lacks:   0 ticks: continues t-0002.mcap (ticks before seq 6001 are in the earlier files)"
        ),
        "{fourth}"
    );
    assert!(!fourth.contains("before the recorder joined"), "{fourth}");
    // The second run's first file starts a run; its next continues it.
    let fifth = info(&file(4));
    assert!(
        fifth.contains("lacks:   0 ticks: 0 ticks before the recorder joined"),
        "{fifth}"
    );
    let sixth = info(&file(5));
    assert!(
        sixth.contains(
            "lacks:   0 ticks: continues t-0004.mcap (ticks before seq 2001 are in the earlier files)"
        ),
        "{sixth}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
