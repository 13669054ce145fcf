//! The rig made safe before the plate is touched, and judged before it is
//! weighed: what the daemon's ticks must show for each step.

use daq_ipc::TickState;

/// The supervisor's state in a tick, by name.
pub fn state_name(state: u32) -> &'static str {
    match state {
        0 => "disabled",
        1 => "armed",
        2 => "balancing",
        3 => "fault",
        _ => "unknown",
    }
}

/// The names of the fault bits set in `bits` (`timing, zmp`).
pub fn fault_names(bits: u32) -> String {
    let names: Vec<&str> = daq_core::supervisor::fault::NAMES
        .iter()
        .filter(|(bit, _)| bits & bit != 0)
        .map(|(_, name)| *name)
        .collect();
    if names.is_empty() {
        format!("{bits:#x}")
    } else {
        names.join(", ")
    }
}

/// Whether the daemon drives the motor in this tick (armed or balancing).
pub fn drives(tick: &TickState) -> bool {
    matches!(tick.state, 1 | 2)
}

/// Why the plate cannot be touched in this tick (the tare, a placement):
/// the daemon drives the motor. `what` names the step.
pub fn check_not_driven(tick: &TickState, what: &str) -> Result<(), String> {
    if drives(tick) {
        return Err(format!(
            "{what} refused: the daemon drives the motor (state {}): disarm it first (daqctl disarm); lifting a balancing rig off the plate makes it fall",
            state_name(tick.state)
        ));
    }
    Ok(())
}

/// Why the rig in this tick cannot be weighed and its mount point taken:
/// a latched fault, not balancing, or farther from upright than
/// `arm_window_deg`.
pub fn check_verifiable(tick: &TickState, arm_window_deg: f64) -> Result<(), String> {
    if tick.state == 3 || tick.faults != 0 {
        return Err(format!(
            "verification refused: the rig is faulted (state {}, faults: {}): clear the fault, stand it up and arm it",
            state_name(tick.state),
            fault_names(tick.faults)
        ));
    }
    if tick.state != 2 {
        return Err(format!(
            "verification refused: the rig is not balancing (state {}): it must balance upright on the plate (daqctl arm)",
            state_name(tick.state)
        ));
    }
    let q_deg = tick.q.to_degrees();
    if q_deg.is_nan() || q_deg.abs() > arm_window_deg {
        return Err(format!(
            "verification refused: the rig is not upright (q = {q_deg:+.2} deg, beyond the arm window of +-{arm_window_deg} deg)"
        ));
    }
    Ok(())
}

/// The weight check: the rig's measured weight `measured_n` against
/// `expected_n`, off by at most `tolerance_pct`; `Ok` holds the error, %.
pub fn check_weight(measured_n: f64, expected_n: f64, tolerance_pct: f64) -> Result<f64, String> {
    let error = 100.0 * (measured_n - expected_n) / expected_n;
    if error.is_finite() && error.abs() <= tolerance_pct {
        Ok(error)
    } else {
        Err(format!(
            "weight check failed: the rig weighs {measured_n:.4} N with the new gains, (m1+m2) g = {expected_n:.4} N: {error:+.2} %, beyond weight_tolerance_pct = {tolerance_pct}"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tick(state: u32, faults: u32, q_deg: f64) -> TickState {
        TickState {
            state,
            faults,
            q: q_deg.to_radians(),
            ..TickState::default()
        }
    }

    #[test]
    fn the_plate_is_not_touched_while_the_motor_is_driven() {
        check_not_driven(&tick(0, 0, 0.0), "tare").unwrap();
        check_not_driven(&tick(3, 1, 40.0), "tare").unwrap();
        let e = check_not_driven(&tick(2, 0, 0.1), "tare").unwrap_err();
        assert!(
            e.starts_with(
                "tare refused: the daemon drives the motor (state balancing): disarm it first"
            ),
            "{e}"
        );
        assert!(check_not_driven(&tick(1, 0, 0.1), "placement 2").is_err());
    }

    #[test]
    fn a_faulted_disarmed_or_fallen_rig_is_not_verified() {
        check_verifiable(&tick(2, 0, 0.5), 3.0).unwrap();
        let e = check_verifiable(&tick(3, 4, 0.5), 3.0).unwrap_err();
        assert_eq!(
            e,
            "verification refused: the rig is faulted (state fault, faults: non-finite value): clear the fault, stand it up and arm it"
        );
        let e = check_verifiable(&tick(0, 0, 0.0), 3.0).unwrap_err();
        assert!(
            e.contains("the rig is not balancing (state disabled)"),
            "{e}"
        );
        let e = check_verifiable(&tick(2, 0, -12.0), 3.0).unwrap_err();
        assert!(e.contains("not upright (q = -12.00 deg"), "{e}");
        let mut nan = tick(2, 0, 0.0);
        nan.q = f64::NAN;
        assert!(check_verifiable(&nan, 3.0).is_err());
    }

    #[test]
    fn a_weight_outside_the_tolerance_fails() {
        assert!((check_weight(10.1, 10.0, 1.5).unwrap() - 1.0).abs() < 1e-9);
        let e = check_weight(9.68, 10.0, 1.0).unwrap_err();
        assert_eq!(
            e,
            "weight check failed: the rig weighs 9.6800 N with the new gains, (m1+m2) g = 10.0000 N: -3.20 %, beyond weight_tolerance_pct = 1"
        );
        assert!(check_weight(f64::NAN, 10.0, 1.0).is_err());
    }
}
