//! Passivity figures: Fig. sweep_2 (`lambda_min` of Fig. sweep) and Fig.
//! lamda_ap12 (`lambda_min` over 100–1000 Hz at `f_ff` 1500 and 50 Hz, the
//! grid anti-resonance marked).

use super::admittance::{ff_key, ff_sweep, FfSweep, SWEEP_F_HZ};
use super::cases::{
    anti_resonance_hz, ff_label, fmt_hz, min_lambda, va_name, DotSource, FigureCase, Inputs,
    SIMULATION_SHORT,
};
use super::{
    freqs, Check, Colouring, Content, Curve, Figure, FigureError, LambdaPanel, LambdaPlot,
    LambdaSeries,
};
use crate::admittance::{LoopSetup, SweepRow};
use gfm_firmware::VaDesign;
use rayon::prelude::*;

fn points(rows: &[SweepRow]) -> Vec<(f64, f64)> {
    rows.iter().map(|r| (r.f_hz, r.lambda_min_pu)).collect()
}

fn lam(x: f64) -> String {
    format!("{x:+.3} pu")
}

/// The sub-synchronous range of the sweeps' `lambda_min` dip \[Hz\].
const SUB_SYNCHRONOUS_HZ: (f64, f64) = (1.0, 50.0);
/// Where the conventional design turns active for fast feedforward \[Hz\].
const HARMONIC_DIP_HZ: (f64, f64) = (100.0, 200.0);
/// Fig. lamda_ap12's range \[Hz\].
const HIGH_HZ: (f64, f64) = (100.0, 1000.0);

