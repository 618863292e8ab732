//! `plant-sim admittance`: the converter's dq admittance of a scenario, by
//! one of three methods, as CSV.

use super::{fail, ArgError, EXIT_BAD_INPUT, EXIT_FAILED};
use clap::ValueEnum;
use gfm_firmware::{Feedforward, Real};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use nalgebra::Matrix2;
use num_complex::Complex64;
use plant_sim::admittance::{
    analytic_pu, measured_pu, sweep_at, LinearisationOptions, Linearised, LoopError, LoopSetup,
    MeasureOptions, SweepRow,
};
use plant_sim::analysis::nyquist::log_space;
use plant_sim::analysis::passivity::lambda_min;
use plant_sim::scenario::{Override, Scenario};
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;

/// How the admittance is obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Method {
    /// The s-domain model: eq. (y) (inner) or Y_outer with the power loops
    /// (outer), continuous blocks, pure delay tau_d.
    Analytic,
    /// The z-domain linearisation of the implemented closed loop (firmware
    /// tick, exact plant step, one-period delay): exact sampled-data Y.
    Linearised,
    /// Simulated injection: small d- and q-axis sinusoids on the grid
    /// voltage, DFT of the sampled PCC voltage and converter current.
    Measured,
}

/// Which loops the analytic model includes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Loops {
    /// Inner loops only (eq. y): VA, current controller, feedforward, delay.
    Inner,
    /// Inner and outer (PQ) loops at the scenario's operating point.
    Outer,
}

/// Compute the converter's small-signal dq admittance Y (eq. ydef,
/// i = -Y v, converter current out of the converter, PCC voltage) of a
/// scenario, per unit (Y Z_base), at log-spaced frequencies of the dq
/// frame, and write it as CSV with lambda_min of eq. (lamda).
///
/// The scenario's converter, grid, operating point (P_r, Q_r) and delay are
/// used; its events are not (with --f-ff, the feedforward changes; for the
/// IMC design its VA coefficients follow, as in the firmware).
///
/// Methods:
///
///   analytic    the s-domain model of docs/admittance-model.md, with the
///               firmware's own continuous transfer functions; --loops inner is
///               eq. (y), --loops outer adds the power loops linearised at the
///               operating point solved on the scenario's grid. Any --tau-d
///               (0: the delay-free model).
///
///   linearised  the implemented closed loop linearised around its periodic
///               steady state (numerical Jacobian of the one-period map in the
///               grid frame): the exact sampled-data Y between the samples the
///               controller takes. Always with the outer loops. f < f_s/2.
///
///   measured    the paper's Section V-A procedure in simulation: the loop
///               settles, then per frequency one run with a small sinusoid on
///               the grid voltage along d and one along q, DFT over whole
///               periods of the injection and the fundamental, Y = -I V^-1.
///               Frequencies are rounded to the DFT bin grid (the CSV gives
///               the ones measured). Runs in parallel; a progress bar on a
///               terminal. The loop must be stable on the grid (else
///               --without-cg, as the paper measures). f < f_s/2.
#[derive(Debug, clap::Args)]
#[command(after_long_help = "\
Examples:

  # Fig. y_ap1(a): conventional VA, f_ff = 1500 Hz, with the outer loops
  plant-sim admittance params/scenarios/sim-conv-ff1500.toml --method analytic --out y.csv
  # the same without the delay, inner loops only
  plant-sim admittance params/scenarios/sim-conv-ff1500.toml --method analytic --loops inner --tau-d 0
  # the simulation dots, measured on the SCR-18 grid with the stable f_ff
  plant-sim admittance params/scenarios/sim-conv-ff50.toml --method measured --points 20 --f-min 5 --f-max 1500

CSV columns: f_hz,ydd_re,ydd_im,ydq_re,ydq_im,yqd_re,yqd_im,yqq_re,yqq_im,lambda_min
(Y in per unit, Y Z_base; f_hz in the dq frame; lambda_min per unit).

Exit status: 0 done, 1 the computation or writing failed (e.g. a measured loop that
does not settle), 2 bad command line or scenario file.")]
pub struct AdmittanceArgs {
    /// Scenario file (TOML), e.g. params/scenarios/sim-conv-ff1500.toml.
    #[arg(value_name = "SCENARIO.toml")]
    pub scenario: PathBuf,

