//! Time-domain figures: Fig. destab_ap1 (conventional VA, `f_ff` stepped
//! 50 -> 1500 Hz), Fig. stab_ap2 (IMC at 50 and 1500 Hz), both Table I on
//! the SCR-18 grid with its 160 Hz anti-resonance, and Fig. exp_scope
//! (Table II at 5 kW on the laboratory grid, phase quantities).
//!
//! Each run is the scenario file as written, the controller in `f32` as on
//! the MCU, analysed by `engine::summary` (from the signal alone).

use super::cases::{anti_resonance_hz, fmt_hz, load_scenario, FigureCase, Inputs};
use super::{Check, Content, DqRun, Figure, FigureError, ScopeRun};
use crate::admittance::LoopSetup;
use crate::engine::summary::{summarise, Segment, Summary};
use crate::engine::trace::Trace;
use crate::engine::Engine;
use crate::render::{full_figure, zoom_figure};
use crate::scenario::{Action, Scenario};
use gfm_firmware::Feedforward;
use rayon::prelude::*;

/// Sample rate kept for the scope figure and its CSV \[Hz\].
const SCOPE_RATE_HZ: f64 = 10_000.0;

/// Runs `scenario` (controller in `f32`) keeping every `decimate`-th sample.
pub(crate) fn simulate(
    scenario: &Scenario,
    decimate: u64,
) -> Result<(Trace, Summary), FigureError> {
    let err = |source: crate::engine::EngineError| FigureError::Engine {
        case: scenario.name.clone(),
        source,
    };
    let mut engine = Engine::<f32>::new(scenario).map_err(err)?;
    let mut trace = Trace::new(scenario.ts_s(), decimate, engine.ticks_total());
    engine.run(|e| trace.record(e)).map_err(err)?;
    let summary = summarise(scenario, &trace, "f32");
    Ok((trace, summary))
}

/// The grid of a scenario in words: `L_g = 282 mH, R_g = 4.44 Ohm, C_g =
/// 3.5 µF, f_gres = 160 Hz`.
fn grid_text(s: &Scenario) -> String {
    let g = &s.grid;
    let mut t = format!(
        "L_g = {} mH, R_g = {} Ohm, C_g = {} µF",
        fmt_hz(g.l_g_h * 1e3),
        fmt_hz(g.r_g_ohm),
        fmt_hz(g.c_g_f * 1e6)
    );
    if let Some((f, _)) = anti_resonance_hz(g) {
        t.push_str(&format!(", f_gres = {} Hz", fmt_hz(f)));
    }
    t
}

/// The segment starting at the event that sets `f_ff` (the `n`-th such).
fn segment_after_ff_event<'a>(
    scenario: &Scenario,
    summary: &'a Summary,
    n: usize,
) -> Option<(&'a Segment, f64)> {
    let ev = scenario
        .events
        .iter()
        .filter(|e| {
            e.actions
                .iter()
                .any(|a| matches!(a, Action::Feedforward(_)))
        })
        .nth(n)?;
    let ff = ev.actions.iter().find_map(|a| match a {
        Action::Feedforward(f) => Some(f.f_ff_hz()),
        _ => None,
    })?;
    summary
        .segments
        .iter()
        .find(|s| (s.t_start_s - ev.t_s).abs() < 1.5 * scenario.ts_s())
        .map(|s| (s, ff))
}

fn segment_text(s: &Segment) -> String {
    let verdict = match s.stable {
        Some(true) => "stable",
        Some(false) if s.saturated => "limit cycle",
        Some(false) => "unstable",
        None => "not analysed",
    };
    if s.detected {
        format!(
            "{}–{} s: {verdict}, {} Hz in dq, growth {:+.2} 1/s",
            fmt_hz(s.t_start_s),
            fmt_hz(s.t_end_s),
            fmt_hz(s.dominant_hz.unwrap_or(f64::NAN)),
            s.growth_per_s.unwrap_or(f64::NAN)
        )
    } else {
        format!(
            "{}–{} s: {verdict}, no oscillation above the {} pu floor",
            fmt_hz(s.t_start_s),
            fmt_hz(s.t_end_s),
            "1e-3"
        )
    }
}

