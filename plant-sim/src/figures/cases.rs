//! What every figure is computed from: a scenario of `params/scenarios/`
//! (converter, grid, operating point, delay), optionally varied by a
//! [`LoopSetup`] (another `f_ff`, no PCC capacitor), and the models
//! evaluated on it — the analytic `Y_inner`, `Y_outer` and `Y_v`, and the
//! "simulation dots" ([`FigureCase::simulation`]).
//!
//! No number that describes a scenario is written here: converter, grid,
//! `P_r`, `Q_r` and `tau_d` all come from the scenario files. What is here
//! are the paper's figure definitions (which scenario, which `f_ff`,
//! frequency ranges).

use super::{FigureError, LoopStage};
use crate::admittance::linearised::Linearised;
use crate::admittance::{
    s_of_hz, sweep_at, to_pu, EigenVerdict, InnerLoops, LoopError, LoopSetup, MeasureOptions,
    Measurement, OperatingPoint, OuterLoops, SweepRow,
};
use crate::analysis::mat2::complex_vector_to_dq;
use crate::analysis::passivity::lambda_min;
use crate::plant::GridParams;
use crate::scenario::{load_converter, Scenario};
use gfm_firmware::{y_v, Design, Feedforward, VaDesign};
use nalgebra::Matrix2;
use num_complex::Complex64;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

/// Where the parameter files are and how finely to compute.
#[derive(Clone, Debug, PartialEq)]
pub struct Inputs {
    /// The `params/` directory (holding `scenarios/`, `converters/`, `grids/`).
    pub params_dir: PathBuf,
    /// Resolution.
    pub size: Size,
}

/// Resolution of the computed figures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Size {
    /// Log-spaced frequencies of each analytic curve.
    pub points: usize,
    /// Log-spaced frequencies of the simulation dots of each curve.
    pub dots: usize,
    /// `f_ff` values of the sweeps (the paper's: 25, log-spaced 1–2000 Hz).
    pub sweep_values: usize,
}

impl Size {
    /// What `reproduce` computes by default (the paper's 25-value sweeps).
    pub const FULL: Size = Size {
        points: 400,
        dots: 36,
        sweep_values: 25,
    };
    /// A reduced set for tests and previews: every figure and check, coarser.
    pub const QUICK: Size = Size {
        points: 90,
        dots: 10,
        sweep_values: 7,
    };
}

/// `f_ff = 1500 Hz`, `f_ff = 0 (off)`, `f_ff = inf` for labels and CSV.
pub fn ff_label(ff: Feedforward<f64>) -> String {
    match ff {
        Feedforward::Off => "f_{ff} = 0".to_owned(),
        Feedforward::Unfiltered => "f_{ff} = ∞".to_owned(),
        Feedforward::LowPass { f_ff_hz } => format!("f_{{ff}} = {} Hz", fmt_hz(f_ff_hz)),
    }
}

/// A frequency without float noise: `1500`, `2.9`, `110.2`.
pub fn fmt_hz(f: f64) -> String {
    if f >= 100.0 {
        format!("{f:.0}")
    } else if f >= 10.0 {
        let s = format!("{f:.1}");
        s.trim_end_matches(".0").to_owned()
    } else {
        let s = format!("{f:.2}");
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    }
}

/// Name of a VA design as the paper says it.
pub fn va_name(va: VaDesign) -> &'static str {
    match va {
        VaDesign::Conventional => "conventional",
        VaDesign::Imc => "IMC (proposed)",
    }
}

/// One closed loop to evaluate: a scenario, the variation applied to it,
/// and the result (`closed`: events removed, ideal sensors, the variation
/// applied — what the linearisation and the analytic models both see).
#[derive(Clone, Debug)]
pub struct FigureCase {
    /// The scenario as loaded.
    pub scenario: Scenario,
    /// The variation.
    pub setup: LoopSetup,
    /// `setup` applied to `scenario`.
    pub closed: Scenario,
}

