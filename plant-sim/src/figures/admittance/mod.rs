//! Admittance figures: Fig. y_ap1, y_ap2 (Table I), Fig. sweep (25 `f_ff`),
//! Fig. exp_ap1_y, exp_ap2_y (Table II at 1 kW) and Fig. exp_yyg (`Y_c` and
//! `Y_g` of the laboratory grid, Table II at 5 kW).

use super::cases::{
    ff_label, first_departure_hz, fmt_hz, max_rel_diff, rel_diff, va_name, without_capacitor,
    DotSource, FigureCase, Inputs, SIMULATION_SHORT,
};
use super::{
    freqs, Bode, BodePanel, Check, Colouring, Content, Curve, Figure, FigureError, Series,
};
use crate::admittance::{LoopSetup, SweepRow};
use gfm_firmware::{Feedforward, VaDesign};
use rayon::prelude::*;

mod lab;
mod sweep;
pub(crate) use lab::EXP_F_HZ;
pub use lab::{exp_ap1_y, exp_ap2_y, exp_yyg};
pub use sweep::sweep;

/// Scenarios of Table I's admittance figures: `(VA, [(scenario, f_ff label)])`.
const TABLE_I_CONVENTIONAL: [&str; 2] = ["sim-conv-ff1500", "sim-conv-ff50"];
const TABLE_I_IMC: [&str; 2] = ["sim-imc-ff1500", "sim-imc-ff50"];

/// The paper's sweep range: 1–2000 Hz (Table I, `f_s/2`).
pub(crate) const SWEEP_F_HZ: (f64, f64) = (1.0, 2000.0);

/// Relative tolerance under which an admittance "matches" another.
const MATCH_TOL: f64 = 0.10;

/// The curves of one Table-I-style admittance panel, kept for the checks.
pub(crate) struct PanelData {
    pub case: FigureCase,
    pub target: Vec<SweepRow>,
    pub inner: Vec<SweepRow>,
    pub outer: Vec<SweepRow>,
    pub inner_0: Option<Vec<SweepRow>>,
    pub sim: Vec<SweepRow>,
    pub sim_source: DotSource,
}

/// `Y_v`, `Y_inner` and `Y_outer` (with the case's delay and, if
/// `with_delay_free`, without delay) on `f`, and the simulation at `f_dots`.
pub(crate) fn panel_data(
    case: FigureCase,
    f: &[f64],
    f_dots: &[f64],
    with_delay_free: bool,
) -> Result<PanelData, FigureError> {
    let d = case.design();
    let tau = case.tau_d_s();
    let (sim, sim_source) = if f_dots.is_empty() {
        (Vec::new(), DotSource::Linearised)
    } else {
        case.simulation(f_dots)?
    };
    let inner_0 = if with_delay_free {
        Some(case.inner(&d, 0.0, f)?)
    } else {
        None
    };
    Ok(PanelData {
        target: case.target(f),
        inner: case.inner(&d, tau, f)?,
        outer: case.outer(&d, tau, f)?,
        inner_0,
        sim,
        sim_source,
        case,
    })
}

fn us(tau_d_s: f64) -> String {
    format!("{:.0} µs", tau_d_s * 1e6)
}

/// The series of a panel, in drawing order (references first, dots last).
fn panel_series(p: &PanelData, outer_0: Option<&[SweepRow]>) -> Vec<Series> {
    let va = Some(p.case.va());
    let ff = Some(p.case.feedforward().f_ff_hz());
    let tau = p.case.tau_d_s();
    let mut s = vec![Series {
        label: "target Y_{v}".into(),
        curve: Curve::Target,
        va: None,
        f_ff_hz: None,
        rows: p.target.clone(),
    }];
    if let Some(i0) = &p.inner_0 {
        s.push(Series {
            label: "inner loops, τ_{d} = 0".into(),
            curve: Curve::Inner { tau_d_s: 0.0 },
            va,
            f_ff_hz: ff,
            rows: i0.clone(),
        });
    }
    if let Some(o0) = outer_0 {
        s.push(Series {
            label: "with outer loops, τ_{d} = 0".into(),
            curve: Curve::Outer { tau_d_s: 0.0 },
            va,
            f_ff_hz: ff,
            rows: o0.to_vec(),
        });
    }
    s.push(Series {
        label: format!("inner loops, τ_{{d}} = {}", us(tau)),
        curve: Curve::Inner { tau_d_s: tau },
        va,
        f_ff_hz: ff,
        rows: p.inner.clone(),
    });
    s.push(Series {
        label: format!("with outer loops, τ_{{d}} = {}", us(tau)),
        curve: Curve::Outer { tau_d_s: tau },
        va,
        f_ff_hz: ff,
        rows: p.outer.clone(),
    });
    s.push(Series {
        label: format!("{}, τ_{{d}} = {}", p.sim_source.legend(), us(tau)),
        curve: Curve::Simulation { tau_d_s: tau },
        va,
        f_ff_hz: ff,
        rows: p.sim.clone(),
    });
    s
}

