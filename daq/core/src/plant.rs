//! The paper's plant, from which the hard limits below follow: Table 1's
//! motor (`Ra` = 14.7 ohm, `ka` = 0.037 N m/A) at its 24 V, the 1000-line
//! encoder decoded to 4000 counts a revolution, the 1 kHz loop, and the
//! body's inertia about the axis `I = m2 l^2 + Izz` = 6.3e-4 kg m^2.

use crate::check::significant;
use crate::estimator::EstimatorConfig;
use crate::model::NominalModel;

/// The paper's loop rate, Hz: the 1 kHz the hard limits are stated at.
pub const PAPER_RATE_HZ: f64 = 1000.0;

/// The paper's supply, V: Table 1's 24 V motor.
pub const PAPER_V_MAX: f64 = 24.0;

/// The torque the full voltage gives, `v_max ka / Ra`, N m (0.0604).
pub fn full_torque() -> f64 {
    let m = NominalModel::default();
    PAPER_V_MAX * m.ka / m.ra
}

/// One encoder count, rad (0.09 deg).
pub fn count_rad() -> f64 {
    std::f64::consts::TAU / f64::from(EstimatorConfig::default().counts_per_rev)
}

/// One count in one tick, the smallest step of the raw rate, rad/s
/// (1.57).
pub fn count_rate() -> f64 {
    count_rad() * PAPER_RATE_HZ
}

/// The body's inertia about the axis, kg m^2.
pub fn inertia() -> f64 {
    NominalModel::default().inertia()
}

/// The body's angular acceleration at the full voltage, rad/s^2 (96).
pub fn full_acceleration() -> f64 {
    full_torque() / inertia()
}

/// `x` to two significant figures (what the limits are stated as).
pub fn two_figures(x: f64) -> f64 {
    significant(x, 2)
}

/// How long the last voltage may stay on without a fresh reading behind it,
/// s: a dead sensor (`sensor_fail_ticks`), missed deadlines
/// (`timing_fault_ticks`), a dead daemon (the board's `watchdog_ms`). At
/// the full 24 V the paper's motor turns the body 7 deg in 50 ms (96
/// rad/s^2); in 100 ms 27 deg, nearly the default 30 deg limit.
pub const BLIND_DRIVE_MAX_S: f64 = 0.05;

/// How long the measured ZMP may stay outside the support polygon before
/// `zmp_action`, s: outside it the whole rig tips about a foot's edge, with
/// a fall time constant `sqrt(height / g)` = 0.14 s.
pub const ZMP_OUTSIDE_MAX_S: f64 = 0.1;

/// The most ticks a count of `limit_s` seconds may be at `rate_hz` (at least
/// one).
pub fn ticks_within(limit_s: f64, rate_hz: f64) -> u32 {
    ((limit_s * rate_hz + 1e-9).floor() as u32).max(1)
}
