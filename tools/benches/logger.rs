//! The logger's sustained rate: tick states published through iceoryx2 at
//! a paced rate, recorded by the logger into a zstd-compressed MCAP file.
//! Each rate runs for two seconds; a rate is sustained when every message
//! arrives in the file (no gap). Prints the table, the highest sustained
//! rate against the 1 kHz it needs, and the bytes per tick on disk.
//!
//! `cargo bench -p tools --bench logger`

use std::time::{Duration, Instant};

use daq::experiment::find;
use daq::{Config, Lockstep};
use daq_ipc::{self as ipc, IpcConfig, TickState};
use daq_record::{LogOptions, RecorderThread, Split};

/// Realistic ticks (E3 on the mock): what compresses as a real run does.
fn realistic_ticks() -> Vec<TickState> {
    let config = find("e3").unwrap().configure(&Config::default());
    let mut sim = Lockstep::new(&config).unwrap();
    let mut ticks = Vec::with_capacity(15_000);
    sim.run(15.0, |t| ticks.push(t.state)).unwrap();
    ticks
}

struct Outcome {
    published: u64,
    achieved_hz: f64,
    recorded: u64,
    gaps: u64,
    bytes: u64,
}

fn run_at(rate_hz: f64, seconds: f64, ticks: &[TickState], round: usize) -> Outcome {
    let ipc_config = IpcConfig {
        prefix: format!("bench-{}-{round}/", std::process::id()),
        state_buffer: 65_536,
        ..IpcConfig::default()
    };
    let path =
        std::env::temp_dir().join(format!("daq-log-bench-{}-{round}.mcap", std::process::id()));
    let options = LogOptions {
        path: path.clone(),
        split: Split::default(),
        buffer: 65_536,
        duration: None,
    };
    let logger = RecorderThread::spawn(&ipc_config, &options).unwrap();
    let node = ipc::node(&ipc_config, "bench_publisher").unwrap();
    let services = ipc::Services::create(&node, &ipc_config, ipc::Delivery::Discard).unwrap();
    while services.state_subscribers() < 1 {
        std::thread::sleep(Duration::from_millis(1));
    }
    let total = (rate_hz * seconds) as u64;
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let start = Instant::now();
    for i in 0..total {
        let due = start + period * i as u32;
        while Instant::now() < due {
            std::hint::spin_loop();
        }
        let mut s = ticks[i as usize % ticks.len()];
        s.seq = i + 1;
        s.time_ns = (i + 1) * 1_000_000;
        let sample = services.state.loan_uninit().unwrap();
        sample.write_payload(s).send().unwrap();
    }
    let elapsed = start.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_millis(300));
    let report = logger.finish().unwrap();
    let _ = std::fs::remove_file(&path);
    Outcome {
        published: total,
        achieved_hz: total as f64 / elapsed,
        recorded: report.states,
        gaps: report.gaps,
        bytes: report.bytes,
    }
}

fn main() {
    if std::env::args().any(|a| a == "--test" || a == "--list") {
        return; // `cargo test --benches` smoke run: nothing to measure.
    }
    let ticks = realistic_ticks();
    println!("logger: tick states through iceoryx2 into zstd MCAP, 2 s per rate");
    println!(
        "{:>12} {:>12} {:>10} {:>8} {:>10} {:>12}",
        "target/s", "achieved/s", "recorded", "gaps", "bytes", "bytes/tick"
    );
    let mut best = 0.0;
    let mut bytes_per_tick = 0.0;
    for (round, rate) in [50_000.0, 100_000.0, 200_000.0, 400_000.0]
        .into_iter()
        .enumerate()
    {
        let o = run_at(rate, 2.0, &ticks, round);
        let per_tick = o.bytes as f64 / o.recorded.max(1) as f64;
        println!(
            "{:>12.0} {:>12.0} {:>10} {:>8} {:>10} {:>12.1}",
            rate, o.achieved_hz, o.recorded, o.gaps, o.bytes, per_tick
        );
        if o.gaps == 0 && o.recorded == o.published {
            best = o.achieved_hz;
            bytes_per_tick = per_tick;
        } else {
            break;
        }
    }
    println!(
        "sustained without loss: {best:.0} ticks/s = {:.0} x the 1 kHz loop; {bytes_per_tick:.1} bytes per tick on disk \
         ({:.0} MB per hour at 1 kHz)",
        best / 1000.0,
        bytes_per_tick * 3600.0 * 1000.0 / 1e6
    );
}