/// Slug of an `f_ff` for check keys: `1500Hz`, `0`, `inf`.
pub(crate) fn ff_key(ff: Feedforward<f64>) -> String {
    match ff {
        Feedforward::Off => "ff0".into(),
        Feedforward::Unfiltered => "ffinf".into(),
        Feedforward::LowPass { f_ff_hz } => format!("ff{}Hz", fmt_hz(f_ff_hz)),
    }
}

fn pct(x: f64) -> String {
    if x < 1e-6 {
        format!("{x:.1e}")
    } else if x < 0.001 {
        format!("{:.3} %", 100.0 * x)
    } else {
        format!("{:.1} %", 100.0 * x)
    }
}

/// Simulation dots against the analytic `Y_outer` at the dots'
/// frequencies: median and largest relative difference. The claim holds
/// when the median is below 5 %: single dots at a sharp dip of `|Y|` (where
/// a relative difference explodes) or near `f_s/2` (where the continuous
/// blocks and the firmware's Tustin sections part) do not decide it.
fn sim_check(id: &str, p: &PanelData) -> Check {
    let d = p.case.design();
    let tau = p.case.tau_d_s();
    let f_hz: Vec<f64> = p.sim.iter().map(|r| r.f_hz).collect();
    let outer = p.case.outer(&d, tau, &f_hz).unwrap_or_default();
    let mut diffs: Vec<(f64, f64)> = p
        .sim
        .iter()
        .zip(&outer)
        .map(|(s, o)| (rel_diff(&s.y_pu, &o.y_pu), s.f_hz))
        .filter(|(x, _)| x.is_finite())
        .collect();
    let (worst, at) = diffs
        .iter()
        .copied()
        .fold((0.0, f64::NAN), |a, x| if x.0 > a.0 { x } else { a });
    diffs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let median = diffs.get(diffs.len() / 2).map_or(f64::NAN, |x| x.0);
    let ff = p.case.feedforward();
    let quarter = 0.5 * p.case.nyquist_hz();
    let near_nyquist = at > quarter;
    Check::new(
        format!("{id}/{}/simulation-vs-analytic", ff_key(ff)),
        format!(
            "{}, {}: simulation and analytical model (with outer loops) are consistent",
            va_name(p.case.va()),
            ff_label(ff).replace("_{ff}", "_ff")
        ),
        format!(
            "||Y_sim - Y_outer|| / ||Y_outer|| over {} dots, {}–{} Hz ({}): median {}, largest {} at {} Hz{}",
            diffs.len(),
            fmt_hz(f_hz.first().copied().unwrap_or(0.0)),
            fmt_hz(f_hz.last().copied().unwrap_or(0.0)),
            p.sim_source.legend().trim_start_matches("simulation ").trim_matches(['(', ')']),
            pct(median),
            pct(worst),
            fmt_hz(at),
            if near_nyquist {
                " (beyond f_s/4: the analytic blocks are continuous, the firmware's Tustin)"
            } else {
                ""
            }
        ),
        median,
        median < 0.05,
    )
}

/// `||Y_outer - Y_inner|| / ||Y_inner||` at 100 Hz, 200 Hz and 1 kHz.
fn outer_joins_inner_check(id: &str, p: &PanelData) -> Check {
    let d = p.case.design();
    let tau = p.case.tau_d_s();
    let fs = [100.0, 200.0, 1000.0];
    let o = p.case.outer(&d, tau, &fs).unwrap_or_default();
    let i = p.case.inner(&d, tau, &fs).unwrap_or_default();
    let r: Vec<f64> = o
        .iter()
        .zip(&i)
        .map(|(a, b)| rel_diff(&a.y_pu, &b.y_pu))
        .collect();
    let ff = p.case.feedforward();
    Check::new(
        format!("{id}/{}/outer-joins-inner", ff_key(ff)),
        format!(
            "{}: above about 100 Hz the admittances with and without outer loops overlap",
            ff_label(ff).replace("_{ff}", "_ff")
        ),
        format!(
            "||Y_outer - Y_inner|| / ||Y_inner|| = {} at 100 Hz, {} at 200 Hz, {} at 1 kHz (tau_d = {})",
            pct(r[0]),
            pct(r[1]),
            pct(r[2]),
            us(tau)
        ),
        r[1],
        r[1] < 0.05 && r[2] < r[1],
    )
}

