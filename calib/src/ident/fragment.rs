//! From the four identified combinations to the `[model]` the controllers
//! use, and the TOML fragment daqd loads.
//!
//! A record of `v` and `q` fixes `I Ra/ka`, `m2 g l Ra/ka`, `fc Ra/ka` and
//! `kb + fv Ra/ka`, not the torque scale. The fragment keeps `m1`, `m2`,
//! `l`, `height`, `a`, `b`, `c`, `g` and `ra` at their configured values
//! (what a ruler, a balance and an ohmmeter measure) and sets, from them,
//!
//! ```text
//! ka  = Ra m2 g l / (m2 g l Ra/ka)        (the motor's gain ka/Ra)
//! izz = (I Ra/ka) (ka/Ra) - m2 l^2        (the inertia I)
//! kb  = kb + fv Ra/ka                     (viscous friction in with the back EMF)
//! ```
//!
//! so that the voltage law (Eq. 14), the observer (Eq. 16-17) and the
//! operational controller (Eq. 23) see exactly the identified combinations:
//! Eq. 14 is `v = (I Ra/ka) (u / I) - (m2 g l Ra/ka) sin q + kb qd`, and
//! the observer and Eq. 23 work in `u / I`. `fc` has no key in `[model]`
//! (the observer estimates friction as part of `tau_fp`); the fragment
//! states it in a comment.

use daq::model::NominalModel;
use nalgebra::{Matrix4, Vector4};

use super::fit::Fit;
use super::lumped::NAMES;

/// Why the identified combinations make no `[model]`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// The identified inertia is below the configured `m2 l^2`.
    #[error(
        "the identified inertia I = {inertia:.4e} kg m^2 (from I Ra/ka with the configured m2, l) is below m2 l^2 = {point:.4e} kg m^2: model.m2 or model.l of the record's configuration is wrong for this rig"
    )]
    Inertia {
        /// I.
        inertia: f64,
        /// m2 l^2.
        point: f64,
    },
    /// The model is refused by daqd's own check.
    #[error("the identified model is refused by daqd's check: {0}")]
    Refused(String),
}

/// A parameter of the identified `[model]` with its standard uncertainty
/// (given the configured values it is derived with; a kept combination's
/// assumed uncertainty included).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Derived {
    /// The `[model]` key (`ka`), or a name (`fc`).
    pub key: &'static str,
    /// Its unit.
    pub unit: &'static str,
    /// The value.
    pub value: f64,
    /// Its standard uncertainty.
    pub sigma: f64,
}

/// The identified model and what it was derived from.
#[derive(Debug, Clone, PartialEq)]
pub struct Identified {
    /// The `[model]` to write.
    pub model: NominalModel,
    /// `ka`, `izz`, `kb` and `fc` with their uncertainties.
    pub derived: [Derived; 4],
}

/// The derived parameters as functions of the combinations, given `base`.
fn derive(base: &NominalModel, l: [f64; 4]) -> [f64; 4] {
    let weight = base.m2 * base.g * base.l;
    let gain = weight / l[1]; // ka/Ra
    [
        base.ra * gain,
        l[0] * gain - base.m2 * base.l * base.l,
        l[3],
        l[2] * gain,
    ]
}

/// The `[model]` that reproduces `fit`'s combinations, the rest of `base`
/// kept.
pub fn identified_model(base: &NominalModel, fit: &Fit) -> Result<Identified, ModelError> {
    let l = fit.lumped.to_array();
    let values = derive(base, l);
    let point = base.m2 * base.l * base.l;
    if values[1] <= 0.0 {
        return Err(ModelError::Inertia {
            inertia: values[1] + point,
            point,
        });
    }
    let model = NominalModel {
        ka: values[0],
        izz: values[1],
        kb: values[2],
        ..*base
    };
    model
        .validate()
        .map_err(|e| ModelError::Refused(e.to_string()))?;
    // First-order propagation of the combinations' covariance.
    let mut jac = Matrix4::<f64>::zeros();
    for j in 0..4 {
        let h = 1e-7 * l[j].abs().max(1e-9);
        let mut up = l;
        up[j] += h;
        let moved = derive(base, up);
        for i in 0..4 {
            jac[(i, j)] = (moved[i] - values[i]) / h;
        }
    }
    let cov = jac * fit.covariance * jac.transpose();
    let sigma = Vector4::from_fn(|i, _| cov[(i, i)].max(0.0).sqrt());
    let info = [
        ("ka", "N m/A"),
        ("izz", "kg m^2"),
        ("kb", "V s/rad"),
        ("fc", "N m"),
    ];
    let derived = std::array::from_fn(|i| Derived {
        key: info[i].0,
        unit: info[i].1,
        value: values[i],
        sigma: sigma[i],
    });
    Ok(Identified { model, derived })
}

/// The `[model]` fragment: every key, the identified ones marked, the
/// combinations with their uncertainties and the fit's figures in comments.
pub fn fragment(source: &str, fit: &Fit, id: &Identified) -> String {
    let m = &id.model;
    let mut out = format!(
        "# [model] identified by daq-ident from {source}\n\
         # (docs/identification.md). Output-error fit of Eq. 12 over {} ticks in {} segments,\n\
         # RMS residual {:.3e} rad ({:.2} encoder counts).\n\
         # Identified (value, standard uncertainty):\n",
        fit.residuals,
        fit.segments,
        fit.rms_rad,
        fit.rms_rad / (std::f64::consts::TAU / 4000.0)
    );
    for (i, (name, unit)) in NAMES.iter().enumerate() {
        let value = fit.lumped.to_array()[i];
        out += &if fit.kept[i] {
            format!(
                "#   {name:<14} = {value:.6e} +- {:.2e} {unit} (kept as configured: --keep; taken as known to {:.0} %)\n",
                fit.sigma_with_kept[i],
                100.0 * super::fit::KEPT_RELATIVE_SIGMA
            )
        } else {
            format!(
                "#   {name:<14} = {value:.6e} +- {:.2e} {unit} (+- {:.2e} with what is kept)\n",
                fit.sigma[i], fit.sigma_with_kept[i]
            )
        };
    }
    out += "# Kept as configured (a record of v and q does not determine them): m1, m2, l, height, a, b, c, g, ra.\n";
    for d in &id.derived {
        let note = match d.key {
            "fc" => " (no [model] key: the observer estimates friction)",
            "kb" => " (kb + fv Ra/ka: viscous friction with the back EMF)",
            _ => "",
        };
        out += &format!(
            "#   {} = {:.6e} +- {:.2e} {}{note}\n",
            d.key, d.value, d.sigma, d.unit
        );
    }
    out += &format!(
        "[model]\nm1 = {:e}\nm2 = {:e}\nizz = {:e}\ng = {:e}\nl = {:e}\nheight = {:e}\na = {:e}\nb = {:e}\nc = {:e}\nra = {:e}\nka = {:e}\nkb = {:e}\n",
        m.m1, m.m2, m.izz, m.g, m.l, m.height, m.a, m.b, m.c, m.ra, m.ka, m.kb
    );
    out
}
