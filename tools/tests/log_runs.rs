//! `daq-log info` on a record that holds two runs of the daemon (made
//! before daq-log split at restarts) says so: the tick seq goes back.

use std::collections::BTreeMap;
use std::process::Command;

use daq::ipc::TickState;
use daq::record::schema;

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