/// Fig. sweep_2: `lambda_min` of the admittances of Fig. sweep,
/// (a) conventional, (b) IMC.
pub fn sweep_2(inputs: &Inputs) -> Result<Figure, FigureError> {
    let f = freqs(SWEEP_F_HZ.0, SWEEP_F_HZ.1, inputs.size.points);
    let runs = ["sim-conv-ff1500", "sim-imc-ff1500"]
        .par_iter()
        .map(|s| ff_sweep(inputs, s, &f))
        .collect::<Result<Vec<_>, _>>()?;
    let mut panels = Vec::new();
    let mut checks = Vec::new();
    let mut worst_sub = Vec::new();
    for (k, FfSweep { case, f_ffs, rows }) in runs.iter().enumerate() {
        let va = case.va();
        let series = f_ffs
            .iter()
            .zip(rows)
            .map(|(f_ff, r)| LambdaSeries {
                label: format!("f_{{ff}} = {} Hz", fmt_hz(*f_ff)),
                curve: Curve::Outer {
                    tau_d_s: case.tau_d_s(),
                },
                va: Some(va),
                f_ff_hz: Some(*f_ff),
                points: points(r),
            })
            .collect();
        panels.push(LambdaPanel {
            title: format!(
                "({}) {} VA, with outer loops, τ_{{d}} = {:.0} µs",
                (b'a' + k as u8) as char,
                va_name(va),
                case.tau_d_s() * 1e6
            ),
            series,
            markers: Vec::new(),
        });
        let sub: Vec<f64> = rows
            .iter()
            .map(|r| min_lambda(r, SUB_SYNCHRONOUS_HZ.0, SUB_SYNCHRONOUS_HZ.1).0)
            .collect();
        let worst = sub.iter().copied().fold(f64::INFINITY, f64::min);
        worst_sub.push(worst);
        match va {
            VaDesign::Conventional => {
                let active: Vec<f64> = f_ffs
                    .iter()
                    .zip(rows)
                    .filter(|(_, r)| min_lambda(r, HARMONIC_DIP_HZ.0, HARMONIC_DIP_HZ.1).0 < 0.0)
                    .map(|(f, _)| *f)
                    .collect();
                let lowest_active = active.first().copied().unwrap_or(f64::INFINITY);
                let all_above =
                    f_ffs.iter().filter(|f| **f >= lowest_active).count() == active.len();
                let (l_top, at_top) =
                    min_lambda(&rows[rows.len() - 1], HARMONIC_DIP_HZ.0, HARMONIC_DIP_HZ.1);
                checks.push(Check::new(
                    "sweep_2/conventional/active-100-200Hz-for-high-ff",
                    "(a) conventional: for higher f_ff, lambda_min becomes negative around 100–200 Hz (in dq)",
                    format!(
                        "lambda_min < 0 somewhere in 100–200 Hz for {} of {} f_ff values, exactly those >= {} Hz; \
                         f_ff = {} Hz: min {} at {} Hz",
                        active.len(),
                        f_ffs.len(),
                        fmt_hz(lowest_active),
                        fmt_hz(f_ffs[f_ffs.len() - 1]),
                        lam(l_top),
                        fmt_hz(at_top)
                    ),
                    l_top,
                    l_top < 0.0 && all_above && !active.is_empty(),
                ));
                let (lo, hi) = (sub[0], sub[sub.len() - 1]);
                checks.push(Check::new(
                    "sweep_2/conventional/sub-synchronous-dip-worse-for-low-ff",
                    "(a) conventional: the negative sub-synchronous dip of lambda_min gets worse when f_ff is low",
                    format!(
                        "min lambda_min over 1–50 Hz = {} for f_ff = {} Hz vs {} for f_ff = {} Hz",
                        lam(lo),
                        fmt_hz(f_ffs[0]),
                        lam(hi),
                        fmt_hz(f_ffs[f_ffs.len() - 1])
                    ),
                    lo - hi,
                    lo < hi,
                ));
            }
            VaDesign::Imc => {
                let (worst_high, at_f, at_ff) = f_ffs
                    .iter()
                    .zip(rows)
                    .map(|(ff, r)| {
                        let (l, f) = min_lambda(r, HIGH_HZ.0, HIGH_HZ.1);
                        (l, f, *ff)
                    })
                    .fold((f64::INFINITY, f64::NAN, f64::NAN), |a, x| {
                        if x.0 < a.0 {
                            x
                        } else {
                            a
                        }
                    });
                checks.push(Check::new(
                    "sweep_2/imc/high-frequency-active-region-removed",
                    "(b) IMC: the high-frequency active region is removed",
                    format!(
                        "min lambda_min over 100–1000 Hz across all {} f_ff = {} (f_ff = {} Hz, at {} Hz)",
                        f_ffs.len(),
                        lam(worst_high),
                        fmt_hz(at_ff),
                        fmt_hz(at_f)
                    ),
                    worst_high,
                    worst_high > 0.0,
                ));
            }
        }
    }
    if let [conv, imc] = worst_sub[..] {
        checks.push(Check::new(
            "sweep_2/imc/sub-synchronous-dip-reduced",
            "(b) IMC: the low-frequency negative dip of lambda_min is reduced (vs (a))",
            format!(
                "worst lambda_min over 1–50 Hz across all f_ff: {} (IMC) vs {} (conventional)",
                lam(imc),
                lam(conv)
            ),
            imc - conv,
            imc > conv,
        ));
    }
    let c = &runs[0].case;
    Ok(Figure {
        id: "sweep_2",
        title: "Fig. sweep_2: passivity index of the admittances of Fig. sweep".into(),
        caption: format!(
            "lambda_min (eq. lamda) of the analytic Y_outer of Fig. sweep: Table I, tau_d = {:.0} µs, {} values of f_ff \
             log-spaced over 1–2000 Hz; (a) conventional, (b) IMC VA. Colour: f_ff. lambda_min < 0: the converter is \
             active (not passive) there.",
            c.tau_d_s() * 1e6,
            runs[0].f_ffs.len()
        ),
        content: Content::Lambda(LambdaPlot {
            panels,
            f_range_hz: SWEEP_F_HZ,
            colouring: Colouring::FeedforwardMap {
                f_min_hz: SWEEP_F_HZ.0,
                f_max_hz: SWEEP_F_HZ.1,
            },
        }),
        checks,
        notes: Vec::new(),
    })
}