/// Fig. destab_ap1: `sim-conv-ff-step`, (a) the run, (b) zoom on the
/// instability.
pub fn destab_ap1(inputs: &Inputs) -> Result<Figure, FigureError> {
    let scenario = load_scenario(inputs, "sim-conv-ff-step")?;
    let (trace, summary) = simulate(&scenario, 20)?;
    let mut views = vec![full_figure(&scenario, &trace)];
    let ff0 = scenario.converter.feedforward.f_ff_hz();
    views[0].title = match segment_after_ff_event(&scenario, &summary, 0) {
        Some((s, ff)) => format!(
            "(a) conventional VA, f_ff stepped from {} Hz to {} Hz at {} s",
            fmt_hz(ff0),
            fmt_hz(ff),
            fmt_hz(s.t_start_s)
        ),
        None => format!("(a) conventional VA, f_ff = {} Hz", fmt_hz(ff0)),
    };
    if let Some(mut z) = zoom_figure(&scenario, &summary) {
        z.title = format!(
            "(b) zoom: {}",
            z.title.split(": zoom, ").nth(1).unwrap_or("")
        );
        views.push(z);
    }
    let (_, markers) = anti_resonance_hz(&scenario.grid).unwrap_or((f64::NAN, [f64::NAN; 2]));
    // The eigenvalue verdict of the loop after the step.
    let after = FigureCase::load(
        inputs,
        "sim-conv-ff-step",
        LoopSetup {
            feedforward: scenario
                .events
                .iter()
                .flat_map(|e| e.actions.iter())
                .find_map(|a| match a {
                    Action::Feedforward(f) => Some(*f),
                    _ => None,
                }),
            ..Default::default()
        },
    )?;
    let eigen = after.eigen()?;
    let mut checks = Vec::new();
    let step = segment_after_ff_event(&scenario, &summary, 0);
    if let Some((s, ff)) = step {
        let pre = summary
            .segments
            .iter()
            .filter(|x| x.t_end_s <= s.t_start_s + 0.5 * scenario.ts_s())
            .collect::<Vec<_>>();
        let pre_stable = pre.iter().all(|x| x.stable == Some(true));
        checks.push(Check::new(
            "destab_ap1/before-step-stable",
            format!(
                "before the step (f_ff = {} Hz) the response is stable",
                fmt_hz(ff0)
            ),
            pre.iter()
                .map(|x| segment_text(x))
                .collect::<Vec<_>>()
                .join("; "),
            pre.last().and_then(|b| b.growth_per_s).unwrap_or(f64::NAN),
            pre_stable && !pre.is_empty(),
        ));
        let f = s.dominant_hz.unwrap_or(f64::NAN);
        let near = markers.iter().any(|m| (f - m).abs() < 0.15 * m);
        checks.push(Check::new(
            "destab_ap1/after-step-unstable",
            format!(
                "after the step to f_ff = {} Hz an instability arises, oscillating near f_gres - f_1 = {} Hz in dq",
                fmt_hz(ff),
                fmt_hz(markers[0])
            ),
            format!(
                "{}; linearised loop: max |z| = {:.5}, {} Hz, growth {:+.2} 1/s",
                segment_text(s),
                eigen.dominant.abs_z,
                fmt_hz(eigen.dominant.f_hz),
                eigen.dominant.growth_per_s
            ),
            s.growth_per_s.unwrap_or(f64::NAN),
            s.stable == Some(false) && near && !eigen.stable,
        ));
    }
    Ok(Figure {
        id: "destab_ap1",
        title: "Fig. destab_ap1: instability with the conventional VA".into(),
        caption: format!(
            "dq currents and PCC voltages [pu] of the Table I converter with the conventional VA, scenario {} ({}; \
             {}): (a) the run, f_ff stepped as in its events (each change paired with a small grid phase-jump probe); \
             (b) zoom on the growing oscillation. Controller in f32 as on the MCU; averaged plant, exact between \
             control periods.",
            scenario.name,
            grid_text(&scenario),
            scenario.events.iter().map(|e| format!("{} s: {}", fmt_hz(e.t_s), e.label)).collect::<Vec<_>>().join("; ")
        ),
        content: Content::Dq(vec![DqRun {
            scenario: scenario.name.clone(),
            trace,
            summary,
            views,
        }]),
        checks,
        notes: vec![
            "The step is bumpless in the firmware, so the scenario adds a 1 deg grid phase jump at the step (and one \
             earlier) to excite the loop; the paper does not say how its simulation was excited."
                .into(),
        ],
    })
}

