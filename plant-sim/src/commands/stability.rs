//! `plant-sim stability`: small-signal stability of a scenario's closed
//! loop by eigenvalues and by the generalized Nyquist criterion.

use super::{fail, EXIT_BAD_INPUT, EXIT_FAILED};
use gfm_firmware::Feedforward;
use plant_sim::admittance::stability::{
    assess, feedforward_at, feedforward_cases, time_domain, Assessment,
};
use plant_sim::admittance::{LoopError, LoopSetup};
use plant_sim::scenario::{Override, Scenario};
use serde_json::json;
use std::path::PathBuf;
use std::process::ExitCode;

/// Small-signal stability of a scenario's closed loop, two ways.
///
/// Eigenvalues: the implemented loop (the firmware's tick, the exact plant
/// step, the one-period computation delay) linearised about its periodic
/// steady state in the grid frame; stable iff every eigenvalue z of the
/// one-period map lies inside the unit circle. Reported: the largest |z|,
/// its mode's frequency in the dq frame (arg z / (2 pi T_s)), its growth
/// rate Re(ln z)/T_s and damping ratio; the verdict of the f32 controller
/// (the MCU's arithmetic) besides that of the f64 one.
///
/// Nyquist: the determinant form of the generalized Nyquist criterion on
/// L_m = det(I + Y_g^-1 Y_c) - 1 (eq. Lm), Y_g the grid admittance at the
/// PCC, Y_c the analytic Y_outer (continuous, pure delay tau_d) at the
/// operating point; P, the unstable poles of Y_c, from the converter
/// linearised on a stiff grid. Reported: clockwise encirclements N of -1,
/// P, Z = N + P and the verdict.
///
/// A scenario whose events change f_ff is assessed once per f_ff in force;
/// other events are not part of the small-signal problem.
#[derive(Debug, clap::Args)]
#[command(after_long_help = "\
Example:

  plant-sim stability params/scenarios/sim-conv-ff-step.toml --json

--json prints one object: {\"scenario\", \"file\", \"ts_s\", \"cases\": [{\"from_t_s\",
\"f_ff_hz\" (null: unfiltered), \"tau_d_s\", \"eigen\": {\"stable\", \"max_abs_z\", \"f_hz\",
\"growth_per_s\", \"damping\", \"unstable_modes\", \"unstable_eigenvalues\"}, \"eigen_f32\": {...}, \"modes\": [...],
\"nyquist\": {\"encirclements_cw\", \"open_loop_rhp_poles\", \"closed_loop_rhp_poles\",
\"verdict\", \"min_distance_to_critical\", \"f_closest_hz\", \"warnings\"}, \"agree\"}],
\"time_domain\" (with --time-domain): [{\"t_start_s\", \"t_end_s\", \"f_ff_hz\", \"stable\",
\"dominant_hz\", \"growth_per_s\"}], \"time_domain_warnings\", \"all_agree\"} (all_agree is null when
the time domain analysed no segment to compare, e.g. it tripped before settle_s).

Exit status: 0 done (whatever the verdict), 1 the analysis failed, 2 bad command line
or scenario file.")]
pub struct StabilityArgs {
    /// Scenario file (TOML), e.g. params/scenarios/sim-conv-ff1500.toml.
    #[arg(value_name = "SCENARIO.toml")]
    pub scenario: PathBuf,

    /// Override a scenario field, by the key path the errors use (repeatable):
    /// --set grid.scr=10 --set converter.f_ff_hz=1500 --set events[1].t_s=3.5.
    /// A quantity may be given in the other unit (grid.c_g_pu over a file
    /// that sets c_g_f). Validated exactly as the file is.
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = super::parse_set)]
    pub set: Vec<Override>,

    /// Print one JSON object on stdout instead of the text report.
    #[arg(long)]
    pub json: bool,

    /// Assess only this feedforward cut-off f_ff [Hz] (0: off, inf:
    /// unfiltered) instead of each one the scenario runs with.
    #[arg(long, value_name = "HZ")]
    pub f_ff: Option<f64>,

    /// Disconnect the PCC capacitor C_g of the scenario's grid.
    #[arg(long)]
    pub without_cg: bool,

    /// Also run the scenario in the time domain (the `run` command's engine,
    /// f32 controller) and set its segments' growth verdicts beside.
    #[arg(long)]
    pub time_domain: bool,

    /// Leading modes to list.
    #[arg(long, value_name = "N", default_value_t = 6)]
    pub modes: usize,
}

