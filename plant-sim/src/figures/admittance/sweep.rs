//! Fig. sweep: `Y_outer` of Table I for the paper's 25 `f_ff`.

use super::*;

/// `max_k ||Y_k - Y_mid|| / ||Y_mid||` over the sweep at each frequency,
/// `Y_mid` the middle `f_ff`.
pub(super) fn spread(rows: &[Vec<SweepRow>]) -> Vec<(f64, f64)> {
    let mid = &rows[rows.len() / 2];
    (0..mid.len())
        .map(|k| {
            let s = rows
                .iter()
                .map(|r| rel_diff(&r[k].y_pu, &mid[k].y_pu))
                .filter(|x| x.is_finite())
                .fold(0.0, f64::max);
            (mid[k].f_hz, s)
        })
        .collect()
}

/// The highest frequency at which the spread exceeds `tol`.
pub(super) fn last_above(spread: &[(f64, f64)], tol: f64) -> f64 {
    spread
        .iter()
        .rev()
        .find(|(_, s)| *s > tol)
        .map_or(0.0, |(f, _)| *f)
}

/// Fig. sweep: `Y_outer` (Table I, `tau_d = 375 us`) for 25 `f_ff`,
/// (a) conventional, (b) IMC.
pub fn sweep(inputs: &Inputs) -> Result<Figure, FigureError> {
    let f = freqs(SWEEP_F_HZ.0, SWEEP_F_HZ.1, inputs.size.points);
    let runs = [TABLE_I_CONVENTIONAL[0], TABLE_I_IMC[0]]
        .par_iter()
        .map(|s| ff_sweep(inputs, s, &f))
        .collect::<Result<Vec<_>, _>>()?;
    let mut panels = Vec::new();
    let mut checks = Vec::new();
    let mut last = Vec::new();
    for (k, FfSweep { case, f_ffs, rows }) in runs.iter().enumerate() {
        let va = case.va();
        let mut series = vec![Series {
            label: "target Y_{v}".into(),
            curve: Curve::Target,
            va: None,
            f_ff_hz: None,
            rows: case.target(&f),
        }];
        for (f_ff, r) in f_ffs.iter().zip(rows) {
            series.push(Series {
                label: format!("f_{{ff}} = {} Hz", fmt_hz(*f_ff)),
                curve: Curve::Outer {
                    tau_d_s: case.tau_d_s(),
                },
                va: Some(va),
                f_ff_hz: Some(*f_ff),
                rows: r.clone(),
            });
        }
        panels.push(BodePanel {
            title: format!(
                "({}) {} VA, with outer loops, τ_{{d}} = {}, {} values of f_{{ff}}",
                (b'a' + k as u8) as char,
                va_name(va),
                us(case.tau_d_s()),
                f_ffs.len()
            ),
            series,
        });
        let sp = spread(rows);
        last.push((va, last_above(&sp, 0.05), sp));
        if va == VaDesign::Conventional {
            let target = case.target(&f);
            let least = rows
                .iter()
                .map(|r| max_rel_diff(r, &target, 100.0, f64::INFINITY).0)
                .fold(f64::INFINITY, f64::min);
            checks.push(Check::new(
                "sweep/conventional/every-ff-deviates",
                "(a) conventional: for all considered f_ff the admittance deviates substantially from the target in the harmonic range",
                format!(
                    "for every one of the {} f_ff values, max ||Y_outer - Y_v|| / ||Y_v|| over 100–2000 Hz >= {}",
                    f_ffs.len(),
                    pct(least)
                ),
                least,
                least > MATCH_TOL,
            ));
        }
    }
    if let [(_, f_conv, sp_conv), (_, f_imc, _)] = &last[..] {
        let at = |f0: f64| {
            sp_conv
                .iter()
                .min_by(|a, b| (a.0 - f0).abs().total_cmp(&(b.0 - f0).abs()))
                .map_or(f64::NAN, |x| x.1)
        };
        checks.push(Check::new(
            "sweep/conventional/ff-impact",
            "(a) conventional: the value of f_ff significantly impacts the admittance",
            format!(
                "the f_ff curves differ from the middle one (f_ff = {} Hz) by up to {} at 200 Hz and {} at 1 kHz; by more than 5 % up to {} Hz",
                fmt_hz(runs[0].f_ffs[runs[0].f_ffs.len() / 2]),
                pct(at(200.0)),
                pct(at(1000.0)),
                fmt_hz(*f_conv)
            ),
            *f_conv,
            *f_conv >= 1000.0,
        ));
        checks.push(Check::new(
            "sweep/imc/ff-impact-reduced",
            "(b) IMC: the frequency range where f_ff affects the admittance is significantly reduced",
            format!(
                "the f_ff curves differ by more than 5 % only up to {} Hz (IMC) vs {} Hz (conventional)",
                fmt_hz(*f_imc),
                fmt_hz(*f_conv)
            ),
            *f_imc,
            *f_imc < 0.25 * *f_conv,
        ));
    }
    let c = &runs[0].case;
    Ok(Figure {
        id: "sweep",
        title: format!(
            "Fig. sweep: admittance with outer loops for {} values of f_{{ff}} (Table I)",
            runs[0].f_ffs.len()
        ),
        caption: format!(
            "Analytic Y_outer (eq. y_outer as derived in docs/admittance-model.md) of the Table I converter, tau_d = {} µs, \
             P_r = {} pu, Q_r = {} pu on the grid of {}, for {} values of f_ff log-spaced over 1–2000 Hz: \
             (a) conventional, (b) IMC VA. Colour: f_ff.",
            (c.tau_d_s() * 1e6).round(),
            c.closed.operating_point.p_r_pu,
            c.closed.operating_point.q_r_pu,
            c.scenario.name,
            runs[0].f_ffs.len()
        ),
        content: Content::Bode(Bode {
            panels,
            f_range_hz: SWEEP_F_HZ,
            colouring: Colouring::FeedforwardMap {
                f_min_hz: 1.0,
                f_max_hz: 2000.0,
            },
        }),
        checks,
        notes: vec![
            "f_ff = 2000 Hz is f_s/2, which the firmware refuses (ParamError): the analytic model takes it."
                .into(),
        ],
    })
}
