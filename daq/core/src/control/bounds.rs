//! The range each gain may be set to by command (`[control.bounds]`), and the
//! ceilings the paper's plant puts on those ranges.

use serde::{Deserialize, Serialize};

use super::{JointGains, OperationalGains};
use crate::check::{ConfigError, readable};
use crate::plant;

/// The range each gain may be set to by command (`[control.bounds]`):
/// `[min, max]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GainBounds {
    /// Joint kp1, N m/rad.
    pub joint_kp: [f64; 2],
    /// Joint kv1, N m s/rad.
    pub joint_kv: [f64; 2],
    /// Operational kp2, 1/s^2.
    pub operational_kp: [f64; 2],
    /// Operational kv2, 1/s.
    pub operational_kv: [f64; 2],
}

impl Default for GainBounds {
    fn default() -> Self {
        Self {
            joint_kp: [0.005, 0.2],
            joint_kv: [0.0, 0.02],
            operational_kp: [1.0, 100.0],
            operational_kv: [0.0, 20.0],
        }
    }
}

/// The hard ceilings of `[control.bounds]`, from the paper's plant
/// ([`plant`]), to two figures: the gain at which one encoder count of angle
/// (0.09 deg), or one count a tick of rate (1.57 rad/s), already asks for the
/// full 24 V. A larger gain is a relay on the encoder's quantisation, not a
/// gain; the operational gains act through the inertia (`u = -I kp2 q` near
/// upright), so theirs are the joint ones over `I`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GainCeilings {
    /// kp1, N m/rad (38).
    pub joint_kp: f64,
    /// kv1, N m s/rad (0.038).
    pub joint_kv: f64,
    /// kp2, 1/s^2 (6.1e4).
    pub operational_kp: f64,
    /// kv2, 1/s (61).
    pub operational_kv: f64,
}

impl GainCeilings {
    /// The ceilings of the paper's plant.
    pub fn of_the_paper() -> Self {
        let kp = plant::full_torque() / plant::count_rad();
        let kv = plant::full_torque() / plant::count_rate();
        let i = plant::inertia();
        Self {
            joint_kp: plant::two_figures(kp),
            joint_kv: plant::two_figures(kv),
            operational_kp: plant::two_figures(kp / i),
            operational_kv: plant::two_figures(kv / i),
        }
    }
}

impl GainBounds {
    /// Each range finite, ordered, above zero for the stiffnesses (a kp of
    /// 0 does not hold the body up; a kv of 0 is the undamped law), and at
    /// most its [`GainCeilings`].
    pub fn validate(&self) -> Result<(), ConfigError> {
        let ceiling = GainCeilings::of_the_paper();
        let count = "one encoder count (0.09 deg)";
        let rate = "one count a tick (1.57 rad/s)";
        for (key, [lo, hi], stiffness, top, unit, quantum) in [
            (
                "control.bounds.joint_kp",
                self.joint_kp,
                true,
                ceiling.joint_kp,
                "N m/rad",
                count,
            ),
            (
                "control.bounds.joint_kv",
                self.joint_kv,
                false,
                ceiling.joint_kv,
                "N m s/rad",
                rate,
            ),
            (
                "control.bounds.operational_kp",
                self.operational_kp,
                true,
                ceiling.operational_kp,
                "1/s^2",
                count,
            ),
            (
                "control.bounds.operational_kv",
                self.operational_kv,
                false,
                ceiling.operational_kv,
                "1/s",
                rate,
            ),
        ] {
            let floor_ok = if stiffness { lo > 0.0 } else { lo >= 0.0 };
            let ok = lo.is_finite() && hi.is_finite() && floor_ok && lo <= hi && hi <= top;
            if !ok {
                return Err(ConfigError::Invalid {
                    key: key.to_owned(),
                    expected: format!(
                        "[min, max] with 0 {} min <= max <= {} {unit} (at {} {unit}, {quantum} already asks for the paper's full 24 V: a larger gain is a relay on the quantisation, not a bound), got [{}, {}]",
                        if stiffness { "<" } else { "<=" },
                        readable(top),
                        readable(top),
                        readable(lo),
                        readable(hi)
                    ),
                });
            }
        }
        Ok(())
    }

    /// The configured gains within these bounds, by the rule a `gains`
    /// command is checked by (`daemon::commands`): a gain the daemon would
    /// refuse by command is refused in the configuration too.
    pub fn contain(
        &self,
        joint: &JointGains,
        operational: &OperationalGains,
    ) -> Result<(), ConfigError> {
        for (key, value, bound_key, [lo, hi], unit) in [
            (
                "control.joint.kp",
                joint.kp,
                "control.bounds.joint_kp",
                self.joint_kp,
                "N m/rad",
            ),
            (
                "control.joint.kv",
                joint.kv,
                "control.bounds.joint_kv",
                self.joint_kv,
                "N m s/rad",
            ),
            (
                "control.operational.kp",
                operational.kp,
                "control.bounds.operational_kp",
                self.operational_kp,
                "1/s^2",
            ),
            (
                "control.operational.kv",
                operational.kv,
                "control.bounds.operational_kv",
                self.operational_kv,
                "1/s",
            ),
        ] {
            ConfigError::range(
                key,
                value.is_finite() && value >= lo && value <= hi,
                &format!(
                    "a gain within {bound_key} = [{}, {}] {unit} (a command could set no other)",
                    readable(lo),
                    readable(hi)
                ),
                value,
            )?;
        }
        Ok(())
    }
}