fn ff_json(ff: Feedforward<f64>) -> serde_json::Value {
    match ff {
        Feedforward::Unfiltered => serde_json::Value::Null,
        f => json!(f.f_ff_hz()),
    }
}

fn ff_text(ff: Option<f64>) -> String {
    match ff {
        None => "inf".into(),
        Some(0.0) => "off".into(),
        Some(f) => format!("{f} Hz"),
    }
}

/// Why the loop could not be assessed: when the time domain shows the
/// operating point limited, or a trip before the analysis, that is the
/// answer (a saturated converter has no periodic steady state for Newton
/// to find); otherwise the loop's own error.
fn diagnose(scenario: &Scenario, e: &LoopError) -> String {
    let file = scenario.file.display();
    let td = time_domain(scenario, false);
    let why = td.as_ref().ok().and_then(|t| {
        t.warnings.iter().find(|w| {
            matches!(
                w.kind,
                "operating_point_limited" | "tripped_before_analysis"
            )
        })
    });
    match why {
        Some(w) => format!(
            "{file}: no small-signal analysis of this operating point: [{}] {} (the \
             linearisation, which needs an unlimited periodic steady state, reports: {e})",
            w.kind, w.message
        ),
        None => format!("{file}: {e}"),
    }
}

/// Runs the subcommand; returns the exit code.
pub fn main(args: &StabilityArgs) -> ExitCode {
    let scenario = match Scenario::load_with(&args.scenario, &args.set) {
        Ok(s) => s,
        Err(e) => return fail(EXIT_BAD_INPUT, e),
    };
    let cases: Vec<(f64, Feedforward<f64>)> = match args.f_ff {
        Some(f) if f.is_nan() || f < 0.0 => {
            return fail(
                EXIT_BAD_INPUT,
                format!("--f-ff {f}: need 0 (off), a cut-off below f_s/2, or inf"),
            )
        }
        Some(f) => vec![(0.0, Feedforward::from_f_ff_hz(f))],
        None => feedforward_cases(&scenario),
    };
    let mut results: Vec<(f64, Assessment)> = Vec::new();
    for (t0, ff) in cases {
        let setup = LoopSetup {
            feedforward: Some(ff),
            without_capacitor: args.without_cg,
            ..LoopSetup::default()
        };
        match assess(&scenario, &setup, args.modes) {
            Ok(a) => results.push((t0, a)),
            Err(e @ (LoopError::Parameter(_) | LoopError::Delay { .. })) => {
                return fail(EXIT_BAD_INPUT, e)
            }
            Err(e) => return fail(EXIT_FAILED, diagnose(&scenario, &e)),
        }
    }
    let td = if args.time_domain {
        let mut s = scenario.clone();
        if args.without_cg {
            s.grid.c_g_f = 0.0;
        }
        match time_domain(&s, false) {
            Ok(t) => Some(t),
            Err(e) => {
                return fail(
                    EXIT_FAILED,
                    format!("{}: time domain: {e}", scenario.file.display()),
                )
            }
        }
    } else {
        None
    };
    // Time-domain segments under an f_ff override are not comparable. With
    // no segment compared there is no agreement to report (`None`).
    let td_agree = td.as_ref().map(|t| {
        let mut compared = 0usize;
        let agree = t.segments.iter().all(|seg| {
            let ff = ff_json(feedforward_at(&scenario, seg.t_start_s)).as_f64();
            let expected = results.iter().find(|(_, a)| a.f_ff_hz == ff);
            match (expected, seg.stable) {
                (Some((_, a)), Some(st)) => {
                    compared += 1;
                    a.eigen.stable == st
                }
                (None, _) => true,
                _ => false,
            }
        });
        (compared > 0 || !agree).then_some(agree)
    });
    let all_agree = match td_agree {
        Some(None) => None,
        Some(Some(td)) => Some(results.iter().all(|(_, a)| a.agree) && td),
        None => Some(results.iter().all(|(_, a)| a.agree)),
    };

    if args.json {
        let cases: Vec<serde_json::Value> =
            results.iter().map(|(t0, a)| a.case_json(*t0)).collect();
        let mut out = json!({
            "scenario": scenario.name,
            "file": scenario.file.display().to_string(),
            "ts_s": scenario.ts_s(),
            "cases": cases,
            "all_agree": all_agree,
        });
        if let (Some(t), Some(obj)) = (&td, out.as_object_mut()) {
            let segs: Vec<serde_json::Value> = t
                .segments
                .iter()
                .map(|s| {
                    json!({
                        "t_start_s": s.t_start_s,
                        "t_end_s": s.t_end_s,
                        "f_ff_hz": ff_json(feedforward_at(&scenario, s.t_start_s)),
                        "stable": s.stable,
                        "dominant_hz": s.dominant_hz,
                        "growth_per_s": s.growth_per_s,
                    })
                })
                .collect();
            obj.insert("time_domain".into(), json!(segs));
            obj.insert("time_domain_warnings".into(), json!(t.warnings));
        }
        println!("{out}");
    } else {
        println!("{}: T_s = {} us", scenario.name, scenario.ts_s() * 1e6);
        for (t0, a) in &results {
            let e = &a.eigen;
            let n = &a.nyquist;
            println!(
                "  f_ff = {} (from {t0} s), tau_d = {:.1} us, {} states",
                ff_text(a.f_ff_hz),
                a.tau_d_s * 1e6,
                a.states
            );
            println!(
                "    eigenvalues: {} (f32: {}); max |z| = {:.6} at {:.2} Hz (dq), growth {:+.3} 1/s, damping {:+.4}; {} unstable mode(s), {} eigenvalue(s) (a complex pair is one mode and two eigenvalues, as Z counts them)",
                if e.stable { "stable" } else { "UNSTABLE" },
                if a.eigen_f32.stable { "stable" } else { "UNSTABLE" },
                e.dominant.abs_z,
                e.dominant.f_hz,
                e.dominant.growth_per_s,
                e.dominant.damping,
                e.unstable_modes,
                e.unstable_eigenvalues
            );
            for m in &a.modes {
                println!(
                    "      |z| = {:.6}  f = {:8.2} Hz  growth = {:+9.3} 1/s  damping = {:+.4}",
                    m.abs_z, m.f_hz, m.growth_per_s, m.damping
                );
            }
            println!(
                "    Nyquist (Y_c = {}): N = {}, P = {}, Z = {} -> {:?}; closest to -1: {:.3} at {:.1} Hz{}",
                n.y_c,
                n.encirclements_cw,
                n.open_loop_rhp_poles,
                n.closed_loop_rhp_poles,
                n.verdict,
                n.min_distance_to_critical,
                n.f_closest_hz,
                if n.warnings.is_empty() { String::new() } else { format!(" ({} warnings)", n.warnings.len()) }
            );
            println!("    verdicts agree: {}", if a.agree { "yes" } else { "NO" });
        }
        if let Some(t) = &td {
            print!("{}", plant_sim::output::warnings_text(&t.warnings));
            println!("  time domain (f32 controller):");
            if t.segments.is_empty() {
                println!("    no segment analysed");
            }
            for s in &t.segments {
                println!(
                    "    {:7.3} .. {:7.3} s  f_ff = {:>8}  {:>9}  f = {:>8}  growth = {}",
                    s.t_start_s,
                    s.t_end_s,
                    ff_text(ff_json(feedforward_at(&scenario, s.t_start_s)).as_f64()),
                    match s.stable {
                        Some(true) => "stable",
                        Some(false) => "UNSTABLE",
                        None => "?",
                    },
                    s.dominant_hz.map_or("-".into(), |f| format!("{f:.2} Hz")),
                    s.growth_per_s.map_or("-".into(), |g| if g <= -1e8 {
                        "none".into()
                    } else {
                        format!("{g:+.3} 1/s")
                    })
                );
            }
        }
        println!(
            "  all verdicts agree: {}",
            match all_agree {
                Some(true) => "yes",
                Some(false) => "NO",
                None => "n/a: the time domain analysed no segment to compare",
            }
        );
    }
    ExitCode::SUCCESS
}
