//! Three stability verdicts on one closed loop, side by side:
//!
//! 1. **Eigenvalues** of the linearised sampled-data loop
//!    ([`Linearised`], `f64` controller; also the `f32` one): stable iff
//!    `max |z| < 1`. This is the exact small-signal verdict on the code
//!    that runs.
//! 2. **Generalized Nyquist** (eq. Lm), the paper's frequency-domain
//!    criterion: `L_m = det(I + Y_g^-1 Y_c) - 1` with `Y_g` the grid
//!    admittance seen from the node the controller measures ([`y_grid_dq`];
//!    for the L filter `C_g` in parallel with the `R_g`-`L_g` branch) and `Y_c` the **analytic** `Y_outer` (continuous,
//!    with the pure delay `tau_d`), on an adaptively refined sweep from
//!    0.01 Hz to 100 kHz. The analytic model is used because the criterion
//!    needs `Y_c(j w)` on the whole imaginary axis, and the sampled-data
//!    admittance is only defined (periodic) below `f_s/2`. `P`, the
//!    open-loop RHP poles of `Y_g^-1 Y_c`, are those of `Y_c` (the grid
//!    impedance is passive): counted as the unstable eigenvalues of the
//!    linearised converter on a stiff grid at the same PCC voltage (a
//!    voltage-fed converter, whose poles are the poles of `Y_c`).
//! 3. **Time domain** ([`time_domain`]): the scenario run by the engine,
//!    its segments' growth estimates (`engine::summary`).
//!
//! A scenario whose events change `f_ff` is assessed once per `f_ff` in
//! force ([`feedforward_cases`]).

use super::closed_loop::{LoopError, LoopSetup};
use super::linearised::{EigenVerdict, LinearisationOptions, Linearised, Mode};
use super::{OperatingPoint, OuterLoops};
use crate::analysis::nyquist::{
    determinant_nyquist_adaptive, AdaptiveOptions, NyquistDeterminant, NyquistVerdict,
    NyquistWarning,
};
use crate::engine::summary::{Summary, SummaryBuilder};
use crate::engine::Engine;
use crate::plant::network::y_grid_dq;
use crate::plant::Topology;
use crate::scenario::{Action, Scenario};
use gfm_firmware::Feedforward;
use serde::Serialize;

/// Lowest frequency of the Nyquist sweep \[Hz\].
pub const NYQUIST_F_MIN_HZ: f64 = 0.01;
/// Highest frequency of the Nyquist sweep \[Hz\].
pub const NYQUIST_F_MAX_HZ: f64 = 1e5;

/// The determinant Nyquist test in brief.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NyquistSummary {
    /// Where `Y_c` comes from.
    pub y_c: &'static str,
    /// `N`: clockwise encirclements of `-1`.
    pub encirclements_cw: i64,
    /// `P`: RHP poles of `Y_c` (from the stiff-grid linearisation).
    pub open_loop_rhp_poles: usize,
    /// `Z = N + P`.
    pub closed_loop_rhp_poles: i64,
    /// The verdict.
    pub verdict: NyquistVerdict,
    /// Closest approach of `L_m` to `-1`.
    pub min_distance_to_critical: f64,
    /// Where \[Hz\].
    pub f_closest_hz: f64,
    /// Points of the refined sweep.
    pub points: usize,
    /// What makes the count less certain.
    pub warnings: Vec<NyquistWarning>,
}

/// Eigenvalue and Nyquist verdicts for one feedforward.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Assessment {
    /// `f_ff` \[Hz\] (0: off; `None`: unfiltered).
    pub f_ff_hz: Option<f64>,
    /// Loop delay `tau_d` \[s\].
    pub tau_d_s: f64,
    /// Eigenvalues, `f64` controller.
    pub eigen: EigenVerdict,
    /// Eigenvalues, `f32` controller (the MCU's arithmetic).
    pub eigen_f32: EigenVerdict,
    /// The least damped modes (largest `|z|` first), `f64`.
    pub modes: Vec<Mode>,
    /// States of the linearised loop (after dropping inert ones).
    pub states: usize,
    /// The Nyquist test.
    pub nyquist: NyquistSummary,
    /// The Nyquist curve (for plots).
    #[serde(skip)]
    pub nyquist_curve: NyquistDeterminant,
    /// Eigenvalues (both precisions) and Nyquist say the same.
    pub agree: bool,
}

