//! Access for the frequency-domain tools (`admittance::linearised`,
//! `admittance::measured`): the parts of a running [`Engine`] that a
//! numerical linearisation writes and a perturbation injection drives.
//! Nothing here changes how the engine steps.

use super::{Engine, EngineError};
use crate::plant::{Plant, PlantMeasurements};
use gfm_firmware::{Controller, Real};

impl<T: Real> Engine<T> {
    /// The plant, writable (network state, source perturbation).
    pub(crate) fn plant_mut(&mut self) -> &mut Plant {
        &mut self.plant
    }

    /// The controller, writable (its state, through `state_mut`).
    pub(crate) fn controller_mut(&mut self) -> &mut Controller<T> {
        &mut self.controller
    }

    /// Whether the result of a tick is applied one period later
    /// (`computation_delay_periods = 1`, `tau_d = 1.5 T_s`).
    pub(crate) fn is_delayed(&self) -> bool {
        self.delayed
    }

    /// The converter voltage computed last tick and applied over the coming
    /// period (used only with the computation delay), abc, V.
    pub(crate) fn next_converter_voltage_abc_v(&self) -> [f64; 3] {
        self.e_next_abc_v
    }

    /// Overwrites the converter voltage queued for the coming period, abc, V.
    pub(crate) fn set_next_converter_voltage_abc_v(&mut self, e_abc_v: [f64; 3]) {
        self.e_next_abc_v = e_abc_v;
    }

    /// One control period with `dv_abc_v` added to the PCC voltage the
    /// controller samples (after the sensor model), V: the measurement
    /// input of the numerical linearisation. The plant sees no change.
    pub(crate) fn step_with_sampled_voltage_offset(
        &mut self,
        dv_abc_v: [f64; 3],
    ) -> Result<(), EngineError> {
        self.advance(
            |m| {
                for (v, dv) in m.v_abc_v.iter_mut().zip(dv_abc_v) {
                    *v += dv;
                }
            },
            |_, _, host| *host,
        )
    }

    /// What the controller sampled at the last tick.
    pub(crate) fn last_measurements(&self) -> &PlantMeasurements {
        &self.last_m
    }
}