    /// Override a scenario field, by the key path the errors use (repeatable):
    /// --set grid.scr=10 --set converter.f_ff_hz=1500 --set events[1].t_s=3.5.
    /// A quantity may be given in the other unit (grid.c_g_pu over a file
    /// that sets c_g_f). Validated exactly as the file is.
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = super::parse_set)]
    pub set: Vec<Override>,

    /// How to obtain Y.
    #[arg(long, value_enum)]
    pub method: Method,

    /// Loops of the analytic model (the linearised and measured loops always
    /// include the outer loops).
    #[arg(long, value_enum, default_value = "outer")]
    pub loops: Loops,

    /// Lowest frequency [Hz, dq frame].
    #[arg(long, value_name = "HZ", default_value_t = 1.0)]
    pub f_min: f64,

    /// Highest frequency [Hz, dq frame]; default 2000 Hz (for the linearised
    /// and measured methods at most 0.475 f_s).
    #[arg(long, value_name = "HZ")]
    pub f_max: Option<f64>,

    /// Number of log-spaced frequencies (both ends included).
    #[arg(long, value_name = "N", default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub points: u64,

    /// Loop delay tau_d, replacing the scenario's (1.5 T_s with its
    /// one-period computation delay): in seconds (0.000375) or in control
    /// periods with the suffix Ts (1.5Ts, 0.5Ts). Analytic: any value >= 0,
    /// 0 = the delay-free model. Linearised and measured: 0.5 T_s or 1.5 T_s
    /// (the sampled loop without and with the one-period computation
    /// delay), within 1 %.
    #[arg(long, value_name = "S|NTs", value_parser = parse_tau_d)]
    pub tau_d: Option<Delay>,

    /// Feedforward cut-off f_ff [Hz], replacing the scenario's (0: no
    /// feedforward, inf: unfiltered). Below f_s/2.
    #[arg(long, value_name = "HZ")]
    pub f_ff: Option<f64>,

    /// Disconnect the PCC capacitor C_g of the scenario's grid (Section V-A
    /// measures so). Changes the operating point the outer loops see.
    #[arg(long)]
    pub without_cg: bool,

    /// Measured: injection amplitude [pu of V_base] (raised automatically,
    /// up to 30 times, where the PCC capacitor shorts the response).
    #[arg(long, value_name = "PU", default_value_t = 0.01)]
    pub amplitude: f64,

    /// Measured: all frequencies in two multitone runs (d, then q) instead of
    /// two runs per frequency; tones on odd DFT bins.
    #[arg(long)]
    pub multitone: bool,

    /// Linearised and measured: the controller in f64 instead of the f32 the
    /// MCU runs (the linearisation defaults to f64, the measurement to f32).
    #[arg(long = "f64", conflicts_with = "single")]
    pub double: bool,

    /// Linearised: the controller in f32 (same eigenvalue verdicts; its Y is
    /// less accurate at low frequency, where the finite differences meet the
    /// f32 rounding).
    #[arg(long = "f32")]
    pub single: bool,

    /// Output CSV file (default: standard output).
    #[arg(long, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
}

/// The CSV header, exactly.
pub const HEADER: &str = "f_hz,ydd_re,ydd_im,ydq_re,ydq_im,yqd_re,yqd_im,yqq_re,yqq_im,lambda_min";

/// One CSV row: `f`, `Y` (pu) row-major, `lambda_min`.
fn row(w: &mut impl Write, f_hz: f64, y: &Matrix2<Complex64>) -> std::io::Result<()> {
    write!(w, "{f_hz}")?;
    for v in [y[(0, 0)], y[(0, 1)], y[(1, 0)], y[(1, 1)]] {
        write!(w, ",{},{}", v.re, v.im)?;
    }
    writeln!(w, ",{}", lambda_min(y))
}

