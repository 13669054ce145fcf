//! `daq-calib` against a running daemon on the mock rig: what it refuses,
//! when, and what it leaves behind.

mod common;

use common::{Daemon, config, stderr};

#[test]
fn a_bad_plan_is_refused_before_the_first_sample() {
    let daemon = Daemon::start(config("early", false));
    let out = daemon.path("cal.toml");
    for (placements, reason) in [
        (
            vec![(200.0, 30.0, 30.0)],
            "plan refused: 1 placement(s): at least two",
        ),
        (
            vec![(200.0, 10.0, 0.0), (500.0, 10.0, 0.0), (100.0, 10.0, 0.0)],
            "plan refused: the placements cannot determine the four gains (all 3 placements are at one point, (10.0, 0.0) mm)",
        ),
        (
            vec![
                (200.0, 30.0, 30.0),
                (200.0, -30.0, 30.0),
                (1200.0, 30.0, 30.0),
                (500.0, 0.0, 0.0),
            ],
            "plan refused: placement 3: cell 0 would read about",
        ),
    ] {
        let plan = daemon.plan("samples = 200\nmock = true", &placements);
        let result = daemon.calib(&plan, &out, &[]);
        let err = stderr(&result);
        assert_eq!(result.status.code(), Some(1), "{err}");
        assert_eq!(err.lines().count(), 1, "the refusal alone, no tare: {err}");
        assert!(err.starts_with(&format!("daq-calib: {reason}")), "{err}");
        assert!(!out.exists(), "nothing written");
    }
}

/// The default placements, the first 400 g near cell 0.
const NEAR_CELL_0_FIRST: [(f64, f64, f64); 6] = [
    (400.0, 30.0, 30.0),
    (200.0, -30.0, 30.0),
    (200.0, -30.0, -30.0),
    (200.0, 30.0, -30.0),
    (500.0, 0.0, 0.0),
    (300.0, 15.0, -5.0),
];

#[test]
fn a_cell_saturated_in_a_placement_is_refused_naming_cell_placement_and_reading() {
    // Cell 0 is three times as sensitive as the calibration in force says:
    // the plan check predicts 12 000 counts for 400 g near it, it reads
    // its rail.
    let mut c = config("saturated", false);
    c.mock.cells.gain[0] = 0.35 * drivers::mock::NOMINAL_GAIN_N_PER_COUNT;
    let daemon = Daemon::start(c);
    let out = daemon.path("cal.toml");
    let plan = daemon.plan("samples = 200\nmock = true", &NEAR_CELL_0_FIRST);
    let result = daemon.calib(&plan, &out, &["--load"]);
    let err = stderr(&result);
    assert_eq!(result.status.code(), Some(1), "{err}");
    assert!(
        err.contains(
            "daq-calib: placement 1 (400 g at (+30, +30) mm) refused: cell 0 is saturated: it reads 32767 to 32767 counts"
        ),
        "{err}"
    );
    assert!(!out.exists(), "nothing written");
    let (_, _, _, last) = daemon.ticks(10);
    assert_eq!(last.calibration_hash, 0, "nothing loaded");
}