impl Assessment {
    /// One case of `plant-sim stability --json`, starting at `from_t_s`:
    /// `{"from_t_s", "f_ff_hz", "tau_d_s", "states", "eigen": {"stable",
    /// "max_abs_z", "f_hz", "growth_per_s", "damping", "unstable_modes",
    /// "unstable_eigenvalues"},
    /// "eigen_f32": {...}, "modes", "nyquist", "agree"}`.
    pub fn case_json(&self, from_t_s: f64) -> serde_json::Value {
        let eig = |v: &EigenVerdict| {
            serde_json::json!({
                "stable": v.stable,
                "max_abs_z": v.dominant.abs_z,
                "f_hz": v.dominant.f_hz,
                "growth_per_s": v.dominant.growth_per_s,
                "damping": v.dominant.damping,
                "unstable_modes": v.unstable_modes,
                "unstable_eigenvalues": v.unstable_eigenvalues,
            })
        };
        serde_json::json!({
            "from_t_s": from_t_s,
            "f_ff_hz": self.f_ff_hz,
            "tau_d_s": self.tau_d_s,
            "states": self.states,
            "eigen": eig(&self.eigen),
            "eigen_f32": eig(&self.eigen_f32),
            "modes": self.modes,
            "nyquist": self.nyquist,
            "agree": self.agree,
        })
    }
}

fn f_ff_of(ff: Feedforward<f64>) -> Option<f64> {
    match ff {
        Feedforward::Unfiltered => None,
        other => Some(other.f_ff_hz()),
    }
}

/// Assesses the closed loop of `scenario` under `setup` (see the module
/// docs). `modes` is how many leading modes to report.
pub fn assess(
    scenario: &Scenario,
    setup: &LoopSetup,
    modes: usize,
) -> Result<Assessment, LoopError> {
    let opts = LinearisationOptions::default();
    let lin = Linearised::new::<f64>(scenario, setup, &opts)?;
    let lin32 = Linearised::new::<f32>(scenario, setup, &opts)?;
    let s = setup.apply(scenario)?;
    let tau_d_s = setup.tau_d_s(scenario);
    let op = OperatingPoint::solve_network(
        &s.design,
        &s.topology,
        &s.grid,
        s.operating_point.p_r_pu,
        s.operating_point.q_r_pu,
    )?;
    let outer = OuterLoops::new(&s.design, &op, tau_d_s)?;
    let p = converter_rhp_poles(&s, &op, setup)?;
    let grid = s.grid;
    let options = AdaptiveOptions {
        n_initial: 1500,
        ..AdaptiveOptions::default()
    };
    let curve = determinant_nyquist_adaptive(
        |f| {
            let sj = super::s_of_hz(f);
            (y_grid_dq(&s.topology, &grid, sj), outer.y(sj))
        },
        NYQUIST_F_MIN_HZ,
        NYQUIST_F_MAX_HZ,
        p,
        &options,
    )
    .map_err(|e| LoopError::NotSettled {
        what: format!("the Nyquist sweep ({e})"),
        t_s: 0.0,
    })?;
    let nyquist = NyquistSummary {
        y_c: "analytic Y_outer (continuous, pure delay tau_d)",
        encirclements_cw: curve.encirclements_cw,
        open_loop_rhp_poles: curve.open_loop_rhp_poles,
        closed_loop_rhp_poles: curve.closed_loop_rhp_poles,
        verdict: curve.verdict,
        min_distance_to_critical: curve.min_distance_to_critical,
        f_closest_hz: curve.f_closest_hz,
        points: curve.f_hz.len(),
        warnings: curve.warnings.clone(),
    };
    let eigen = lin.verdict();
    let eigen_f32 = lin32.verdict();
    let nyquist_stable = match curve.verdict {
        NyquistVerdict::Stable => Some(true),
        NyquistVerdict::Unstable => Some(false),
        _ => None,
    };
    Ok(Assessment {
        f_ff_hz: f_ff_of(s.converter.feedforward),
        tau_d_s,
        agree: nyquist_stable == Some(eigen.stable) && eigen.stable == eigen_f32.stable,
        eigen,
        eigen_f32,
        modes: lin.modes().into_iter().take(modes).collect(),
        states: lin.kept.len(),
        nyquist,
        nyquist_curve: curve,
    })
}