/// Runs the subcommand; returns the exit code.
pub fn main(args: &AdmittanceArgs) -> ExitCode {
    let scenario = match Scenario::load_with(&args.scenario, &args.set) {
        Ok(s) => s,
        Err(e) => return fail(EXIT_BAD_INPUT, e),
    };
    let ts = scenario.ts_s();
    let sampled = args.method != Method::Analytic;
    if sampled && args.loops == Loops::Inner {
        return fail(
            EXIT_BAD_INPUT,
            "--loops inner is for --method analytic: the implemented loop (linearised, measured) always runs its outer loops",
        );
    }
    let f_nyq = 0.5 / ts;
    let f_max = match args.f_max {
        Some(f) => f,
        None if sampled => 2000f64.min(0.95 * f_nyq),
        None => 2000.0,
    };
    if !(args.f_min.is_finite() && args.f_min > 0.0 && f_max.is_finite() && f_max >= args.f_min) {
        return fail(
            EXIT_BAD_INPUT,
            format!(
                "need 0 < --f-min <= --f-max, got {} and {f_max} Hz",
                args.f_min
            ),
        );
    }
    if sampled && f_max >= f_nyq {
        return fail(
            EXIT_BAD_INPUT,
            format!("--f-max {f_max} Hz: the sampled loop's admittance is defined below f_s/2 = {f_nyq} Hz"),
        );
    }
    if !(args.amplitude.is_finite() && args.amplitude > 0.0 && args.amplitude <= 0.2) {
        return fail(
            EXIT_BAD_INPUT,
            format!("--amplitude {} pu: need 0 < a <= 0.2", args.amplitude),
        );
    }
    let mut setup = LoopSetup {
        feedforward: args.f_ff.map(Feedforward::from_f_ff_hz),
        computation_delay_periods: None,
        without_capacitor: args.without_cg,
    };
    if let Some(f) = args.f_ff {
        if f.is_nan() || f < 0.0 {
            return fail(
                EXIT_BAD_INPUT,
                format!("--f-ff {f}: need 0 (off), a cut-off below f_s/2, or inf"),
            );
        }
    }
    let tau_d = args.tau_d.map(|d| d.seconds(ts));
    if let (true, Some(tau)) = (sampled, tau_d) {
        match LoopSetup::delay_periods_for(tau, ts) {
            Ok(n) => setup.computation_delay_periods = Some(n),
            Err(e) => return fail(EXIT_BAD_INPUT, e),
        }
    }
    if let Some(tau) = tau_d {
        if !(tau.is_finite() && tau >= 0.0) {
            return fail(
                EXIT_BAD_INPUT,
                format!("--tau-d {tau}: need a finite delay >= 0"),
            );
        }
    }
    let f_hz = log_space(args.f_min, f_max, args.points as usize);

    let rows: Result<Vec<(f64, Matrix2<Complex64>)>, LoopError> = match args.method {
        Method::Analytic => {
            analytic_pu(&scenario, &setup, args.loops == Loops::Outer, tau_d, &f_hz)
                .map(|r| pu_rows(&r))
        }
        Method::Linearised => {
            let opts = LinearisationOptions::default();
            let lin = if args.single {
                Linearised::new::<f32>(&scenario, &setup, &opts)
            } else {
                Linearised::new::<f64>(&scenario, &setup, &opts)
            };
            lin.map(|l| {
                let v = l.verdict();
                if !v.stable {
                    eprintln!(
                        "note: the closed loop is unstable on this grid (|z| = {:.6} at {:.2} Hz); \
                         Y is still the converter's",
                        v.dominant.abs_z, v.dominant.f_hz
                    );
                }
                pu_rows(&sweep_at(&l, l.z_base_ohm, &f_hz))
            })
        }
        Method::Measured => {
            let opts = MeasureOptions {
                amplitude_pu: args.amplitude,
                ..MeasureOptions::default()
            };
            if args.double {
                measured::<f64>(&scenario, &setup, &opts, args.multitone, &f_hz)
            } else {
                measured::<f32>(&scenario, &setup, &opts, args.multitone, &f_hz)
            }
        }
    };
    let rows = match rows {
        Ok(r) => r,
        Err(e @ (LoopError::Parameter(_) | LoopError::Delay { .. })) => {
            return fail(EXIT_BAD_INPUT, e)
        }
        Err(e) => return fail(EXIT_FAILED, format!("{}: {e}", scenario.file.display())),
    };
    let write = |w: &mut dyn Write| -> std::io::Result<()> {
        let mut w = std::io::BufWriter::new(w);
        writeln!(w, "{HEADER}")?;
        for (f, y) in &rows {
            row(&mut w, *f, y)?;
        }
        w.flush()
    };
    let (result, to) = match &args.out {
        Some(path) => (
            std::fs::File::create(path).and_then(|mut f| write(&mut f)),
            path.display().to_string(),
        ),
        None => (
            write(&mut std::io::stdout().lock()),
            "standard output".to_owned(),
        ),
    };
    match result {
        Ok(()) => {
            if let Some(p) = &args.out {
                eprintln!("wrote {} ({} frequencies)", p.display(), rows.len());
            }
            ExitCode::SUCCESS
        }
        Err(e) => fail(EXIT_FAILED, format!("{to}: {e}")),
    }
}