/// Fig. stab_ap2: IMC VA, (a) `f_ff = 50 Hz`, (b) 1500 Hz, SCR-18 grid.
pub fn stab_ap2(inputs: &Inputs) -> Result<Figure, FigureError> {
    let names = ["sim-imc-ff50", "sim-imc-ff1500"];
    let runs = names
        .par_iter()
        .enumerate()
        .map(|(k, n)| {
            let scenario = load_scenario(inputs, n)?;
            let (trace, summary) = simulate(&scenario, 20)?;
            let eigen = FigureCase::load(inputs, n, LoopSetup::default())?.eigen()?;
            let mut view = full_figure(&scenario, &trace);
            let ff = scenario.converter.feedforward;
            view.title = format!(
                "({}) IMC VA, f_ff = {}",
                (b'a' + k as u8) as char,
                match ff {
                    Feedforward::LowPass { f_ff_hz } => format!("{} Hz", fmt_hz(f_ff_hz)),
                    Feedforward::Off => "0".into(),
                    Feedforward::Unfiltered => "inf".into(),
                }
            );
            Ok((scenario, trace, summary, view, eigen))
        })
        .collect::<Result<Vec<_>, FigureError>>()?;
    let mut checks = Vec::new();
    let mut dq = Vec::new();
    for (scenario, trace, summary, view, eigen) in runs {
        let ff = scenario.converter.feedforward.f_ff_hz();
        let last_growth = summary
            .segments
            .last()
            .and_then(|s| s.growth_per_s)
            .unwrap_or(f64::NAN);
        checks.push(Check::new(
            format!("stab_ap2/ff{}Hz/stable", fmt_hz(ff)),
            format!(
                "IMC VA, f_ff = {} Hz: stable operation is retained",
                fmt_hz(ff)
            ),
            format!(
                "{}; linearised loop: max |z| = {:.5}",
                summary
                    .segments
                    .iter()
                    .map(segment_text)
                    .collect::<Vec<_>>()
                    .join("; "),
                eigen.dominant.abs_z
            ),
            last_growth,
            summary.all_stable() && eigen.stable,
        ));
        dq.push(DqRun {
            scenario: scenario.name.clone(),
            trace,
            summary,
            views: vec![view],
        });
    }
    Ok(Figure {
        id: "stab_ap2",
        title: "Fig. stab_ap2: stable operation with the IMC VA".into(),
        caption: format!(
            "dq currents and PCC voltages [pu] of the Table I converter with the IMC VA, two runs (the IMC coefficients \
             depend on f_ff): {}; grid phase-jump probes as in the scenario files. Controller in f32.",
            dq.iter()
                .zip(["(a)", "(b)"])
                .map(|(r, k)| format!("{k} {}", r.scenario))
                .collect::<Vec<_>>()
                .join(", ")
        ) + &format!(" Grid: {}.", grid_text(&load_scenario(inputs, names[0])?)),
        content: Content::Dq(dq),
        checks,
        notes: Vec::new(),
    })
}

