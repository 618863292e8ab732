//! Nyquist figures: Fig. exp_ap1_nyq and exp_ap2_nyq, the determinant
//! generalized Nyquist criterion on `L_m = det(I + Y_g^-1 Y_c) - 1`
//! (eq. Lm) for the laboratory set-up (Table II at 5 kW, lab grid with
//! `C_g`), `f_ff` 1500 and 150 Hz.

use super::cases::{ff_label, fmt_hz, va_name, FigureCase, Inputs, LINEARISED_METHOD};
use super::{freqs, Check, Content, Figure, FigureError, NyquistCase, NyquistPlot};
use crate::admittance::{s_of_hz, y_grid, LoopSetup, OuterLoops};
use crate::analysis::nyquist::{
    determinant_nyquist_adaptive, l_m, AdaptiveOptions, NyquistVerdict,
};
use gfm_firmware::{Feedforward, VaDesign};
use rayon::prelude::*;

/// The sweep of the Nyquist test \[Hz\]: far enough down that `L_m` sits on
/// its constant low-frequency asymptote and far enough up (beyond `f_s/2`
/// of Table II, 25 kHz) that it has returned to 0.
const NYQUIST_F_HZ: (f64, f64) = (1e-3, 1e6);

/// The `f_ff` of the laboratory stability tests (Section V-B) \[Hz\].
const LAB_FF_HZ: [f64; 2] = [1500.0, 150.0];

fn nyquist_case(inputs: &Inputs, scenario: &str, f_ff_hz: f64) -> Result<NyquistCase, FigureError> {
    let setup = LoopSetup {
        feedforward: Some(Feedforward::LowPass { f_ff_hz }),
        ..Default::default()
    };
    let case = FigureCase::load(inputs, scenario, setup)?;
    let d = case.design();
    let grid = case.grid();
    let op = case.operating_point()?;
    let outer = OuterLoops::new(&d, &op, case.tau_d_s())?;
    // Finer than the default refinement: the curve is drawn, not only counted.
    let options = AdaptiveOptions {
        n_initial: inputs.size.points.max(200),
        target_phase_step_rad: std::f64::consts::PI / 48.0,
        target_magnitude_ratio: 1.1,
        ..Default::default()
    };
    let result = determinant_nyquist_adaptive(
        |f| {
            let s = s_of_hz(f);
            (y_grid(&grid, s), outer.y(s))
        },
        NYQUIST_F_HZ.0,
        NYQUIST_F_HZ.1,
        0,
        &options,
    )
    .map_err(|source| FigureError::Nyquist {
        case: scenario.to_string(),
        source,
    })?;
    let f_dots = freqs(1.0, super::admittance::EXP_F_HZ.1, inputs.size.dots * 2);
    let sim = case.linearised(&f_dots)?;
    let eigen = case.eigen()?;
    let harmonic = case
        .modes()?
        .into_iter()
        .filter(|m| m.f_hz > 100.0)
        .min_by(|a, b| a.damping.total_cmp(&b.damping));
    let z = case.z_base_ohm();
    let dots = sim
        .iter()
        .filter_map(|r| {
            let y_g = y_grid(&grid, s_of_hz(r.f_hz)) * num_complex::Complex64::new(z, 0.0);
            l_m(&y_g, &r.y_pu).map(|l| (r.f_hz, l))
        })
        .collect();
    Ok(NyquistCase {
        label: format!(
            "{} VA, {}",
            va_name(case.va()),
            ff_label(case.feedforward())
        ),
        va: case.va(),
        f_ff_hz,
        result,
        dots,
        eigen,
        harmonic,
    })
}

