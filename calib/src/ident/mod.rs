//! Identification of the rig's own model (Eq. 12) from a record of an
//! excitation run: `daq-ident RECORD.mcap`.
//!
//! - [`data`]: the excited ticks of a record, checked whole.
//! - [`lumped`]: the four combinations of Eq. 12 a record of `v` and `q`
//!   determines.
//! - [`filter`]: the zero-phase filter and derivatives.
//! - [`simulate`]: Eq. 12 simulated under the recorded voltage.
//! - [`fit`]: the output-error fit with its uncertainties and refusals.
//! - [`scale`]: the torque scale from the load cells.
//! - [`fragment`]: the `[model]` that reproduces the fit, as TOML.
//! - [`run`]: an excitation run on the mock, recorded by the daemon itself.
//! - [`compare`]: the controllers with the identified model against Table
//!   1's on a mock whose truth is neither.
//!
//! docs/identification.md says which experiment determines what, and why.

pub mod compare;
pub mod data;
pub mod filter;
pub mod fit;
pub mod fragment;
pub mod lumped;
pub mod run;
pub mod scale;
pub mod simulate;

use std::path::Path;

use daq_record::read_recording;

/// Why a record was not identified from; the message says why.
#[derive(Debug, thiserror::Error)]
pub enum IdentError {
    /// The record could not be read (it names the file).
    #[error(transparent)]
    Read(#[from] daq_record::ReadError),
    /// The record lacks what the fit needs.
    #[error("{path}: {error}")]
    Data {
        /// The file.
        path: String,
        /// What it lacks.
        error: data::DataError,
    },
    /// The fit was refused.
    #[error("{path}: {}{error}", disturbed.as_deref().map(|k| format!("the likely cause: {}; the fit: ", disturbed_hint(k))).unwrap_or_default())]
    Fit {
        /// The file.
        path: String,
        /// Why.
        error: fit::FitError,
        /// The disturbance the record's mock ran, if any (a likely cause).
        disturbed: Option<String>,
    },
    /// The cells give no torque scale.
    #[error("{path}: {error}")]
    Scale {
        /// The file.
        path: String,
        /// Why.
        error: scale::ScaleError,
    },
    /// The fit makes no `[model]`.
    #[error("{path}: {error}")]
    Model {
        /// The file.
        path: String,
        /// Why.
        error: fragment::ModelError,
    },
}

/// The kind of disturbance (`[mock.disturbance] kind`) the mock of a
/// record taken with `config` ran, if any: the fit takes an outside torque
/// for the rig's own dynamics, so such a record identifies a wrong model.
pub fn mock_disturbance(config: &daq::Config) -> Option<String> {
    if config.driver != daq::config::DriverConfig::Mock
        || config.mock.disturbance == drivers::mock::DisturbanceConfig::None
    {
        return None;
    }
    let table = toml::Value::try_from(&config.mock.disturbance).ok()?;
    Some(table.get("kind")?.as_str()?.to_owned())
}

/// What to say of a record whose mock ran the disturbance `kind`.
pub fn disturbed_hint(kind: &str) -> String {
    format!(
        "the record's mock ran the `{kind}` disturbance ([mock.disturbance]), which the fit takes for the rig's own dynamics: record the excitation without one (daqd --scenario none; docs/identification.md)"
    )
}

/// Everything one identification gives.
#[derive(Debug, Clone)]
pub struct Identification {
    /// The record's data.
    pub data: data::Excited,
    /// The fit.
    pub fit: fit::Fit,
    /// The `[model]` from it.
    pub identified: fragment::Identified,
}

/// Where the torque scale (`ka/Ra`, which a record of `v` and `q` does not
/// determine) comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TorqueScale {
    /// The load cells' moment: m1, m2, izz and ka identified.
    Cells,
    /// The configured m2 and l: m1 and m2 kept.
    Configured,
}

/// Reads `path` and identifies Eq. 12 from its excited ticks, the `kept`
/// combinations held at the configured model's values, the torque scale
/// from `scale`.
pub fn identify(
    path: &Path,
    kept: fit::Kept,
    scale: TorqueScale,
) -> Result<Identification, IdentError> {
    identify_recording(&read_recording(path, false)?, path, kept, scale)
}

/// Identifies Eq. 12 from `recording` (read from `path`, named in the
/// errors), as [`identify`] does: for a recording whose metadata the caller
/// has completed (`daq-ident --config`).
pub fn identify_recording(
    recording: &daq_record::Recording,
    path: &Path,
    kept: fit::Kept,
    scale: TorqueScale,
) -> Result<Identification, IdentError> {
    let name = path.display().to_string();
    let data =
        data::excited_stretches(recording, fit::SEGMENT_S).map_err(|error| IdentError::Data {
            path: name.clone(),
            error,
        })?;
    let base = data.config.model;
    // The configured model's combinations, with Table 1's Coulomb friction
    // (`[model]` has none) and its viscous friction in kb: the start, and
    // what a kept combination is held at.
    let configured = lumped::Lumped::of_model(&base, drivers::mock::PlantParams::default().fc, 0.0);
    let fit = fit::fit(&data, configured, kept).map_err(|error| IdentError::Fit {
        path: name.clone(),
        error,
        disturbed: mock_disturbance(&data.config),
    })?;
    let scale = match scale {
        TorqueScale::Cells => {
            Some(
                scale::torque_scale(&data, &fit, &base).map_err(|error| IdentError::Scale {
                    path: name.clone(),
                    error,
                })?,
            )
        }
        TorqueScale::Configured => None,
    };
    let identified = fragment::identified_model(&base, &fit, scale)
        .map_err(|error| IdentError::Model { path: name, error })?;
    Ok(Identification {
        data,
        fit,
        identified,
    })
}