/// Table I admittance figure for one VA design.
fn table_i_admittance(
    inputs: &Inputs,
    scenarios: [&str; 2],
) -> Result<(Vec<PanelData>, Bode), FigureError> {
    let size = inputs.size;
    let cases = scenarios
        .iter()
        .map(|n| FigureCase::load(inputs, n, LoopSetup::default()))
        .collect::<Result<Vec<_>, _>>()?;
    let f_max = cases[0].nyquist_hz();
    let f = freqs(1.0, f_max, size.points);
    let f_dots = freqs(2.0, 0.95 * f_max, size.dots);
    let panels: Vec<(PanelData, Vec<SweepRow>)> = cases
        .into_par_iter()
        .map(|c| {
            let outer_0 = c.outer(&c.design(), 0.0, &f)?;
            Ok((panel_data(c, &f, &f_dots, true)?, outer_0))
        })
        .collect::<Result<Vec<_>, FigureError>>()?;
    let mut bode_panels = Vec::new();
    for (k, (p, o0)) in panels.iter().enumerate() {
        bode_panels.push(BodePanel {
            title: format!(
                "({}) {} VA, {}",
                (b'a' + k as u8) as char,
                va_name(p.case.va()),
                ff_label(p.case.feedforward())
            ),
            series: panel_series(p, Some(o0)),
        });
    }
    let data = panels.into_iter().map(|(p, _)| p).collect();
    Ok((
        data,
        Bode {
            panels: bode_panels,
            f_range_hz: (1.0, f_max),
            colouring: Colouring::Design,
        },
    ))
}

fn caption_admittance(va: VaDesign, data: &[PanelData]) -> String {
    let c = &data[0].case;
    format!(
        "Per-unit dq admittance of the Table I converter with the {} VA ({}): \
         analytic Y_inner (eq. y) and Y_outer (with the power loops at P_r = {} pu, Q_r = {} pu on the grid of {}) \
         for tau_d = 0 and {} µs, the target Y_v (eq. yv), and simulation dots ({}). \
         Magnitude |Y_xy| [pu] and phase [deg] against the dq-frame perturbation frequency.",
        va_name(va),
        data.iter()
            .map(|p| ff_label(p.case.feedforward()).replace("_{ff}", "_ff"))
            .collect::<Vec<_>>()
            .join(", "),
        c.closed.operating_point.p_r_pu,
        c.closed.operating_point.q_r_pu,
        c.scenario.name,
        (c.tau_d_s() * 1e6).round(),
        SIMULATION_SHORT
    )
}

/// Fig. y_ap1: Table I, conventional VA, (a) `f_ff = 1500 Hz`, (b) 50 Hz.
pub fn y_ap1(inputs: &Inputs) -> Result<super::Figure, FigureError> {
    let (data, bode) = table_i_admittance(inputs, TABLE_I_CONVENTIONAL)?;
    let mut checks = Vec::new();
    for p in &data {
        let ff = p.case.feedforward();
        checks.push(sim_check("y_ap1", p));
        checks.push(outer_joins_inner_check("y_ap1", p));
        if let Some(i0) = &p.inner_0 {
            let (dev, at) = max_rel_diff(i0, &p.target, 100.0, f64::INFINITY);
            checks.push(Check::new(
                format!("y_ap1/{}/delay-free-deviates", ff_key(ff)),
                format!(
                    "{}: even without delays the conventional VA's admittance deviates significantly from Y_v in the harmonic range",
                    ff_label(ff).replace("_{ff}", "_ff")
                ),
                format!(
                    "max ||Y_inner(tau_d = 0) - Y_v|| / ||Y_v|| over 100–{} Hz = {} (at {} Hz)",
                    fmt_hz(p.case.nyquist_hz()),
                    pct(dev),
                    fmt_hz(at)
                ),
                dev,
                dev > MATCH_TOL,
            ));
        }
    }
    Ok(Figure {
        id: "y_ap1",
        title: "Fig. y_ap1: admittance, conventional VA (Table I)".into(),
        caption: caption_admittance(VaDesign::Conventional, &data),
        content: Content::Bode(bode),
        checks,
        notes: vec![delay_free_note()],
    })
}

fn delay_free_note() -> String {
    "Simulation dots exist for tau_d = 1.5 T_s only: the sampled-data loop cannot have tau_d = 0 \
     (the PWM hold alone is T_s/2); the tau_d = 0 curves are analytic."
        .into()
}