fn nyquist_figure(inputs: &Inputs, va: VaDesign, id: &'static str) -> Result<Figure, FigureError> {
    let cases = LAB_FF_HZ
        .par_iter()
        .map(|&f_ff| {
            let scenario = match va {
                VaDesign::Conventional => "lab-conv-ff-step",
                VaDesign::Imc if f_ff > 1000.0 => "lab-imc-ff1500",
                VaDesign::Imc => "lab-imc-ff150",
            };
            nyquist_case(inputs, scenario, f_ff)
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut checks = Vec::new();
    for c in &cases {
        let r = &c.result;
        let unstable_expected = va == VaDesign::Conventional && c.f_ff_hz > 1000.0;
        let nyq_unstable = r.verdict == NyquistVerdict::Unstable;
        let nyq_stable = r.verdict == NyquistVerdict::Stable;
        let e = &c.eigen;
        let holds = if unstable_expected {
            nyq_unstable && !e.stable
        } else {
            nyq_stable && e.stable
        };
        let warn = if r.warnings.is_empty() {
            String::new()
        } else {
            format!("; warnings: {:?}", r.warnings)
        };
        checks.push(Check::new(
            format!(
                "{id}/ff{}Hz",
                fmt_hz(c.f_ff_hz)
            ),
            format!(
                "{} VA, f_ff = {} Hz: {} predicted (P = 0 open-loop RHP poles)",
                va_name(va),
                fmt_hz(c.f_ff_hz),
                if unstable_expected {
                    "L_m encircles -1: an instability is"
                } else {
                    "L_m does not encircle -1: stable operation is"
                }
            ),
            format!(
                "N = {} clockwise encirclement(s) of -1, Z = N + P = {} ({:?}); closest approach to -1: {:.3} at {} Hz; \
                 eigenvalues of the linearised loop: max |z| = {:.5} at {} Hz, {} ({} unstable pair(s), i.e. {} RHP poles){}{}",
                r.encirclements_cw,
                r.closed_loop_rhp_poles,
                r.verdict,
                r.min_distance_to_critical,
                fmt_hz(r.f_closest_hz),
                e.dominant.abs_z,
                fmt_hz(e.dominant.f_hz),
                if e.stable { "stable" } else { "unstable" },
                e.unstable_modes,
                2 * e.unstable_modes,
                c.harmonic.map_or(String::new(), |m| format!(
                    "; least damped mode above 100 Hz: {} Hz, damping ratio {:+.4}",
                    fmt_hz(m.f_hz),
                    m.damping
                )),
                warn
            ),
            r.closed_loop_rhp_poles as f64,
            holds,
        ));
    }
    let case0 = FigureCase::load(inputs, "lab-conv-ff-step", LoopSetup::default())?;
    let g = case0.grid();
    Ok(Figure {
        id,
        title: format!(
            "Fig. {id}: Nyquist plot of L_{{m}}, {} VA (Table II, S_{{base}} = 5 kW)",
            va_name(va)
        ),
        caption: format!(
            "L_m = det(I + Y_g^-1 Y_c) - 1 (eq. Lm) for the laboratory set-up: the Table II converter (5 kW) with the {} VA, \
             f_ff = 1500 Hz and 150 Hz, tau_d = {:.0} µs, P_r = {} pu, Q_r = {} pu, against the laboratory grid (L_g = {} mH, \
             R_g = {} Ohm, C_g = {} µF). Lines: analytic Y_outer, {:e}–{:e} Hz (solid: positive, dashed: negative frequencies), \
             the encirclement count on an adaptively refined sweep; dots: L_m with Y_c from the {}. \
             Right: zoom around the critical point -1.",
            va_name(va),
            case0.tau_d_s() * 1e6,
            case0.closed.operating_point.p_r_pu,
            case0.closed.operating_point.q_r_pu,
            g.l_g_h * 1e3,
            g.r_g_ohm,
            g.c_g_f * 1e6,
            NYQUIST_F_HZ.0,
            NYQUIST_F_HZ.1,
            LINEARISED_METHOD
        ),
        content: Content::Nyquist(NyquistPlot {
            cases,
            zoom_half_width: 1.5,
        }),
        checks,
        notes: if va == VaDesign::Conventional {
            vec![
                "The paper's text says the instability is predicted for f_ff = 150 Hz; its figure and Fig. exp_scope \
                 show it is for 1500 Hz (a typo)."
                    .into(),
            ]
        } else {
            Vec::new()
        },
    })
}

/// Fig. exp_ap1_nyq: conventional VA, `f_ff` 1500 and 150 Hz.
pub fn exp_ap1_nyq(inputs: &Inputs) -> Result<Figure, FigureError> {
    nyquist_figure(inputs, VaDesign::Conventional, "exp_ap1_nyq")
}

/// Fig. exp_ap2_nyq: IMC VA, `f_ff` 1500 and 150 Hz.
pub fn exp_ap2_nyq(inputs: &Inputs) -> Result<Figure, FigureError> {
    nyquist_figure(inputs, VaDesign::Imc, "exp_ap2_nyq")
}