fn pu_rows(rows: &[SweepRow]) -> Vec<(f64, Matrix2<Complex64>)> {
    rows.iter().map(|r| (r.f_hz, r.y_pu)).collect()
}

fn measured<T: Real>(
    scenario: &Scenario,
    setup: &LoopSetup,
    opts: &MeasureOptions,
    multitone: bool,
    f_hz: &[f64],
) -> Result<Vec<(f64, Matrix2<Complex64>)>, LoopError> {
    let bar =
        ProgressBar::with_draw_target(Some(2 * f_hz.len() as u64), ProgressDrawTarget::hidden());
    if !multitone && std::io::stderr().is_terminal() {
        bar.set_draw_target(ProgressDrawTarget::stderr());
    }
    bar.set_style(
        ProgressStyle::with_template(
            "{msg} [{elapsed_precise}] {wide_bar} {pos}/{len} runs (ETA {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_message(format!("{}: injections", scenario.name));
    let points = measured_pu::<T>(scenario, setup, opts, multitone, f_hz, &|| bar.inc(1));
    bar.finish_and_clear();
    let points = points?;
    for (_, p) in &points {
        if p.uncertainty > 1e-2 {
            eprintln!(
                "warning: {:.3} Hz: relative uncertainty {:.1e} (noise-limited)",
                p.f_hz, p.uncertainty
            );
        }
    }
    Ok(points.iter().map(|(r, _)| (r.f_hz, r.y_pu)).collect())
}

/// A loop delay as given on the command line.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Delay {
    /// In seconds.
    Seconds(f64),
    /// In control periods (`1.5Ts`).
    Periods(f64),
}

impl Delay {
    /// The delay \[s\] at the control period `ts_s`.
    pub fn seconds(self, ts_s: f64) -> f64 {
        match self {
            Self::Seconds(s) => s,
            Self::Periods(n) => n * ts_s,
        }
    }
}

/// `0.000375` (seconds) or `1.5Ts` (control periods; `ts`, `T_s` too).
fn parse_tau_d(text: &str) -> Result<Delay, ArgError> {
    let t = text.trim();
    let lower = t.to_ascii_lowercase();
    let (number, periods) = match lower
        .strip_suffix("t_s")
        .or_else(|| lower.strip_suffix("ts"))
    {
        Some(n) => (n.trim_end().trim_end_matches('*').trim_end(), true),
        None => (lower.as_str(), false),
    };
    let x: f64 = number.parse().map_err(|_| ArgError {
        given: t.to_owned(),
        expected: "give seconds (0.000375) or control periods (1.5Ts)",
    })?;
    Ok(if periods {
        Delay::Periods(x)
    } else {
        Delay::Seconds(x)
    })
}

#[cfg(test)]
mod delay_tests {
    use super::*;

    #[test]
    fn a_delay_is_given_in_seconds_or_in_control_periods() {
        assert_eq!(parse_tau_d("0.000375"), Ok(Delay::Seconds(0.000375)));
        for p in ["1.5Ts", "1.5ts", "1.5 T_s", "1.5*Ts"] {
            assert_eq!(parse_tau_d(p), Ok(Delay::Periods(1.5)), "{p}");
        }
        assert_eq!(Delay::Periods(1.5).seconds(250e-6), 375e-6);
        let e = parse_tau_d("1.5 periods").unwrap_err();
        assert_eq!(e.given, "1.5 periods");
        assert!(e.to_string().contains("1.5Ts"), "{e}");
    }
}
