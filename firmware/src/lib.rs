//! `no_std` grid-forming converter control after L. Stojanović, P. Sbabo,
//! P. Mattavelli, M. Bongiorno, *Internal-Model-Control-Based Virtual
//! Admittance Emulation for Enhanced Grid-Forming Performance*, submitted to
//! IEEE ("the paper"; its equations and figures are cited by their LaTeX
//! labels, mapped to figure numbers in `docs/figures.md`).
//!
//! One module per block of the paper's Fig. 1:
//!
//! | module | block | equations |
//! |---|---|---|
//! | [`transforms`] | Clarke/Park | |
//! | [`discretise`] | continuous sections, Tustin | |
//! | [`current_controller`] | `G_ireg`, `G_dec`, anti-windup | Gireg, Gdec |
//! | [`feedforward`] | `G_ff` | Gff |
//! | [`virtual_admittance`] | `G_va`, conventional and IMC | Gvreg_conv, yv, Gvreg_prop, Gva_prop_* |
//! | [`power_loops`] | outer PQ loops, angle, back-EMF | Fig. 1(a) |
//! | [`controller`] | the `tick()` chain | Fig. 1(b) |
//! | [`peak_limit`] | phase-peak correction of the current limit (unbalance) | |
//! | [`supervisor`] | start-up PLL, reference ramp, trip and restart | |
//! | [`params`] | Table I, Table II, validation | |
//!
//! No heap, no panics in [`Controller::tick`], `f32` (Cortex-M4F) or `f64`.
//! The hot path uses only IEEE arithmetic, `sqrt`, `floor` and
//! compare-and-select, so it is bit-identical across targets.
#![no_std]
#![deny(missing_docs)]

#[cfg(any(test, feature = "std"))]
extern crate std;

pub mod controller;
pub mod current_controller;
pub mod discretise;
pub mod feedforward;
pub mod params;
pub mod peak_limit;
pub mod power_loops;
pub mod real;
#[cfg(feature = "state-vector")]
pub mod state_vector;
pub mod supervisor;
pub mod transforms;
pub mod virtual_admittance;

#[cfg(test)]
mod testbench;

pub use controller::{Controller, ControllerState, Fault, Measurements, Output, Status, Telemetry};
pub use current_controller::{CurrentController, CurrentControllerState};
pub use discretise::{FirstOrder, Section, SectionState, Tustin};
pub use feedforward::{Feedforward, FeedforwardFilter};
pub use num_complex::Complex;
pub use params::{
    check_power_references, Bases, Design, Limits, Param, ParamError, Params, ParamsBuilder,
    Reason, SupervisorDesign, I_BASE_RANGE_A, MIN_POLE_TS, TABLE_I, TABLE_II_1KW, TABLE_II_5KW,
};
pub use peak_limit::{PhasePeakLimit, PhasePeakState};
pub use power_loops::{PowerLoopDesign, PowerLoopGains, PowerLoopOutput, PowerLoopState};
pub use real::{clamp, max2, min2, sin_cos, wrap_angle, Real};
pub use supervisor::{Pll, PllState, Ramp, RestartBudget, Supervisor};
pub use transforms::{clarke, inv_clarke, inv_park, park, Abc, PEAK_PER_LL_RMS};
pub use virtual_admittance::{
    y_v, ImcClosedForm, VaContinuous, VaDesign, VaState, VirtualAdmittance,
};