/// Fig. y_ap2: Table I, IMC VA, (a) `f_ff = 1500 Hz`, (b) 50 Hz.
pub fn y_ap2(inputs: &Inputs) -> Result<super::Figure, FigureError> {
    let (data, bode) = table_i_admittance(inputs, TABLE_I_IMC)?;
    let conventional = TABLE_I_CONVENTIONAL
        .iter()
        .map(|n| FigureCase::load(inputs, n, LoopSetup::default()))
        .collect::<Result<Vec<_>, _>>()?;
    let mut checks = Vec::new();
    for (p, conv) in data.iter().zip(&conventional) {
        let ff = p.case.feedforward();
        let ffl = ff_label(ff).replace("_{ff}", "_ff");
        checks.push(sim_check("y_ap2", p));
        if let Some(i0) = &p.inner_0 {
            let (dev, _) = max_rel_diff(i0, &p.target, 0.0, f64::INFINITY);
            checks.push(Check::new(
                format!("y_ap2/{}/delay-free-equals-target", ff_key(ff)),
                format!("{ffl}: without delays the IMC VA's admittance (inner loops) equals the target Y_v"),
                format!(
                    "max ||Y_inner(tau_d = 0) - Y_v|| / ||Y_v|| over 1–{} Hz = {}",
                    fmt_hz(p.case.nyquist_hz()),
                    pct(dev)
                ),
                dev,
                dev < 1e-9,
            ));
        }
        // The range where Y_inner (with delay) stays within 10 % of Y_v.
        let f: Vec<f64> = p.inner.iter().map(|r| r.f_hz).collect();
        let conv_inner = conv.inner(&conv.design(), conv.tau_d_s(), &f)?;
        let f_imc = first_departure_hz(&p.inner, &p.target, MATCH_TOL).unwrap_or(f64::INFINITY);
        let f_conv = first_departure_hz(&conv_inner, &p.target, MATCH_TOL).unwrap_or(f64::INFINITY);
        checks.push(Check::new(
            format!("y_ap2/{}/wider-match-than-conventional", ff_key(ff)),
            format!(
                "{ffl}: even with the delay the IMC VA significantly widens the range where Y equals Y_v (vs Fig. y_ap1)"
            ),
            format!(
                "||Y_inner - Y_v|| / ||Y_v|| first exceeds 10 % at {} Hz (IMC) vs {} Hz (conventional), tau_d = {}",
                fmt_hz(f_imc),
                fmt_hz(f_conv),
                us(p.case.tau_d_s())
            ),
            f_imc / f_conv,
            f_imc > 2.0 * f_conv,
        ));
    }
    if let [a, b] = &data[..] {
        let (dev_inner, _) = max_rel_diff(&a.inner, &b.inner, 0.0, f64::INFINITY);
        let (dev_outer, at) = max_rel_diff(&a.outer, &b.outer, 100.0, f64::INFINITY);
        checks.push(Check::new(
            "y_ap2/independent-of-ff",
            "outside the outer loops the IMC VA's admittance is the same whatever f_ff",
            format!(
                "max ||Y(f_ff = {}) - Y(f_ff = {})|| / ||Y|| = {} for Y_inner (1–{} Hz), {} for Y_outer above 100 Hz (at {} Hz)",
                fmt_hz(a.case.feedforward().f_ff_hz()),
                fmt_hz(b.case.feedforward().f_ff_hz()),
                pct(dev_inner),
                fmt_hz(a.case.nyquist_hz()),
                pct(dev_outer),
                fmt_hz(at)
            ),
            dev_inner,
            dev_inner < 1e-9 && dev_outer < 0.05,
        ));
    }
    Ok(Figure {
        id: "y_ap2",
        title: "Fig. y_ap2: admittance, IMC (proposed) VA (Table I)".into(),
        caption: caption_admittance(VaDesign::Imc, &data),
        content: Content::Bode(bode),
        checks,
        notes: vec![delay_free_note()],
    })
}

/// The paper's `f_ff` sweep of one scenario.
pub(crate) struct FfSweep {
    /// The scenario.
    pub case: FigureCase,
    /// The `f_ff` values \[Hz\].
    pub f_ffs: Vec<f64>,
    /// `Y_outer` per `f_ff`.
    pub rows: Vec<Vec<SweepRow>>,
}

/// `Y_outer` of the Table I converter of `scenario` for every `f_ff` of the
/// paper's sweep (log-spaced 1–2000 Hz).
///
/// 2000 Hz is `f_s/2`, which the firmware refuses; the continuous model
/// takes it, so the design's feedforward is set after validation.
pub(crate) fn ff_sweep(inputs: &Inputs, scenario: &str, f: &[f64]) -> Result<FfSweep, FigureError> {
    let case = FigureCase::load(inputs, scenario, LoopSetup::default())?;
    let f_ffs = freqs(SWEEP_F_HZ.0, SWEEP_F_HZ.1, inputs.size.sweep_values);
    let tau = case.tau_d_s();
    let rows = f_ffs
        .par_iter()
        .map(|&f_ff_hz| {
            let mut d = case.design();
            d.feedforward = Feedforward::LowPass { f_ff_hz };
            case.outer(&d, tau, f)
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(FfSweep { case, f_ffs, rows })
}
