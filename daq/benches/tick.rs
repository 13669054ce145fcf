//! What one tick costs: the control stack (estimate, observer, controller,
//! voltage law and both ZMPs), the mock plant (1 ms of RK4 at 10 kHz plus
//! the encoder and cell reads), and the lockstep runner's speed in simulated
//! seconds per wall second.
//!
//! `cargo bench -p daq --bench tick`

use std::hint::black_box;
use std::time::Instant;

use criterion::Criterion;
use daq::experiment::find;
use daq::{Config, Lockstep};
use daq_core::{ControlStack, Reading};
use drivers::mock::{MockConfig, MockRig};
use drivers::{Encoder, LoadCells, VoltageOutput};

fn control_tick(c: &mut Criterion) {
    let config = find("e3").unwrap().configure(&Config::default());
    let mut stack = ControlStack::new(&config);
    let mut k: i32 = 0;
    c.bench_function(
        "control tick (estimate+observer+operational+voltage+2 ZMPs)",
        |b| {
            b.iter(|| {
                k = (k + 1) % 200;
                let reading = Reading {
                    counts: k - 100,
                    cells: [3500, 3400, 3450, 3550],
                };
                black_box(stack.step(black_box(&reading)))
            })
        },
    );
}

fn plant_tick(c: &mut Criterion) {
    let mut rig = MockRig::new(&MockConfig::default()).unwrap();
    let mut raw = [0; 4];
    let mut k = 0u32;
    c.bench_function("mock plant tick (1 ms at 10 kHz RK4 + reads)", |b| {
        b.iter(|| {
            // +-3 V in 50 ms halves: the body keeps moving (a stuck joint
            // would skip the integration and flatter the figure).
            k = k.wrapping_add(1);
            rig.set_voltage(if (k / 50).is_multiple_of(2) {
                3.0
            } else {
                -3.0
            })
            .unwrap();
            rig.advance(1e-3);
            black_box(rig.read_counts().unwrap());
            rig.read_raw(&mut raw).unwrap();
            black_box(raw)
        })
    });
}

/// Simulated seconds per wall second of the whole lockstep runner (best of
/// five 15 s runs of E3), printed as a figure.
fn lockstep_rate() {
    let config = find("e3").unwrap().configure(&Config::default());
    let seconds = 15.0;
    let mut best = f64::MAX;
    for _ in 0..5 {
        let mut sim = Lockstep::new(&config).unwrap();
        let start = Instant::now();
        sim.run(seconds, |t| {
            black_box(t);
        })
        .unwrap();
        best = best.min(start.elapsed().as_secs_f64());
    }
    println!(
        "lockstep runner: {seconds} simulated s in {:.1} ms -> {:.0} simulated s per wall s ({:.2} us per tick)",
        best * 1e3,
        seconds / best,
        best / (seconds * 1e3) * 1e6
    );
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    control_tick(&mut c);
    plant_tick(&mut c);
    c.final_summary();
    lockstep_rate();
}