/// Fig. exp_scope: laboratory set-up (Table II, 5 kW, lab grid): (a)
/// conventional VA, `f_ff` 150 -> 1500 -> 150 Hz; IMC at (b) 1500 Hz and
/// (c) 150 Hz. PCC phase currents and voltages.
pub fn exp_scope(inputs: &Inputs) -> Result<Figure, FigureError> {
    let names = [
        (
            "lab-conv-ff-step",
            "conventional VA, f_{ff}: 150 → 1500 → 150 Hz",
        ),
        ("lab-imc-ff1500", "IMC VA, f_{ff} = 1500 Hz"),
        ("lab-imc-ff150", "IMC VA, f_{ff} = 150 Hz"),
    ];
    let runs = names
        .par_iter()
        .enumerate()
        .map(|(k, (n, what))| {
            let scenario = load_scenario(inputs, n)?;
            // About 10 kHz of samples for the figure and its CSV.
            let decimate = ((1.0 / scenario.ts_s()) / SCOPE_RATE_HZ).round().max(1.0) as u64;
            let (trace, summary) = simulate(&scenario, decimate)?;
            // The zoom: the middle of the interval between the first two
            // f_ff changes (the conventional VA's instability), else a
            // probe's response.
            let ff_events: Vec<f64> = scenario
                .events
                .iter()
                .filter(|e| {
                    e.actions
                        .iter()
                        .any(|a| matches!(a, Action::Feedforward(_)))
                })
                .map(|e| e.t_s)
                .collect();
            let zoom_s = match ff_events[..] {
                [a, b, ..] => (0.5 * (a + b) - 0.02, 0.5 * (a + b) + 0.02),
                _ => scenario
                    .events
                    .last()
                    .map_or((0.0, 0.04), |e| (e.t_s - 0.01, e.t_s + 0.03)),
            };
            let run = ScopeRun {
                zoom_s,
                period_s: 1.0 / scenario.grid.f_hz,
                title: format!("({}) {what}", (b'a' + k as u8) as char),
                scenario: scenario.name.clone(),
                t_s: trace.samples.iter().map(|s| s.t_s).collect(),
                i_abc_a: trace.samples.iter().map(|s| s.i_abc_a).collect(),
                v_abc_v: trace.samples.iter().map(|s| s.v_abc_v).collect(),
                events: scenario
                    .events
                    .iter()
                    .map(|e| (e.t_s, e.label.clone()))
                    .collect(),
                summary,
            };
            Ok((scenario, run))
        })
        .collect::<Result<Vec<_>, FigureError>>()?;
    let mut checks = Vec::new();
    for (k, (scenario, run)) in runs.iter().enumerate() {
        let s = &run.summary;
        if k == 0 {
            if let (Some((up, ff_up)), Some((down, ff_down))) = (
                segment_after_ff_event(scenario, s, 0),
                segment_after_ff_event(scenario, s, 1),
            ) {
                checks.push(Check::new(
                    "exp_scope/conventional/ff1500Hz-unstable",
                    format!(
                        "(a) conventional VA: when f_ff = {} Hz an instability arises",
                        fmt_hz(ff_up)
                    ),
                    segment_text(up),
                    up.growth_per_s.unwrap_or(f64::NAN),
                    up.stable == Some(false),
                ));
                checks.push(Check::new(
                    "exp_scope/conventional/back-to-150Hz-stable",
                    format!(
                        "(a) conventional VA: back at f_ff = {} Hz the oscillation decays",
                        fmt_hz(ff_down)
                    ),
                    segment_text(down),
                    down.growth_per_s.unwrap_or(f64::NAN),
                    down.stable == Some(true),
                ));
            }
        } else {
            let ff = scenario.converter.feedforward.f_ff_hz();
            checks.push(Check::new(
                format!("exp_scope/imc/ff{}Hz/stable", fmt_hz(ff)),
                format!(
                    "({}) IMC VA, f_ff = {} Hz: stable operation is ensured",
                    (b'a' + k as u8) as char,
                    fmt_hz(ff)
                ),
                s.segments
                    .iter()
                    .map(segment_text)
                    .collect::<Vec<_>>()
                    .join("; "),
                s.segments
                    .last()
                    .and_then(|x| x.growth_per_s)
                    .unwrap_or(f64::NAN),
                s.all_stable(),
            ));
        }
    }
    Ok(Figure {
        id: "exp_scope",
        title: "Fig. exp_scope: PCC phase currents and voltages, laboratory set-up".into(),
        caption: format!(
            "PCC phase currents [A] and voltages [V] of the Table II converter (5 kW) on the laboratory grid ({}): {}. \
             Averaged model (no switching ripple), controller in f32; phase-jump probes and f_ff steps as in the \
             scenario files. Left: the whole run as the envelope of phase a; right: a 40 ms zoom on all phases.",
            runs.first().map_or(String::new(), |(s, _)| grid_text(s)),
            runs.iter()
                .map(|(s, r)| format!("{} ({})", r.title.replace("_{ff}", "_ff"), s.name))
                .collect::<Vec<_>>()
                .join("; ")
        ),
        content: Content::Scope(runs.into_iter().map(|(_, r)| r).collect()),
        checks,
        notes: vec![
            "Simulated with the averaged converter model: the PWM ripple of the oscilloscope traces is absent; the \
             limit cycle's amplitude is set by the controller's limits, not by the hardware's."
                .into(),
        ],
    })
}