/// The PCC capacitor disconnected, as in the paper's Section V-A (Fig.
/// exp_ap1_y, exp_ap2_y); analytic lines and simulation dots then share
/// the operating point without it.
pub fn without_capacitor() -> LoopSetup {
    LoopSetup {
        without_capacitor: true,
        ..Default::default()
    }
}

impl FigureCase {
    /// `params/scenarios/NAME.toml` with `setup`.
    pub fn load(inputs: &Inputs, name: &str, setup: LoopSetup) -> Result<Self, FigureError> {
        let scenario = load_scenario(inputs, name)?;
        Self::from_scenario(scenario, setup)
    }

    /// `scenario` with `setup`.
    pub fn from_scenario(scenario: Scenario, setup: LoopSetup) -> Result<Self, FigureError> {
        let closed = setup.apply(&scenario).map_err(|source| FigureError::Loop {
            case: scenario.name.clone(),
            stage: LoopStage::Setup,
            source,
        })?;
        Ok(Self {
            scenario,
            setup,
            closed,
        })
    }

    /// The scenario with its converter replaced by the parameter file
    /// `params/converters/FILE` (keeping the scenario's VA design and
    /// feedforward), e.g. Table II at 1 kW on the laboratory grid.
    pub fn with_converter(
        inputs: &Inputs,
        name: &str,
        converter_file: &str,
        setup: LoopSetup,
    ) -> Result<Self, FigureError> {
        let mut s = load_scenario(inputs, name)?;
        let path = inputs.params_dir.join("converters").join(converter_file);
        let (mut params, v_dc_v) = load_converter(&path)?;
        params.va = s.converter.va;
        params.feedforward = s.converter.feedforward;
        s.design = params.design().map_err(|source| FigureError::Param {
            file: path.clone(),
            source,
        })?;
        s.converter = params;
        s.v_dc_v = v_dc_v;
        s.name = format!("{name} with {converter_file}");
        Self::from_scenario(s, setup)
    }

    /// The controller design in force.
    pub fn design(&self) -> Design<f64> {
        self.closed.design
    }

    /// The grid in force.
    pub fn grid(&self) -> GridParams {
        self.closed.grid
    }

    /// The VA design.
    pub fn va(&self) -> VaDesign {
        self.closed.design.va
    }

    /// The feedforward in force.
    pub fn feedforward(&self) -> Feedforward<f64> {
        self.closed.design.feedforward
    }

    /// The loop delay of the sampled-data loop, `(n + 1/2) T_s` \[s\].
    pub fn tau_d_s(&self) -> f64 {
        self.setup.tau_d_s(&self.scenario)
    }

    /// `Z_base` \[Ohm\].
    pub fn z_base_ohm(&self) -> f64 {
        self.closed.design.bases.z_ohm
    }

    /// `f_s/2` \[Hz\].
    pub fn nyquist_hz(&self) -> f64 {
        0.5 / self.closed.design.ts_s
    }

    /// The analytic operating point (`P_r`, `Q_r` of the scenario on its grid).
    pub fn operating_point(&self) -> Result<OperatingPoint, FigureError> {
        let op = &self.closed.operating_point;
        OperatingPoint::solve(&self.design(), &self.grid(), op.p_r_pu, op.q_r_pu).map_err(
            |source| FigureError::OperatingPoint {
                case: self.scenario.name.clone(),
                source,
            },
        )
    }

    /// Analytic `Y_inner` (eq. y) with the delay `tau_d_s`, per unit, at `f_hz`.
    pub fn inner(
        &self,
        design: &Design<f64>,
        tau_d_s: f64,
        f_hz: &[f64],
    ) -> Result<Vec<SweepRow>, FigureError> {
        let m = InnerLoops::new(design, tau_d_s)?;
        Ok(sweep_at(&m, self.z_base_ohm(), f_hz))
    }