/// Unstable poles of the converter admittance `Y_c`: the linearised loop
/// of the same converter at the same operating point on a stiff grid
/// (`L_g = 1e-3` pu, no `R_g`, no `C_g`, the source at the PCC voltage
/// `|v0|`), counted outside the unit circle.
pub fn converter_rhp_poles(
    scenario: &Scenario,
    op: &OperatingPoint,
    setup: &LoopSetup,
) -> Result<usize, LoopError> {
    let mut stiff = scenario.clone();
    let b = &scenario.design.bases;
    stiff.grid.l_g_h = 1e-3 * b.z_ohm / b.omega_rad_s;
    stiff.grid.r_g_ohm = 0.0;
    stiff.grid.c_g_f = 0.0;
    // Y_c is the converter seen from the node it measures: a filter
    // capacitor and grid-side inductor belong to Y_g.
    stiff.topology = Topology::L;
    stiff.grid.v_ll_rms_v = op.v_v.norm() / 0.816_496_580_927_726;
    // The setup's changes are already in `scenario`; keep its delay.
    let setup = LoopSetup {
        feedforward: None,
        without_capacitor: false,
        ..*setup
    };
    let lin = Linearised::new::<f64>(&stiff, &setup, &LinearisationOptions::default())?;
    Ok(lin
        .modes()
        .iter()
        .filter(|m| m.abs_z >= 1.0)
        .map(|m| if m.z_im.abs() > 0.0 { 2 } else { 1 })
        .sum())
}

/// The feedforwards a scenario runs with: at `t = 0` and after each event
/// that changes it, as `(t_s, feedforward)`, each distinct one once.
pub fn feedforward_cases(scenario: &Scenario) -> Vec<(f64, Feedforward<f64>)> {
    let mut out = vec![(0.0, scenario.feedforward())];
    for ev in &scenario.events {
        for a in &ev.actions {
            if let Action::Feedforward(ff) = a {
                if !out.iter().any(|(_, f)| f == ff) {
                    out.push((ev.t_s, *ff));
                }
            }
        }
    }
    out
}

/// The feedforward in force at `t_s` in `scenario`.
pub fn feedforward_at(scenario: &Scenario, t_s: f64) -> Feedforward<f64> {
    let mut ff = scenario.feedforward();
    for ev in &scenario.events {
        if ev.t_s <= t_s + 1e-12 {
            for a in &ev.actions {
                if let Action::Feedforward(f) = a {
                    ff = *f;
                }
            }
        }
    }
    ff
}

/// The time-domain verdict: `scenario` run by the engine (controller in
/// `f32` unless `double`), summarised per segment.
pub fn time_domain(scenario: &Scenario, double: bool) -> Result<Summary, LoopError> {
    fn run<T: gfm_firmware::Real>(s: &Scenario, float: &str) -> Result<Summary, LoopError> {
        let mut e = Engine::<T>::new(s)?;
        let mut summary = SummaryBuilder::new(s, float);
        e.run(|e| summary.push(&e.sample()))?;
        Ok(summary.finish())
    }
    if double {
        run::<f64>(scenario, "f64")
    } else {
        run::<f32>(scenario, "f32")
    }
}