/// Fig. lamda_ap12: `lambda_min` over 100–1000 Hz, `f_ff` 1500 and 50 Hz,
/// analytic and simulation, (a) conventional, (b) IMC; the grid's
/// anti-resonance `f_gres -+ f_1` marked.
pub fn lamda_ap12(inputs: &Inputs) -> Result<Figure, FigureError> {
    let groups = [
        (VaDesign::Conventional, ["sim-conv-ff1500", "sim-conv-ff50"]),
        (VaDesign::Imc, ["sim-imc-ff1500", "sim-imc-ff50"]),
    ];
    let f = freqs(HIGH_HZ.0, HIGH_HZ.1, inputs.size.points);
    let names: Vec<(usize, &str)> = groups
        .iter()
        .enumerate()
        .flat_map(|(g, (_, n))| n.iter().map(move |x| (g, *x)))
        .collect();
    struct One {
        group: usize,
        case: FigureCase,
        inner: Vec<SweepRow>,
        outer: Vec<SweepRow>,
        sim: Vec<SweepRow>,
        source: DotSource,
        at_markers: [(f64, f64, f64); 2],
        markers: [f64; 2],
    }
    let ones = names
        .par_iter()
        .map(|&(group, name)| {
            let case = FigureCase::load(inputs, name, LoopSetup::default())?;
            let (_, markers) =
                anti_resonance_hz(&case.scenario.grid).ok_or_else(|| FigureError::NoCapacitor {
                    case: name.to_string(),
                })?;
            let d = case.design();
            let tau = case.tau_d_s();
            let f_dots = freqs(HIGH_HZ.0, HIGH_HZ.1, inputs.size.dots);
            let (sim, source) = case.simulation(&f_dots)?;
            let inner = case.inner(&d, tau, &f)?;
            let outer = case.outer(&d, tau, &f)?;
            let mi = case.inner(&d, tau, &markers)?;
            let mo = case.outer(&d, tau, &markers)?;
            let (ms, _) = case.simulation(&markers)?;
            let at = |k: usize| {
                (
                    mi[k].lambda_min_pu,
                    mo[k].lambda_min_pu,
                    ms[k].lambda_min_pu,
                )
            };
            Ok(One {
                group,
                at_markers: [at(0), at(1)],
                markers,
                case,
                inner,
                outer,
                sim,
                source,
            })
        })
        .collect::<Result<Vec<_>, FigureError>>()?;
    let mut panels = Vec::new();
    let mut checks = Vec::new();
    for (g, (va, _)) in groups.iter().enumerate() {
        let mut series = Vec::new();
        let mut markers = Vec::new();
        for o in ones.iter().filter(|o| o.group == g) {
            let ff = o.case.feedforward();
            let tau = o.case.tau_d_s();
            let ffv = Some(ff.f_ff_hz());
            series.push(LambdaSeries {
                label: format!("{}, with outer loops", ff_label(ff)),
                curve: Curve::Outer { tau_d_s: tau },
                va: Some(*va),
                f_ff_hz: ffv,
                points: points(&o.outer),
            });
            series.push(LambdaSeries {
                label: format!("{}, inner loops", ff_label(ff)),
                curve: Curve::Inner { tau_d_s: tau },
                va: Some(*va),
                f_ff_hz: ffv,
                points: points(&o.inner),
            });
            series.push(LambdaSeries {
                label: format!("{}, {}", ff_label(ff), o.source.legend()),
                curve: Curve::Simulation { tau_d_s: tau },
                va: Some(*va),
                f_ff_hz: ffv,
                points: points(&o.sim),
            });
            if markers.is_empty() {
                let f1 = o.case.grid().f_hz;
                markers = vec![
                    (o.markers[0], format!("f_{{gres}} − {} Hz", fmt_hz(f1))),
                    (o.markers[1], format!("f_{{gres}} + {} Hz", fmt_hz(f1))),
                ];
            }
            let expect_negative = *va == VaDesign::Conventional && ff.f_ff_hz() > 1000.0;
            for (k, &fm) in o.markers.iter().enumerate() {
                let (li, lo, ls) = o.at_markers[k];
                let sign = if expect_negative { "< 0" } else { "> 0" };
                let holds = if expect_negative {
                    li < 0.0 && lo < 0.0 && ls < 0.0
                } else {
                    li > 0.0 && lo > 0.0 && ls > 0.0
                };
                checks.push(Check::new(
                    format!(
                        "lamda_ap12/{}/{}/{}Hz",
                        if *va == VaDesign::Conventional {
                            "conventional"
                        } else {
                            "imc"
                        },
                        ff_key(ff),
                        fmt_hz(fm)
                    ),
                    format!(
                        "{} VA, {}: lambda_min {sign} at f_gres {} f_1",
                        va_name(*va),
                        ff_label(ff).replace("_{ff}", "_ff"),
                        if k == 0 { "-" } else { "+" }
                    ),
                    format!(
                        "lambda_min({} Hz) = {} (inner loops); {} with outer loops; {} {}",
                        fmt_hz(fm),
                        lam(li),
                        lam(lo),
                        lam(ls),
                        o.source.legend()
                    ),
                    li,
                    holds,
                ));
            }
            if *va == VaDesign::Imc {
                let (l, at) = min_lambda(&o.inner, HIGH_HZ.0, HIGH_HZ.1);
                let (lo_, at_o) = min_lambda(&o.outer, HIGH_HZ.0, HIGH_HZ.1);
                checks.push(Check::new(
                    format!("lamda_ap12/imc/{}/passive-100-1000Hz", ff_key(ff)),
                    format!(
                        "IMC VA, {}: lambda_min does not become negative over 100–1000 Hz",
                        ff_label(ff).replace("_{ff}", "_ff")
                    ),
                    format!(
                        "min lambda_min over 100–1000 Hz = {} at {} Hz (inner loops); {} at {} Hz with outer loops",
                        lam(l),
                        fmt_hz(at),
                        lam(lo_),
                        fmt_hz(at_o)
                    ),
                    l,
                    l > 0.0 && lo_ > 0.0,
                ));
            }
        }
        panels.push(LambdaPanel {
            title: format!("({}) {} VA", (b'a' + g as u8) as char, va_name(*va)),
            series,
            markers,
        });
    }
    let c = &ones[0].case;
    let (f_gres, _) = anti_resonance_hz(&c.scenario.grid).unwrap_or((f64::NAN, [f64::NAN; 2]));
    Ok(Figure {
        id: "lamda_ap12",
        title: "Fig. lamda_ap12: high-frequency passivity, conventional vs IMC VA (Table I)".into(),
        caption: format!(
            "lambda_min (eq. lamda) over 100–1000 Hz of the Table I converter, tau_d = {:.0} µs, f_ff = 1500 Hz and 50 Hz: \
             analytic with outer loops (solid) and inner loops only (dashed), and simulation dots ({}); \
             (a) conventional, (b) IMC VA. Dash-dotted: the grid's anti-resonance f_gres = {} Hz (L_g, C_g of {}) \
             seen in the dq frame at f_gres -+ f_1.",
            c.tau_d_s() * 1e6,
            SIMULATION_SHORT,
            fmt_hz(f_gres),
            c.scenario.name
        ),
        content: Content::Lambda(LambdaPlot {
            panels,
            f_range_hz: HIGH_HZ,
            colouring: Colouring::Design,
        }),
        checks,
        notes: Vec::new(),
    })
}
