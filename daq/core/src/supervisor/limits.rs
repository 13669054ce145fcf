//! The supervisor's limits and counts (`[supervisor]`), with their ranges.

use serde::{Deserialize, Serialize};

use crate::check::{ConfigError, readable};
use crate::plant::{BLIND_DRIVE_MAX_S, ZMP_OUTSIDE_MAX_S, ticks_within};

/// What the supervisor does about the ZMP leaving the support polygon.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ZmpAction {
    /// Trip a fault.
    Trip,
    /// Only raise a warning bit.
    Warn,
    /// Ignore it.
    Off,
}

/// Limits and counts (`[supervisor]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorConfig {
    /// Arm as soon as the loop runs (the mock's embedded default does).
    pub arm_at_start: bool,
    /// |q| must be within this to arm, degrees.
    pub arm_window_deg: f64,
    /// The command ramps from zero to full over this time after arming, s.
    pub ramp_s: f64,
    /// Angle limit, degrees.
    pub q_limit_deg: f64,
    /// Rate limit, rad/s.
    pub qd_limit: f64,
    /// Consecutive failed reads that trip a sensor fault.
    pub sensor_fail_ticks: u32,
    /// Deadlines missed in a row (overruns, ticks skipped after one, or
    /// missing device samples) that trip a timing fault.
    pub timing_fault_ticks: u32,
    /// What to do when the measured ZMP leaves the support polygon.
    pub zmp_action: ZmpAction,
    /// Consecutive ticks outside before the action, ticks.
    pub zmp_ticks: u32,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self {
            arm_at_start: false,
            arm_window_deg: 3.0,
            ramp_s: 0.2,
            q_limit_deg: 30.0,
            qd_limit: 20.0,
            sensor_fail_ticks: 5,
            timing_fault_ticks: 5,
            zmp_action: ZmpAction::Trip,
            zmp_ticks: 50,
        }
    }
}

/// The longest run of missed deadlines a simulated rig may be set to
/// tolerate, s: nothing but the simulated body can fall, and a desktop or
/// VM kernel stalls a thread for 50-100 ms now and then (70 ms seen on the
/// development VM under load).
pub const SIMULATED_TIMING_MAX_S: f64 = 1.0;

impl SupervisorConfig {
    /// Checks the ranges, for a loop at `rate_hz` (the tick counts are
    /// bounded in time) driving a `simulated` rig (the mock) or a real one.
    pub fn validate(&self, rate_hz: f64, simulated: bool) -> Result<(), ConfigError> {
        let in_range = |key: &str, v: f64, lo: f64, hi: f64, what: &str| {
            ConfigError::range(key, v.is_finite() && v > lo && v <= hi, what, v)
        };
        in_range(
            "supervisor.arm_window_deg",
            self.arm_window_deg,
            0.0,
            45.0,
            "an angle above 0 and at most 45 degrees (the ramp must catch the body from there)",
        )?;
        ConfigError::range(
            "supervisor.ramp_s",
            self.ramp_s.is_finite() && (0.0..=10.0).contains(&self.ramp_s),
            "a time from 0 to 10 s (0 steps the command in; while it ramps the body is under-controlled)",
            self.ramp_s,
        )?;
        in_range(
            "supervisor.q_limit_deg",
            self.q_limit_deg,
            0.0,
            80.0,
            "an angle above 0 and at most 80 degrees (the operational law's tan q is infinite at 90)",
        )?;
        ConfigError::range(
            "supervisor.arm_window_deg",
            self.arm_window_deg <= self.q_limit_deg,
            "at most supervisor.q_limit_deg (arming beyond the angle limit trips at once)",
            self.arm_window_deg,
        )?;
        in_range(
            "supervisor.qd_limit",
            self.qd_limit,
            0.0,
            1000.0,
            "a rate above 0 and at most 1000 rad/s (the paper's motor turns 24 V / kb = 649 rad/s unloaded: a limit far above could never trip)",
        )?;
        let ticks = |key: &str, value: u32, limit_s: f64, why: &str| {
            let most = ticks_within(limit_s, rate_hz);
            ConfigError::range(
                key,
                (1..=most).contains(&value),
                &format!(
                    "1 to {most} ticks ({} ms at {} Hz: {why})",
                    readable(limit_s * 1e3),
                    readable(rate_hz)
                ),
                value,
            )
        };
        let blind = BLIND_DRIVE_MAX_S;
        ticks(
            "supervisor.sensor_fail_ticks",
            self.sensor_fail_ticks,
            blind,
            "a dead sensor must not drive on its last value longer; at the full 24 V the body turns 7 deg in 50 ms",
        )?;
        if simulated {
            ticks(
                "supervisor.timing_fault_ticks",
                self.timing_fault_ticks,
                SIMULATED_TIMING_MAX_S,
                "on the simulated rig; a real rig's limit is 50 ms, since missed deadlines leave the last voltage on",
            )?;
        } else {
            ticks(
                "supervisor.timing_fault_ticks",
                self.timing_fault_ticks,
                blind,
                "missed deadlines leave the last voltage on; at the full 24 V the body turns 7 deg in 50 ms",
            )?;
        }
        ticks(
            "supervisor.zmp_ticks",
            self.zmp_ticks,
            ZMP_OUTSIDE_MAX_S,
            "outside the support polygon the whole rig tips about a foot's edge, fall time constant sqrt(height / g) = 0.14 s",
        )
    }
}