    /// Analytic `Y_outer` with the delay `tau_d_s`, per unit, at `f_hz`, at
    /// the operating point of `design` on the case's grid.
    pub fn outer(
        &self,
        design: &Design<f64>,
        tau_d_s: f64,
        f_hz: &[f64],
    ) -> Result<Vec<SweepRow>, FigureError> {
        let op = &self.closed.operating_point;
        let point = OperatingPoint::solve(design, &self.grid(), op.p_r_pu, op.q_r_pu).map_err(
            |source| FigureError::OperatingPoint {
                case: self.scenario.name.clone(),
                source,
            },
        )?;
        let m = OuterLoops::new(design, &point, tau_d_s)?;
        Ok(sweep_at(&m, self.z_base_ohm(), f_hz))
    }

    /// The target `Y_v` (eq. yv), per unit, at `f_hz`.
    pub fn target(&self, f_hz: &[f64]) -> Vec<SweepRow> {
        let d = self.design();
        rows(f_hz, |s| {
            complex_vector_to_dq(y_v(&d, s), y_v(&d, s.conj())) * Complex64::new(d.bases.z_ohm, 0.0)
        })
    }

    /// The admittance `Y_g` of the scenario's grid seen from the PCC (with
    /// its `C_g`, even where the setup disconnects it for a measurement),
    /// per unit of the converter's base.
    pub fn grid_admittance(&self, f_hz: &[f64]) -> Vec<SweepRow> {
        let g = self.scenario.grid;
        let z = self.z_base_ohm();
        rows(f_hz, |s| {
            crate::admittance::y_grid(&g, s) * Complex64::new(z, 0.0)
        })
    }

    /// The "simulation dots": the admittance of the code that runs (the
    /// firmware controller in `f32`, as on the MCU, against the exact
    /// plant, sampled-data, with its outer loops), per unit, at (about)
    /// `f_hz`: rows carry the frequencies actually measured.
    ///
    /// This is the one place that decides where the dots come from
    /// ([`DOTS`]): the injection measurement of the paper's Section V-A on
    /// the simulated loop ([`Measurement`], a d and a q injection per
    /// frequency, DFT over whole periods, runs in parallel), or the z-domain
    /// linearisation ([`Linearised`], exact for the sampled loop, what an
    /// ideal small-signal injection measures; the two agree to about 1e-4).
    /// An injection cannot settle on an unstable loop: there the
    /// linearisation stands in, and the returned source says so.
    pub fn simulation(&self, f_hz: &[f64]) -> Result<(Vec<SweepRow>, DotSource), FigureError> {
        match DOTS {
            DotSource::Measured if self.eigen()?.stable => {
                Ok((self.measured(f_hz)?, DotSource::Measured))
            }
            _ => Ok((self.linearised(f_hz)?, DotSource::Linearised)),
        }
    }

    /// The injection-measured admittance ([`Measurement`], `f32`
    /// controller), per unit.
    pub fn measured(&self, f_hz: &[f64]) -> Result<Vec<SweepRow>, FigureError> {
        let what = |source: LoopError| FigureError::Loop {
            case: self.scenario.name.clone(),
            stage: LoopStage::Measurement,
            source,
        };
        let m = Measurement::<f32>::new(&self.scenario, &self.setup, &MeasureOptions::default())
            .map_err(what)?;
        m.sweep(f_hz, &|| {})
            .into_iter()
            .map(|p| {
                let p = p.map_err(what)?;
                let y_pu = to_pu(&p.y, m.z_base_ohm);
                Ok(SweepRow {
                    f_hz: p.f_hz,
                    y_pu,
                    lambda_min_pu: lambda_min(&y_pu),
                })
            })
            .collect()
    }

    /// The z-domain linearisation's admittance ([`Linearised`], `f64`
    /// controller), per unit.
    pub fn linearised(&self, f_hz: &[f64]) -> Result<Vec<SweepRow>, FigureError> {
        let lin = self.linearisation()?;
        Ok(sweep_at(&lin, lin.z_base_ohm, f_hz))
    }

    /// The eigenvalue verdict of the case's closed loop (linearised).
    pub fn eigen(&self) -> Result<EigenVerdict, FigureError> {
        Ok(self.linearisation()?.verdict())
    }

    /// The modes of the case's closed loop (linearised), largest `|z|` first.
    pub fn modes(&self) -> Result<Vec<crate::admittance::Mode>, FigureError> {
        Ok(self.linearisation()?.modes())
    }

