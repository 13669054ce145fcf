//! The two ZMPs: computed from the model (Eq. 6, 9) and measured by the load
//! cells.
//!
//! Computed (`p_xc`): from q, the estimated qd, the applied voltage v and the
//! observer's estimate `tau_fp_hat` (in place of `tau_p - fm`):
//!
//! ```text
//! tau2 = ka (v - kb qd) / Ra + tau_fp_hat             (Eq. 4, 10, 11)
//! qdd  = (tau2 + m2 g l sin q) / I                    (Eq. 12)
//! R_H  = m2 l sin(q) qd^2 - m2 l cos(q) qdd           (Eq. 6)
//! R_V  = (m1 + m2) g - m2 l sin(q) qdd - m2 l cos(q) qd^2
//! p_x  = (tau2 - R_H (a + b)) / R_V                   (Eq. 9)
//! ```
//!
//! Measured (`p_xm`, `p_ym`): the centre of pressure of the calibrated cell
//! forces, `sum(F_i x_i) / sum(F_i)`, less the rig's mount point on the
//! plate.

use drivers::CELL_COUNT;

use crate::calibration::CellCalibration;
use crate::model::NominalModel;

/// The computed ZMP and what it was computed from.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ComputedZmp {
    /// ZMP on the ground, rig frame, m.
    pub x: f64,
    /// Estimated angular acceleration, rad/s^2.
    pub qdd: f64,
    /// Torque on body 2, N m.
    pub tau2: f64,
    /// Horizontal ground reaction, N.
    pub r_h: f64,
    /// Vertical ground reaction, N.
    pub r_v: f64,
}

/// Eq. 6 and 9 from the estimated state and the motor torque that was
/// applied (`model.motor_torque(v, qd)` with the bridge driven, 0 with it
/// open: no current flows).
pub fn computed_zmp(
    model: &NominalModel,
    q: f64,
    qd: f64,
    tau_m: f64,
    tau_fp_hat: f64,
) -> ComputedZmp {
    let m = model;
    let tau2 = tau_m + tau_fp_hat;
    let qdd = (tau2 + m.gravity_torque(q)) / m.inertia();
    let (sin, cos) = q.sin_cos();
    let r_h = m.m2 * m.l * sin * qd * qd - m.m2 * m.l * cos * qdd;
    let r_v = (m.m1 + m.m2) * m.g - m.m2 * m.l * sin * qdd - m.m2 * m.l * cos * qd * qd;
    ComputedZmp {
        x: (tau2 - r_h * (m.a + m.b)) / r_v,
        qdd,
        tau2,
        r_h,
        r_v,
    }
}

/// The measured ZMP.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MeasuredZmp {
    /// Centre of pressure in the rig's frame, x, m (NaN when not valid).
    pub x: f64,
    /// Centre of pressure in the rig's frame, y, m (NaN when not valid).
    pub y: f64,
    /// Calibrated force of each cell, N.
    pub forces: [f64; CELL_COUNT],
    /// Total vertical force, N.
    pub total: f64,
    /// Whether enough weight is on the plate for a centre of pressure.
    pub valid: bool,
}

/// The centre of pressure of the calibrated cells. Below `min_total` newtons
/// there is no meaningful centre (nothing on the plate): `valid` is false.
pub fn measured_zmp(cal: &CellCalibration, raw: &[i32; CELL_COUNT], min_total: f64) -> MeasuredZmp {
    let forces = cal.forces(raw);
    let total: f64 = forces.iter().sum();
    let mut mx = 0.0;
    let mut my = 0.0;
    for ((f, x), y) in forces.iter().zip(&cal.x).zip(&cal.y) {
        mx += f * x;
        my += f * y;
    }
    let valid = total.is_finite() && total > min_total;
    let (x, y) = if valid {
        (mx / total - cal.mount_x, my / total - cal.mount_y)
    } else {
        (f64::NAN, f64::NAN)
    };
    MeasuredZmp {
        x,
        y,
        forces,
        total,
        valid,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn computed_zmp_at_rest_is_the_centre_of_mass_projection() {
        let m = NominalModel::default();
        let q = 0.1_f64;
        // The voltage that holds the body still, and no disturbance.
        let v = -m.gravity_torque(q) * m.ra / m.ka;
        let z = computed_zmp(&m, q, 0.0, m.motor_torque(v, 0.0), 0.0);
        assert!(z.qdd.abs() < 1e-12);
        let expected = -m.m2 * m.l * q.sin() / (m.m1 + m.m2);
        assert!((z.x - expected).abs() < 1e-12, "{} vs {expected}", z.x);
    }

    #[test]
    fn measured_zmp_is_the_centre_of_pressure_less_the_mount() {
        let cal = CellCalibration {
            mount_x: 0.001,
            ..CellCalibration::default()
        };
        let g = cal.gain[0];
        // 1 N on cell 0 (+x +y) and 1 N on cell 1 (-x +y): centre at (0, +40 mm).
        let raw = [(1.0 / g) as i32, (1.0 / g) as i32, 0, 0];
        let z = measured_zmp(&cal, &raw, 0.1);
        assert!(z.valid);
        assert!((z.total - 2.0).abs() < 1e-9);
        assert!((z.x + 0.001).abs() < 1e-9 && (z.y - 0.04).abs() < 1e-9);
        assert!(!measured_zmp(&cal, &[0; CELL_COUNT], 0.1).valid);
    }
}
