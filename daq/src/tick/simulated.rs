//! The simulated rig's own commands (test masses, lifting the rig, standing
//! the body up, scenarios): refused on real hardware.

use drivers::Rig;
use drivers::mock::{DisturbanceConfig, PlateError, PlateMass};

use super::TickCore;
use crate::daemon::commands::Outcome;
use crate::experiment::Experiment;

/// A test mass on the simulated plate.
pub(super) fn place_mass(rig: &mut dyn Rig, mass: PlateMass) -> Outcome {
    match rig.simulation() {
        None => Outcome::Refused("test masses exist only on the simulated rig"),
        Some(sim) => match sim.place_mass(mass) {
            Ok(()) => Outcome::Accepted("mass placed"),
            Err(PlateError::Invalid) => Outcome::Refused(
                "the mass must be > 0 and at most 10 kg, within 0.2 m of the centre",
            ),
            Err(PlateError::Full) => Outcome::Refused("the plate holds the most masses it takes"),
        },
    }
}

/// Every test mass off the simulated plate.
pub(super) fn clear_masses(rig: &mut dyn Rig) -> Outcome {
    match rig.simulation() {
        None => Outcome::Refused("test masses exist only on the simulated rig"),
        Some(sim) => {
            sim.clear_masses();
            Outcome::Accepted("masses removed")
        }
    }
}

/// The simulated rig on or off the plate. The mock's "lift" only takes the
/// rig's weight off the cells: it may keep balancing in the air.
pub(super) fn rig_on_plate(rig: &mut dyn Rig, on: bool) -> Outcome {
    match rig.simulation() {
        None => Outcome::Refused("only the simulated rig can be lifted by command"),
        Some(sim) => {
            sim.set_rig_on_plate(on);
            Outcome::Accepted(if on {
                "rig on the plate"
            } else {
                "rig off the plate"
            })
        }
    }
}

impl TickCore {
    /// Starts a scenario's disturbance on the simulated rig, with its
    /// controller and compensation.
    pub(super) fn scenario(
        &mut self,
        rig: &mut dyn Rig,
        experiment: Option<Experiment>,
    ) -> Outcome {
        let Some(sim) = rig.simulation() else {
            return Outcome::Refused("scenarios exist only on the simulated rig");
        };
        let disturbance = experiment
            .as_ref()
            .map_or(DisturbanceConfig::None, |e| e.disturbance.clone());
        if sim.start_disturbance(&disturbance).is_err() {
            return Outcome::Refused("the scenario could not be started");
        }
        if let Some(e) = experiment {
            self.config.control.mode = e.mode;
            self.stack.select(&self.config.control, e.mode);
            self.stack.set_compensation(e.compensation);
        }
        Outcome::Accepted("scenario started")
    }

    /// Stands the simulated body up at rest (output off only).
    pub(super) fn stand_up(&mut self, rig: &mut dyn Rig) -> Outcome {
        let driven = self.supervisor.state().drives();
        match rig.simulation() {
            None => Outcome::Refused(
                "only the simulated body stands up by command: stand the rig up by hand",
            ),
            Some(_) if driven => Outcome::Refused("the output is driven: disarm first"),
            Some(sim) => match sim.stand_up() {
                Ok(()) => Outcome::Accepted("the simulated body stands upright at rest"),
                Err(_) => Outcome::Refused("the output is driven: disarm first"),
            },
        }
    }
}