    fn linearisation(&self) -> Result<Linearised, FigureError> {
        Linearised::new::<f64>(&self.scenario, &self.setup, &Default::default()).map_err(|source| {
            FigureError::Loop {
                case: self.scenario.name.clone(),
                stage: LoopStage::Linearisation,
                source,
            }
        })
    }
}

/// Where the simulation dots come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DotSource {
    /// Injection measurement ([`Measurement`]).
    Measured,
    /// z-domain linearisation ([`Linearised`]).
    Linearised,
}

impl DotSource {
    /// Legend text.
    pub fn legend(self) -> &'static str {
        match self {
            DotSource::Measured => "simulation (injection)",
            DotSource::Linearised => "simulation (linearised: unstable loop)",
        }
    }
}

/// The source of every figure's simulation dots.
pub const DOTS: DotSource = DotSource::Measured;

/// What the simulation dots are, for captions and `index.md`.
pub const SIMULATION_METHOD: &str = "admittance of the simulated closed loop (firmware controller and exact plant) \
     measured by injection as in Section V-A (a d and a q injection of 1 % V_base per frequency, DFT over whole periods, \
     f32 controller); where the loop is unstable, so that no injection settles, the exact z-domain linearisation \
     of the same loop instead";

/// [`SIMULATION_METHOD`] in a few words, for captions.
pub const SIMULATION_SHORT: &str =
    "the simulated closed loop, injection-measured; linearised where the loop is unstable";

/// What the Nyquist figures' dots are.
pub const LINEARISED_METHOD: &str =
    "z-domain linearisation of the firmware closed loop (with C_g, f64 controller)";

/// `params/scenarios/NAME.toml`.
pub fn load_scenario(inputs: &Inputs, name: &str) -> Result<Scenario, FigureError> {
    let path = scenario_path(&inputs.params_dir, name);
    Ok(Scenario::load(&path)?)
}

/// `DIR/scenarios/NAME.toml`.
pub fn scenario_path(params_dir: &Path, name: &str) -> PathBuf {
    params_dir.join("scenarios").join(format!("{name}.toml"))
}

fn rows(f_hz: &[f64], y: impl Fn(Complex64) -> Matrix2<Complex64>) -> Vec<SweepRow> {
    f_hz.iter()
        .map(|&f| {
            let y_pu = y(s_of_hz(f));
            SweepRow {
                f_hz: f,
                y_pu,
                lambda_min_pu: lambda_min(&y_pu),
            }
        })
        .collect()
}

/// The grid's anti-resonance `1/(2 pi sqrt(L_g C_g))` \[Hz\] (`None`
/// without capacitor), and where it shows in the dq frame:
/// `f_gres - f_1`, `f_gres + f_1`.
pub fn anti_resonance_hz(grid: &GridParams) -> Option<(f64, [f64; 2])> {
    if grid.c_g_f <= 0.0 || grid.l_g_h <= 0.0 {
        return None;
    }
    let f = 1.0 / (2.0 * PI * (grid.l_g_h * grid.c_g_f).sqrt());
    Some((f, [f - grid.f_hz, f + grid.f_hz]))
}

/// Relative distance `||a - b|| / ||b||` (Frobenius).
pub fn rel_diff(a: &Matrix2<Complex64>, b: &Matrix2<Complex64>) -> f64 {
    (a - b).norm() / b.norm()
}

/// Largest [`rel_diff`] of two sweeps at the same frequencies within
/// `[f_lo, f_hi]`, and where.
pub fn max_rel_diff(a: &[SweepRow], b: &[SweepRow], f_lo: f64, f_hi: f64) -> (f64, f64) {
    a.iter()
        .zip(b)
        .filter(|(r, _)| r.f_hz >= f_lo && r.f_hz <= f_hi)
        .map(|(r, t)| (rel_diff(&r.y_pu, &t.y_pu), r.f_hz))
        .filter(|(d, _)| d.is_finite())
        .fold((0.0, f64::NAN), |acc, x| if x.0 > acc.0 { x } else { acc })
}

