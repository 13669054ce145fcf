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
