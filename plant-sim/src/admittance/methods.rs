//! A scenario's per-unit admittance by the analytic model or by simulated
//! injection, at given frequencies: what `plant-sim admittance` and
//! `gfm_va.admittance` compute (the linearised one is
//! [`sweep_at`]`(&Linearised, ..)`).

use super::{
    sweep_at, to_pu, Admittance, InnerLoops, LoopError, LoopSetup, MeasureOptions, MeasuredPoint,
    Measurement, OperatingPoint, OuterLoops, SweepRow,
};
use crate::analysis::passivity::lambda_min;
use crate::scenario::Scenario;
use gfm_firmware::Real;

/// The analytic model of `scenario` under `setup`: `Y_outer` with the power
/// loops linearised at the operating point solved on the scenario's grid
/// (`outer_loops`), or `Y_inner` of eq. (y), with the delay `tau_d_s`
/// (default: the setup's, `(computation_delay_periods + 0.5) T_s`; 0 the
/// delay-free model), per unit at `f_hz` \[Hz, dq frame\].
pub fn analytic_pu(
    scenario: &Scenario,
    setup: &LoopSetup,
    outer_loops: bool,
    tau_d_s: Option<f64>,
    f_hz: &[f64],
) -> Result<Vec<SweepRow>, LoopError> {
    let s = setup.apply(scenario)?;
    let tau_d = tau_d_s.unwrap_or_else(|| setup.tau_d_s(scenario));
    let d = &s.design;
    let model: Box<dyn Admittance> = if outer_loops {
        let op = OperatingPoint::solve_network(
            d,
            &s.topology,
            &s.grid,
            s.operating_point.p_r_pu,
            s.operating_point.q_r_pu,
        )?;
        Box::new(OuterLoops::new(d, &op, tau_d)?)
    } else {
        Box::new(InnerLoops::new(d, tau_d)?)
    };
    Ok(sweep_at(model.as_ref(), d.bases.z_ohm, f_hz))
}

/// The paper's Section V-A measurement on the simulated loop (controller in
/// `T`): per frequency a d- and a q-axis injection run, in parallel
/// (`on_run_done` after each run), or all frequencies in two multitone
/// runs. Each row is per unit at the frequency measured (rounded to the
/// DFT grid), beside its point (`Y` in siemens, the uncertainty).
pub fn measured_pu<T: Real>(
    scenario: &Scenario,
    setup: &LoopSetup,
    opts: &MeasureOptions,
    multitone: bool,
    f_hz: &[f64],
    on_run_done: &(dyn Fn() + Sync),
) -> Result<Vec<(SweepRow, MeasuredPoint)>, LoopError> {
    let m = Measurement::<T>::new(scenario, setup, opts)?;
    let points = if multitone {
        m.multitone(f_hz)?
    } else {
        m.sweep(f_hz, on_run_done)
            .into_iter()
            .collect::<Result<Vec<_>, _>>()?
    };
    Ok(points
        .into_iter()
        .map(|p| {
            let y_pu = to_pu(&p.y, m.z_base_ohm);
            let row = SweepRow {
                f_hz: p.f_hz,
                y_pu,
                lambda_min_pu: lambda_min(&y_pu),
            };
            (row, p)
        })
        .collect())
}
