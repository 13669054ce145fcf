//! The controller's section of the configuration (`[control]`).

use serde::{Deserialize, Serialize};

use super::{ControllerMode, GainBounds, JointGains, OperationalGains};

/// Controller choice and limits (`[control]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// `joint` (Eq. 20) or `operational` (Eq. 23).
    pub mode: ControllerMode,
    /// Subtract the observer's estimate from `u` (the paper's
    /// "compensation"). The observer runs either way, for the computed ZMP.
    pub compensation: bool,
    /// Voltage limit, V.
    pub v_max: f64,
    /// Joint-space gains.
    pub joint: JointGains,
    /// Operational-space gains.
    pub operational: OperationalGains,
    /// What gains a command may set.
    pub bounds: GainBounds,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            mode: ControllerMode::Joint,
            compensation: true,
            v_max: 24.0,
            joint: JointGains::default(),
            operational: OperationalGains::default(),
            bounds: GainBounds::default(),
        }
    }
}
