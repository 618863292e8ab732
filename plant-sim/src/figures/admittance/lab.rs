//! The laboratory admittance figures: Fig. exp_ap1_y, exp_ap2_y (Table II
//! at 1 kW) and Fig. exp_yyg (`Y_c` and `Y_g` of the laboratory grid,
//! Table II at 5 kW).

use super::*;

/// Table II (1 kW) admittance for one VA design, `f_ff = 0` and `inf`,
/// no PCC capacitor (Section V-A).
pub(super) fn table_ii_admittance(
    inputs: &Inputs,
    va: VaDesign,
    with_dots: bool,
) -> Result<Vec<PanelData>, FigureError> {
    let scenario = match va {
        VaDesign::Conventional => "lab-conv-ff-step",
        VaDesign::Imc => "lab-imc-ff150",
    };
    let f = freqs(EXP_F_HZ.0, EXP_F_HZ.1, inputs.size.points);
    let f_dots = if with_dots {
        freqs(EXP_DOTS_F_MIN_HZ, EXP_F_HZ.1, inputs.size.dots)
    } else {
        Vec::new()
    };
    [Feedforward::Off, Feedforward::Unfiltered]
        .par_iter()
        .map(|&ff| {
            let setup = LoopSetup {
                feedforward: Some(ff),
                ..without_capacitor()
            };
            let case = FigureCase::with_converter(inputs, scenario, "table-ii-1kw.toml", setup)?;
            panel_data(case, &f, &f_dots, false)
        })
        .collect()
}

/// Frequency axis of the laboratory admittance figures \[Hz\].
pub(crate) const EXP_F_HZ: (f64, f64) = (1.0, 5000.0);
/// Lowest simulation dot of the laboratory figures \[Hz\] (an injection
/// at 50 kHz sampling needs 20 periods per window: about 7 s at 3 Hz).
pub(super) const EXP_DOTS_F_MIN_HZ: f64 = 3.0;

pub(super) fn table_ii_figure(
    inputs: &Inputs,
    va: VaDesign,
    id: &'static str,
) -> Result<(Figure, Vec<PanelData>), FigureError> {
    let data = table_ii_admittance(inputs, va, true)?;
    let mut panels = Vec::new();
    let mut checks = Vec::new();
    for (k, p) in data.iter().enumerate() {
        panels.push(BodePanel {
            title: format!(
                "({}) {} VA, {}",
                (b'a' + k as u8) as char,
                va_name(va),
                ff_label(p.case.feedforward())
            ),
            series: panel_series(p, None),
        });
        checks.push(sim_check(id, p));
    }
    let c = &data[0].case;
    let fig = Figure {
        id,
        title: format!(
            "Fig. {id}: admittance, {} VA (Table II, S_{{base}} = 1 kW)",
            va_name(va)
        ),
        caption: format!(
            "Per-unit dq admittance of the Table II converter at S_base = 1 kW with the {} VA, \
             f_ff = 0 (no feedforward) and f_ff = inf (unfiltered), no PCC capacitor (Section V-A): \
             analytic Y_inner and Y_outer (P_r = {} pu, Q_r = {} pu, laboratory grid L_g = {} mH, R_g = {} Ohm), \
             tau_d = {} µs, the target Y_v, and simulation dots ({}) in place of the measurement.",
            va_name(va),
            c.closed.operating_point.p_r_pu,
            c.closed.operating_point.q_r_pu,
            c.grid().l_g_h * 1e3,
            c.grid().r_g_ohm,
            (c.tau_d_s() * 1e6).round(),
            SIMULATION_SHORT
        ),
        content: Content::Bode(Bode {
            panels,
            f_range_hz: EXP_F_HZ,
            colouring: Colouring::Design,
        }),
        checks,
        notes: vec![
            "The measured admittance of the paper includes the EMI filter, subtracted afterwards (Y = Y_c - Y_emi); \
             the simulated converter has none. The operating point of the measurement is not given in the paper: \
             the scenario's P_r, Q_r are used."
                .into(),
            "With no capacitance at the PCC (C_g disconnected, no EMI filter) the PCC voltage the controller samples \
             carries the converter's held, stair-step voltage through the L_f-L_g divider, sampled at the instant it \
             steps; the continuous analytic model does not describe that, so simulation and model part above about \
             1 kHz (the z-domain linearisation agrees with the injection there to 1e-4: it is the plant, not the \
             measurement). With C_g connected (Fig. exp_yyg) they agree."
                .into(),
        ],
    };
    Ok((fig, data))
}

/// Fig. exp_ap1_y: Table II (1 kW), conventional VA, `f_ff = 0` and `inf`.
pub fn exp_ap1_y(inputs: &Inputs) -> Result<Figure, FigureError> {
    Ok(table_ii_figure(inputs, VaDesign::Conventional, "exp_ap1_y")?.0)
}