/// The first frequency (ascending) at which `||a - b|| / ||b||` exceeds
/// `tol`; `None` if it never does.
pub fn first_departure_hz(a: &[SweepRow], b: &[SweepRow], tol: f64) -> Option<f64> {
    a.iter()
        .zip(b)
        .find(|(r, t)| rel_diff(&r.y_pu, &t.y_pu) > tol)
        .map(|(r, _)| r.f_hz)
}

/// `lambda_min` of a sweep over `[f_lo, f_hi]`: its minimum and where.
pub fn min_lambda(rows: &[SweepRow], f_lo: f64, f_hi: f64) -> (f64, f64) {
    rows.iter()
        .filter(|r| r.f_hz >= f_lo && r.f_hz <= f_hi && r.lambda_min_pu.is_finite())
        .map(|r| (r.lambda_min_pu, r.f_hz))
        .fold(
            (f64::INFINITY, f64::NAN),
            |acc, x| if x.0 < acc.0 { x } else { acc },
        )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs() -> Inputs {
        Inputs {
            params_dir: PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../params")),
            size: Size::QUICK,
        }
    }

    #[test]
    fn table_i_grid_anti_resonance_shows_at_110_and_210_hz_in_dq() {
        // The paper: f_gres ~ 160 Hz, i.e. 110 Hz and 210 Hz in the dq frame.
        let case = FigureCase::load(&inputs(), "sim-conv-ff1500", LoopSetup::default()).unwrap();
        let (f, [lo, hi]) = anti_resonance_hz(&case.grid()).unwrap();
        assert!((f - 160.2).abs() < 0.1, "{f}");
        assert!((lo - 110.2).abs() < 0.1 && (hi - 210.2).abs() < 0.1);
        let no_cap = FigureCase::load(&inputs(), "sim-conv-ff1500", without_capacitor()).unwrap();
        assert!(anti_resonance_hz(&no_cap.grid()).is_none());
        assert!(anti_resonance_hz(&no_cap.scenario.grid).is_some());
    }

    #[test]
    fn table_ii_at_1_kw_keeps_the_scenarios_va_and_feedforward() {
        let setup = LoopSetup {
            feedforward: Some(Feedforward::Unfiltered),
            ..without_capacitor()
        };
        let c =
            FigureCase::with_converter(&inputs(), "lab-conv-ff-step", "table-ii-1kw.toml", setup)
                .unwrap();
        assert_eq!(c.va(), VaDesign::Conventional);
        assert_eq!(c.feedforward(), Feedforward::Unfiltered);
        assert!(
            (c.z_base_ohm() - 10.0).abs() < 1e-9,
            "Z_base = 100^2 / 1000"
        );
        assert_eq!(c.grid().c_g_f, 0.0);
    }

    #[test]
    fn the_simulation_dots_are_measured_on_a_stable_loop_and_linearised_on_an_unstable_one() {
        let f = [150.0, 400.0];
        let stable = FigureCase::load(&inputs(), "sim-imc-ff1500", LoopSetup::default()).unwrap();
        let (rows, source) = stable.simulation(&f).unwrap();
        assert_eq!(source, DotSource::Measured);
        let lin = stable.linearised(&f).unwrap();
        for (m, l) in rows.iter().zip(&lin) {
            assert!(
                rel_diff(&m.y_pu, &l.y_pu) < 1e-3,
                "injection vs linearisation"
            );
        }
        let unstable =
            FigureCase::load(&inputs(), "sim-conv-ff1500", LoopSetup::default()).unwrap();
        assert_eq!(unstable.simulation(&f).unwrap().1, DotSource::Linearised);
    }

    #[test]
    fn frequencies_print_without_float_noise() {
        assert_eq!(fmt_hz(1500.0), "1500");
        assert_eq!(fmt_hz(110.2), "110");
        assert_eq!(fmt_hz(44.72), "44.7");
        assert_eq!(fmt_hz(50.0), "50");
        assert_eq!(fmt_hz(2.5), "2.5");
        assert_eq!(ff_label(Feedforward::Unfiltered), "f_{ff} = ∞");
    }
}