/// Fig. exp_ap2_y: Table II (1 kW), IMC VA, `f_ff = 0` and `inf`; checked
/// against the conventional design of Fig. exp_ap1_y.
pub fn exp_ap2_y(inputs: &Inputs) -> Result<Figure, FigureError> {
    let (mut fig, imc) = table_ii_figure(inputs, VaDesign::Imc, "exp_ap2_y")?;
    let conv = table_ii_admittance(inputs, VaDesign::Conventional, false)?;
    for (p, c) in imc.iter().zip(&conv) {
        let ff = p.case.feedforward();
        let f_imc = first_departure_hz(&p.inner, &p.target, MATCH_TOL).unwrap_or(f64::INFINITY);
        let f_conv = first_departure_hz(&c.inner, &c.target, MATCH_TOL).unwrap_or(f64::INFINITY);
        fig.checks.push(Check::new(
            format!("exp_ap2_y/{}/wider-match-than-conventional", ff_key(ff)),
            format!(
                "{}: the proposed VA extends the frequency range where the admittance matches the target",
                ff_label(ff).replace("_{ff}", "_ff")
            ),
            format!(
                "||Y_inner - Y_v|| / ||Y_v|| first exceeds 10 % at {} Hz (IMC) vs {} Hz (conventional)",
                fmt_hz(f_imc),
                fmt_hz(f_conv)
            ),
            f_imc / f_conv,
            f_imc > f_conv,
        ));
    }
    if let ([a, b], [ca, cb]) = (&imc[..], &conv[..]) {
        let f_lo = 20.0;
        let (d_imc, at_imc) = max_rel_diff(&a.outer, &b.outer, f_lo, f64::INFINITY);
        let (d_conv, at_conv) = max_rel_diff(&ca.outer, &cb.outer, f_lo, f64::INFINITY);
        fig.checks.push(Check::new(
            "exp_ap2_y/independent-of-ff",
            "the performance of the proposed VA does not depend on f_ff",
            format!(
                "max ||Y(f_ff = 0) - Y(f_ff = inf)|| / ||Y|| above {} Hz (Y_outer): {} at {} Hz (IMC) vs {} at {} Hz (conventional)",
                fmt_hz(f_lo),
                pct(d_imc),
                fmt_hz(at_imc),
                pct(d_conv),
                fmt_hz(at_conv)
            ),
            d_imc,
            d_imc < 0.05 && d_conv > 4.0 * d_imc,
        ));
    }
    Ok(fig)
}

/// Fig. exp_yyg: `Y_c` of the Table II converter (5 kW), conventional VA,
/// `f_ff = 1500 Hz`, and the laboratory grid's `Y_g` (with `C_g`).
pub fn exp_yyg(inputs: &Inputs) -> Result<Figure, FigureError> {
    let setup = LoopSetup {
        feedforward: Some(Feedforward::LowPass { f_ff_hz: 1500.0 }),
        ..Default::default()
    };
    let case = FigureCase::load(inputs, "lab-conv-ff-step", setup)?;
    let f = freqs(EXP_F_HZ.0, EXP_F_HZ.1, inputs.size.points);
    let f_dots = freqs(EXP_DOTS_F_MIN_HZ, EXP_F_HZ.1, inputs.size.dots);
    let p = panel_data(case, &f, &f_dots, false)?;
    let tau = p.case.tau_d_s();
    let va = Some(p.case.va());
    let ff = Some(p.case.feedforward().f_ff_hz());
    let grid = p.case.scenario.grid;
    let series = vec![
        Series {
            label: "grid Y_{g} (L_{g}, R_{g}, C_{g})".into(),
            curve: Curve::Grid,
            va: None,
            f_ff_hz: None,
            rows: p.case.grid_admittance(&f),
        },
        Series {
            label: format!(
                "converter Y_{{c}}, analytic with outer loops, τ_{{d}} = {}",
                us(tau)
            ),
            curve: Curve::Outer { tau_d_s: tau },
            va,
            f_ff_hz: ff,
            rows: p.outer.clone(),
        },
        Series {
            label: format!(
                "converter Y_{{c}}, {}, τ_{{d}} = {}",
                p.sim_source.legend(),
                us(tau)
            ),
            curve: Curve::Simulation { tau_d_s: tau },
            va,
            f_ff_hz: ff,
            rows: p.sim.clone(),
        },
    ];
    let mut checks = vec![sim_check("exp_yyg", &p)];
    if let Some(c) = checks.first_mut() {
        c.claim = "the converter admittance Y_c (conventional, f_ff = 1500 Hz) from the model matches the measured (here: simulated) one"
            .into();
    }
    let f_gres = crate::figures::cases::anti_resonance_hz(&grid);
    Ok(Figure {
        id: "exp_yyg",
        title: "Fig. exp_yyg: converter Y_{c} and grid Y_{g} (Table II, S_{base} = 5 kW)".into(),
        caption: format!(
            "Per-unit (5 kW base) dq admittances of the laboratory set-up: the converter's Y_c with the conventional VA, \
             f_ff = 1500 Hz, tau_d = {} µs (analytic Y_outer at P_r = {} pu, Q_r = {} pu, and simulation dots), and the \
             grid's Y_g seen from the PCC (L_g = {} mH, R_g = {} Ohm, C_g = {} µF{}).",
            (tau * 1e6).round(),
            p.case.closed.operating_point.p_r_pu,
            p.case.closed.operating_point.q_r_pu,
            grid.l_g_h * 1e3,
            grid.r_g_ohm,
            grid.c_g_f * 1e6,
            f_gres.map_or(String::new(), |(f, _)| format!(", anti-resonance {} Hz", fmt_hz(f)))
        ),
        content: Content::Bode(Bode {
            panels: vec![BodePanel {
                title: "conventional VA, f_{ff} = 1500 Hz, laboratory grid".into(),
                series,
            }],
            f_range_hz: EXP_F_HZ,
            colouring: Colouring::Design,
        }),
        checks,
        notes: vec![
            "Y_g is the model of the grid emulated by converter (3); the paper's Y_g is measured.".into(),
        ],
    })
}
