//! Bad input: two tables.
//!
//! 1. Invalid parameter sets: each field of `gfm_firmware::Params` out of
//!    range in turn (and the references and the online feedforward), each
//!    returning its typed `ParamError` (the field and the reason, with the
//!    reason's numbers), in `f64` and in `f32`, from `Params::design` and
//!    from `Controller::new`; the message names the field.
//! 2. Bad scenario files (`hil-tests/fixtures/bad-scenarios/`): malformed
//!    TOML, missing and unknown fields, impossible values, event times
//!    outside the run. Each is refused by the scenario loader with the file,
//!    the field and the reason, and by the `plant-sim run` CLI with that
//!    message on stderr and exit status 2 (bad input).
//!
//! Add a case: a row in `PARAM_CASES` or `SCENARIO_CASES` (and a fixture).

use gfm_firmware::{Controller, Feedforward, Param, ParamError, Params, Real, Reason, TABLE_I};
use hil_tests::check::{assert_all_passed, Bound, RowResult};
use hil_tests::workspace;
use plant_sim::scenario::{Scenario, ScenarioError, ScenarioErrorKind};
use std::path::{Path, PathBuf};
use std::process::Command;

// ---------------------------------------------------------------------------
// Parameters
// ---------------------------------------------------------------------------

/// The reason an error must give, with its numbers.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Why {
    NotFinite,
    NotPositive,
    /// `AtOrAboveNyquist { nyquist_hz }`.
    Nyquist(f64),
    /// `TooFastForSampling { max_hz }`.
    TooFast(f64),
    /// `OutOfRange { min, max }`.
    Range(f64, f64),
    /// `OutOfRange { min, max }` for a value too large for its field that
    /// still fits an `f64`; `NotFinite` in `f32`, where it overflows.
    Absurd(f64, f64),
}

impl Why {
    /// Whether `reason` is this, its numbers within `rel` (f32 rounds them).
    fn matches(self, reason: Reason, rel: f64) -> bool {
        let close = |a: f64, b: f64| a == b || (a - b).abs() <= rel * a.abs().max(b.abs());
        match (self, reason) {
            (Why::NotFinite, Reason::NotFinite) | (Why::NotPositive, Reason::NotPositive) => true,
            (Why::Nyquist(n), Reason::AtOrAboveNyquist { nyquist_hz }) => close(n, nyquist_hz),
            (Why::TooFast(m), Reason::TooFastForSampling { max_hz }) => close(m, max_hz),
            (Why::Range(lo, hi) | Why::Absurd(lo, hi), Reason::OutOfRange { min, max }) => {
                close(lo, min) && close(hi, max)
            }
            (Why::Absurd(..), Reason::NotFinite) => true,
            _ => false,
        }
    }
}

/// How a case breaks Table I.
#[derive(Clone, Copy)]
enum Breakage {
    /// A field of `Params`, checked by `Params::design` and `Controller::new`.
    Field(fn(&mut Params<f64>)),
    /// `Controller::set_power_references(p_r, q_r)` on a valid controller.
    References(f64, f64),
    /// `Controller::set_feedforward` (online retune) on a valid controller.
    OnlineFeedforward(f64),
}

struct ParamCase {
    what: &'static str,
    breakage: Breakage,
    param: Param,
    why: Why,
}

use Breakage::Field;

/// Table I: f_s = 4 kHz (Nyquist 2 kHz, f_s/9 = 444.4 Hz), f_ireg = 200 Hz,
/// f_pqreg = 5 Hz, |i_r| limit 1.2 pu, E clamp [0.5, 1.5] pu, f_base 50 Hz.
const PARAM_CASES: &[ParamCase] = &[
    // Plausibility bounds (docs/parameters.md).
    ParamCase {
        what: "L_f 1e4 pu (gave e_ref = NaN with the gates on in f32)",
        breakage: Field(|p| p.l_f_pu = 1e4),
        param: Param::LF,
        why: Why::Range(0.005, 1.0),
    },
    ParamCase {
        what: "S_base 1e300 VA",
        breakage: Field(|p| p.s_base_va = 1e300),
        param: Param::SBase,
        why: Why::Absurd(100.0, 1e10),
    },
    ParamCase {
        what: "V_base 1e300 V",
        breakage: Field(|p| p.v_base_ll_rms_v = 1e300),
        param: Param::VBase,
        why: Why::Absurd(10.0, 1e6),
    },
    ParamCase {
        what: "f_s 1e300 Hz",
        breakage: Field(|p| p.f_s_hz = 1e300),
        param: Param::FS,
        why: Why::Absurd(500.0, 1e6),
    },
    ParamCase {
        what: "100 MVA at 10 V (a base current of 8 MA)",
        breakage: Field(|p| p.v_base_ll_rms_v = 10.0),
        param: Param::SBase,
        // I_base in [0.1 A, 1 MA] at V_peak = sqrt(2/3) 10 V.
        why: Why::Range(1.224744871391589, 12247448.71391589),
    },
    ParamCase {
        what: "L_f 1e-4 pu",
        breakage: Field(|p| p.l_f_pu = 1e-4),
        param: Param::LF,
        why: Why::Range(0.005, 1.0),
    },
    ParamCase {
        what: "R_f 1 pu",
        breakage: Field(|p| p.r_f_pu = 1.0),
        param: Param::RF,
        why: Why::Range(1e-4, 0.5),
    },
    ParamCase {
        what: "L_v 50 pu",
        breakage: Field(|p| p.l_v_pu = 50.0),
        param: Param::LV,
        why: Why::Range(0.01, 2.0),
    },
    ParamCase {
        what: "R_v 1e-9 pu",
        breakage: Field(|p| p.r_v_pu = 1e-9),
        param: Param::RV,
        why: Why::Range(1e-3, 2.0),
    },
    ParamCase {
        what: "f_base 5 Hz",
        breakage: Field(|p| p.f_base_hz = 5.0),
        param: Param::FBase,
        why: Why::Range(10.0, 1000.0),
    },
    ParamCase {
        what: "f_ireg 5 Hz",
        breakage: Field(|p| p.f_ireg_hz = 5.0),
        param: Param::FIreg,
        why: Why::Range(10.0, 1e5),
    },
    ParamCase {
        what: "current limit 50 pu",
        breakage: Field(|p| p.i_ref_limit_pu = 50.0),
        param: Param::IRefLimit,
        why: Why::Range(0.1, 5.0),
    },
    ParamCase {
        what: "trip level 20 pu",
        breakage: Field(|p| p.i_trip_pu = 20.0),
        param: Param::ITrip,
        why: Why::Range(0.2, 10.0),
    },
    ParamCase {
        what: "negative base power",
        breakage: Field(|p| p.s_base_va = -1.0),
        param: Param::SBase,
        why: Why::NotPositive,
    },
    ParamCase {
        what: "NaN base power",
        breakage: Field(|p| p.s_base_va = f64::NAN),
        param: Param::SBase,
        why: Why::NotFinite,
    },
    ParamCase {
        what: "NaN base voltage",
        breakage: Field(|p| p.v_base_ll_rms_v = f64::NAN),
        param: Param::VBase,
        why: Why::NotFinite,
    },
    ParamCase {
        what: "zero base voltage",
        breakage: Field(|p| p.v_base_ll_rms_v = 0.0),
        param: Param::VBase,
        why: Why::NotPositive,
    },
    ParamCase {
        what: "zero base frequency",
        breakage: Field(|p| p.f_base_hz = 0.0),
        param: Param::FBase,
        why: Why::NotPositive,
    },
    ParamCase {
        what: "grid frequency above f_s/8",
        breakage: Field(|p| p.f_base_hz = 600.0),
        param: Param::FBase,
        why: Why::Range(0.0, 500.0),
    },
    ParamCase {
        what: "negative L_f",
        breakage: Field(|p| p.l_f_pu = -0.15),
        param: Param::LF,
        why: Why::NotPositive,
    },
    ParamCase {
        what: "infinite L_f",
        breakage: Field(|p| p.l_f_pu = f64::INFINITY),
        param: Param::LF,
        why: Why::NotFinite,
    },
    ParamCase {
        what: "zero R_f",
        breakage: Field(|p| p.r_f_pu = 0.0),
        param: Param::RF,
        why: Why::NotPositive,
    },
    ParamCase {
        what: "zero f_s",
        breakage: Field(|p| p.f_s_hz = 0.0),
        param: Param::FS,
        why: Why::NotPositive,
    },
    ParamCase {
        what: "-inf f_s",
        breakage: Field(|p| p.f_s_hz = f64::NEG_INFINITY),
        param: Param::FS,
        why: Why::NotFinite,
    },
    ParamCase {
        what: "zero L_v",
        breakage: Field(|p| p.l_v_pu = 0.0),
        param: Param::LV,
        why: Why::NotPositive,
    },
    ParamCase {
        what: "negative R_v",
        breakage: Field(|p| p.r_v_pu = -0.1),
        param: Param::RV,
        why: Why::NotPositive,
    },
    ParamCase {
        what: "zero f_ireg",
        breakage: Field(|p| p.f_ireg_hz = 0.0),
        param: Param::FIreg,
        why: Why::NotPositive,
    },
    ParamCase {
        what: "f_ireg at Nyquist",
        breakage: Field(|p| p.f_ireg_hz = 2000.0),
        param: Param::FIreg,
        why: Why::Nyquist(2000.0),
    },
    ParamCase {
        what: "f_ireg above f_s/9",
        breakage: Field(|p| p.f_ireg_hz = 600.0),
        param: Param::FIreg,
        why: Why::TooFast(4000.0 / 9.0),
    },
    ParamCase {
        what: "f_ff at Nyquist",
        breakage: Field(|p| p.feedforward = Feedforward::LowPass { f_ff_hz: 2000.0 }),
        param: Param::FFf,
        why: Why::Nyquist(2000.0),
    },
    ParamCase {
        what: "negative f_ff",
        breakage: Field(|p| p.feedforward = Feedforward::LowPass { f_ff_hz: -5.0 }),
        param: Param::FFf,
        why: Why::NotPositive,
    },
    ParamCase {
        what: "NaN f_ff",
        breakage: Field(|p| p.feedforward = Feedforward::LowPass { f_ff_hz: f64::NAN }),
        param: Param::FFf,
        why: Why::NotFinite,
    },
    ParamCase {
        what: "zero f_pqreg",
        breakage: Field(|p| p.f_pqreg_hz = 0.0),
        param: Param::FPqreg,
        why: Why::NotPositive,
    },
    ParamCase {
        what: "f_pqreg above f_ireg/10",
        breakage: Field(|p| p.f_pqreg_hz = 50.0),
        param: Param::FPqreg,
        why: Why::Range(0.01, 20.0),
    },
    ParamCase {
        what: "P/Q filter below 10 f_pqreg",
        breakage: Field(|p| p.f_pq_filter_hz = 20.0),
        param: Param::FPqFilter,
        why: Why::Range(50.0, 2000.0),
    },
    ParamCase {
        what: "P/Q filter above Nyquist",
        breakage: Field(|p| p.f_pq_filter_hz = 3000.0),
        param: Param::FPqFilter,
        why: Why::Range(50.0, 2000.0),
    },
    ParamCase {
        what: "NaN P/Q filter",
        breakage: Field(|p| p.f_pq_filter_hz = f64::NAN),
        param: Param::FPqFilter,
        why: Why::NotFinite,
    },
    ParamCase {
        what: "zero current limit",
        breakage: Field(|p| p.i_ref_limit_pu = 0.0),
        param: Param::IRefLimit,
        why: Why::NotPositive,
    },
    ParamCase {
        what: "trip below the current limit",
        breakage: Field(|p| p.i_trip_pu = 1.0),
        param: Param::ITrip,
        why: Why::Range(1.2, 10.0),
    },
    ParamCase {
        what: "NaN trip level",
        breakage: Field(|p| p.i_trip_pu = f64::NAN),
        param: Param::ITrip,
        why: Why::NotFinite,
    },
    ParamCase {
        what: "E_0 above its clamp",
        breakage: Field(|p| p.e0_pu = 2.0),
        param: Param::E0,
        why: Why::Range(0.5, 1.5),
    },
    ParamCase {
        what: "negative E_min",
        breakage: Field(|p| p.e_min_pu = -0.5),
        param: Param::EMin,
        why: Why::NotPositive,
    },
    ParamCase {
        what: "E_max below E_min",
        breakage: Field(|p| p.e_max_pu = 0.4),
        param: Param::EMax,
        why: Why::Range(0.5, 3.0),
    },
    ParamCase {
        what: "E_max above 3 pu",
        breakage: Field(|p| p.e_max_pu = 5.0),
        param: Param::EMax,
        why: Why::Range(0.5, 3.0),
    },
    ParamCase {
        what: "zero frequency clamp",
        breakage: Field(|p| p.f_dev_max_hz = 0.0),
        param: Param::FDevMax,
        why: Why::NotPositive,
    },
    ParamCase {
        what: "frequency clamp above f_base/2",
        breakage: Field(|p| p.f_dev_max_hz = 30.0),
        param: Param::FDevMax,
        why: Why::Range(0.0, 25.0),
    },
    ParamCase {
        what: "voltage plausibility below 1.1 pu",
        breakage: Field(|p| p.v_meas_max_pu = 0.9),
        param: Param::VMeasMax,
        why: Why::Range(1.1, 10.0),
    },
    ParamCase {
        what: "zero dc-link minimum",
        breakage: Field(|p| p.v_dc_min_pu = 0.0),
        param: Param::VDcMin,
        why: Why::NotPositive,
    },
    ParamCase {
        what: "dc-link maximum below the minimum",
        breakage: Field(|p| p.v_dc_max_pu = 0.1),
        param: Param::VDcMax,
        why: Why::Range(0.5, 100.0),
    },
    ParamCase {
        what: "NaN active-power reference",
        breakage: Breakage::References(f64::NAN, 0.0),
        param: Param::PRef,
        why: Why::NotFinite,
    },
    ParamCase {
        what: "active-power reference 7 pu",
        breakage: Breakage::References(7.0, 0.0),
        param: Param::PRef,
        why: Why::Range(-2.0, 2.0),
    },
    ParamCase {
        what: "reactive-power reference -3 pu",
        breakage: Breakage::References(0.5, -3.0),
        param: Param::QRef,
        why: Why::Range(-2.0, 2.0),
    },
    ParamCase {
        what: "online f_ff above Nyquist",
        breakage: Breakage::OnlineFeedforward(2500.0),
        param: Param::FFf,
        why: Why::Nyquist(2000.0),
    },
];

/// The error `case` gives for the scalar `T`, through every entry point
/// it can reach. `Err` when an entry point accepted it.
fn errors_of<T: Real>(case: &ParamCase) -> Result<Vec<(&'static str, ParamError)>, String> {
    let mut p = TABLE_I;
    let accepted = |how: &str| format!("{how} accepted it");
    match case.breakage {
        Breakage::Field(f) => {
            f(&mut p);
            let p = Params::<T>::from_f64(&p);
            let design = p.design().err().ok_or_else(|| accepted("Params::design"))?;
            let new = Controller::<T>::new(&p)
                .err()
                .ok_or_else(|| accepted("Controller::new"))?;
            Ok(vec![("Params::design", design), ("Controller::new", new)])
        }
        Breakage::References(p_r, q_r) => {
            let mut c = Controller::<T>::new(&Params::from_f64(&p)).map_err(|e| e.to_string())?;
            let e = c
                .set_power_references(T::lit(p_r), T::lit(q_r))
                .err()
                .ok_or_else(|| accepted("set_power_references"))?;
            Ok(vec![("set_power_references", e)])
        }
        Breakage::OnlineFeedforward(f_ff_hz) => {
            let mut c = Controller::<T>::new(&Params::from_f64(&p)).map_err(|e| e.to_string())?;
            let e = c
                .set_feedforward(Feedforward::LowPass {
                    f_ff_hz: T::lit(f_ff_hz),
                })
                .err()
                .ok_or_else(|| accepted("set_feedforward"))?;
            Ok(vec![("set_feedforward", e)])
        }
    }
}

fn check_param_case<T: Real>(case: &ParamCase, scalar: &str, rel: f64, r: &mut RowResult) {
    match errors_of::<T>(case) {
        Err(e) => r.error = Some(format!("{scalar}: {e}")),
        Ok(errors) => {
            for (entry, e) in errors {
                let msg = e.to_string();
                let ok = e.param == case.param
                    && case.why.matches(e.reason, rel)
                    && msg.contains(case.param.name());
                r.check(
                    format!(
                        "{scalar} {entry}: error is ({:?}, {:?})",
                        case.param, case.why
                    ),
                    f64::from(u8::from(ok)),
                    Bound::Equal(1.0),
                    "",
                );
                r.note(format!("{scalar} {entry}: {msg}"));
            }
        }
    }
}

#[test]
fn every_invalid_parameter_returns_its_typed_error() {
    let results: Vec<RowResult> = PARAM_CASES
        .iter()
        .map(|case| {
            let mut r = RowResult::new(case.what, case.param.name());
            check_param_case::<f64>(case, "f64", 0.0, &mut r);
            check_param_case::<f32>(case, "f32", 1e-6, &mut r);
            r
        })
        .collect();
    assert_all_passed("invalid parameters", &results);
}

// ---------------------------------------------------------------------------
// Scenario files
// ---------------------------------------------------------------------------

struct ScenarioCase {
    /// Fixture under `hil-tests/fixtures/bad-scenarios/`, or (with `args`) a
    /// scenario under `params/scenarios/`.
    file: &'static str,
    /// Extra command-line arguments (`--duration`).
    args: &'static [&'static str],
    kind: ScenarioErrorKind,
    /// The field the message must name (`None`: a syntax or I/O error,
    /// whose TOML message names the key itself).
    field: Option<&'static str>,
    /// Text the reason must contain.
    reason: &'static str,
    /// The file the message must name, when not the scenario itself (an
    /// error in an included file), relative to the fixture directory.
    in_file: Option<&'static str>,
}

use ScenarioErrorKind::{Invalid, Io, Syntax};

const fn bad(
    file: &'static str,
    kind: ScenarioErrorKind,
    field: Option<&'static str>,
    reason: &'static str,
) -> ScenarioCase {
    ScenarioCase {
        file,
        args: &[],
        kind,
        field,
        reason,
        in_file: None,
    }
}

const SCENARIO_CASES: &[ScenarioCase] = &[
    // Absurd magnitudes, refused at load with the field and the bound.
    bad(
        "s-base-1e300.toml",
        Invalid,
        Some("converter.s_base_va"),
        "must lie in [100, 1e10]",
    ),
    bad(
        "v-base-1e300.toml",
        Invalid,
        Some("converter.v_base_ll_rms_v"),
        "must lie in [10, 1000000]",
    ),
    bad(
        "f-s-1e300.toml",
        Invalid,
        Some("converter.f_s_hz"),
        "must lie in [500, 1000000]",
    ),
    bad(
        "l-f-1e4.toml",
        Invalid,
        Some("converter.l_f_pu"),
        "must lie in [0.005, 1]",
    ),
    bad(
        "event-l-g-1e300.toml",
        Invalid,
        Some("events[0].l_g_h"),
        "must be at most 100 pu",
    ),
    bad(
        "grid-l-g-1e300.toml",
        Invalid,
        Some("grid.l_g_h"),
        "must be at most 100 pu",
    ),
    // Malformed TOML and wrong types.
    bad(
        "malformed-toml.toml",
        Syntax,
        None,
        "TOML parse error at line 3",
    ),
    bad(
        "wrong-type.toml",
        Syntax,
        None,
        "invalid type: string \"three\", expected f64",
    ),
    // Missing fields.
    bad(
        "missing-run-table.toml",
        Syntax,
        None,
        "missing field `run`",
    ),
    bad(
        "missing-run-field.toml",
        Syntax,
        None,
        "missing field `computation_delay_periods`",
    ),
    bad(
        "missing-converter-field.toml",
        Invalid,
        Some("converter.s_base_va"),
        "missing",
    ),
    bad(
        "missing-converter-file.toml",
        Invalid,
        Some("converter.file"),
        "cannot read the file",
    ),
    // Unknown fields and names.
    bad(
        "unknown-top-level-field.toml",
        Syntax,
        None,
        "unknown field `durations_s`",
    ),
    bad(
        "unknown-converter-field.toml",
        Syntax,
        None,
        "unknown field `l_ff_pu`",
    ),
    bad(
        "unknown-event-field.toml",
        Syntax,
        None,
        "unknown field `phase_jmp_deg`",
    ),
    bad(
        "unknown-va-design.toml",
        Syntax,
        None,
        "unknown variant `magic`",
    ),
    // Impossible values.
    bad(
        "negative-filter-inductance.toml",
        Invalid,
        Some("converter.l_f_pu"),
        "must be positive",
    ),
    bad(
        "feedforward-above-nyquist.toml",
        Invalid,
        Some("converter.f_ff_hz"),
        "Nyquist",
    ),
    bad(
        "current-loop-too-fast.toml",
        Invalid,
        Some("converter.f_ireg_hz"),
        "too fast for the sampling rate",
    ),
    bad(
        "dc-link-outside-window.toml",
        Invalid,
        Some("converter.v_dc_v"),
        "outside the controller's dc-link window",
    ),
    bad(
        "negative-duration.toml",
        Invalid,
        Some("run.duration_s"),
        "must be a positive finite time",
    ),
    bad(
        "computation-delay-2.toml",
        Invalid,
        Some("run.computation_delay_periods"),
        "not supported",
    ),
    bad(
        "power-reference-out-of-range.toml",
        Invalid,
        Some("operating_point.p_r_pu"),
        "must lie in [-2, 2]",
    ),
    bad(
        "ramp-longer-than-run.toml",
        Invalid,
        Some("operating_point.ramp_s"),
        "not shorter than the run",
    ),
    bad(
        "negative-scr.toml",
        Invalid,
        Some("grid.scr"),
        "must be positive",
    ),
    bad(
        "negative-sensor-noise.toml",
        Invalid,
        Some("sensors.noise_i_a"),
        "must not be negative",
    ),
    bad(
        "event-does-nothing.toml",
        Invalid,
        Some("events[0].t_s"),
        "the event does nothing",
    ),
    bad(
        "ramp-without-duration.toml",
        Invalid,
        Some("events[0].ramp_duration_s"),
        "missing",
    ),
    bad(
        "event-feedforward-above-nyquist.toml",
        Invalid,
        Some("events[0].f_ff_hz"),
        "Nyquist",
    ),
    // Event times outside the run.
    bad(
        "event-after-the-end.toml",
        Invalid,
        Some("events[0].t_s"),
        "outside the run",
    ),
    bad(
        "event-before-the-start.toml",
        Invalid,
        Some("events[0].t_s"),
        "outside the run",
    ),
    ScenarioCase {
        file: "events/scr18-phase-jump-plus20.toml",
        args: &["--duration", "1.5"],
        kind: Invalid,
        field: Some("events[0].t_s"),
        reason: "outside the run",
        in_file: None,
    },
    // Errors in included files name that file.
    ScenarioCase {
        in_file: Some("layers/bad-resistance-converter.toml"),
        ..bad(
            "error-in-included-file.toml",
            Invalid,
            Some("r_f_pu"),
            "must be positive",
        )
    },
    ScenarioCase {
        in_file: Some("layers/cycle-converter.toml"),
        ..bad("include-cycle.toml", Invalid, Some("file"), "include cycle")
    },
    ScenarioCase {
        in_file: Some("../../../params/grids/table-i-scr2.toml"),
        ..bad(
            "grid-scr-and-inductance.toml",
            Invalid,
            Some("scr"),
            "not both",
        )
    },
    // No file at all.
    bad("no-such-file.toml", Io, None, "cannot read the file"),
];

impl ScenarioCase {
    fn path(&self) -> PathBuf {
        if self.args.is_empty() {
            workspace::fixture(&format!("bad-scenarios/{}", self.file))
        } else {
            workspace::scenario(self.file)
        }
    }

    /// The file the message must name.
    fn error_file(&self) -> PathBuf {
        match self.in_file {
            Some(f) => workspace::fixture("bad-scenarios").join(f),
            None => self.path(),
        }
    }

    /// The loader, as the CLI calls it.
    fn load(&self) -> Result<Scenario, ScenarioError> {
        let s = Scenario::load(self.path())?;
        match self.args {
            ["--duration", d] => s.with_duration(d.parse().unwrap_or(f64::NAN)),
            _ => Ok(s),
        }
    }
}

/// Same file, however the path is spelled (`a/b/../c` and `a/c`).
fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    }
}

fn check_scenario_case(case: &ScenarioCase, bin: &Path, out_dir: &Path, r: &mut RowResult) {
    let flag = |b: bool| f64::from(u8::from(b));
    // The library.
    match case.load() {
        Ok(_) => r.error = Some("the loader accepted it".into()),
        Err(e) => {
            r.note(format!("loader: {e}"));
            r.check(
                format!("loader: kind {:?}", case.kind),
                flag(e.kind == case.kind),
                Bound::Equal(1.0),
                "",
            );
            r.check(
                format!(
                    "loader: names the file {}",
                    workspace::display(&case.error_file())
                ),
                flag(same_file(&e.file, &case.error_file())),
                Bound::Equal(1.0),
                "",
            );
            if let Some(field) = case.field {
                r.check(
                    format!("loader: names the field `{field}`"),
                    flag(e.field.as_deref() == Some(field)),
                    Bound::Equal(1.0),
                    "",
                );
            }
            r.check(
                format!("loader: reason contains {:?}", case.reason),
                flag(e.reason.contains(case.reason)),
                Bound::Equal(1.0),
                "",
            );
        }
    }
    // The CLI.
    let out = Command::new(bin)
        .arg("run")
        .arg(case.path())
        .args(case.args)
        .arg("--json")
        .arg("--out")
        .arg(out_dir)
        .output();
    match out {
        Err(e) => r.error = Some(format!("cannot run {}: {e}", bin.display())),
        Ok(o) => {
            let stderr = String::from_utf8_lossy(&o.stderr);
            r.check(
                "CLI: exit status (2 = bad input)",
                f64::from(o.status.code().unwrap_or(-1)),
                Bound::Equal(2.0),
                "",
            );
            r.check(
                "CLI: nothing on stdout",
                o.stdout.len() as f64,
                Bound::Equal(0.0),
                "bytes",
            );
            let file_name = case.error_file();
            let file_name = file_name
                .file_name()
                .map(|f| f.to_string_lossy().into_owned())
                .unwrap_or_default();
            let mut says = vec![
                ("error: ".to_owned(), "starts with"),
                (file_name, "names the file"),
                (case.reason.to_owned(), "gives the reason"),
            ];
            if let Some(field) = case.field {
                says.push((format!("`{field}`"), "names the field"));
            }
            for (text, what) in says {
                let present = if what == "starts with" {
                    stderr.starts_with(&text)
                } else {
                    stderr.contains(&text)
                };
                r.check(
                    format!("CLI: stderr {what} {text:?}"),
                    flag(present),
                    Bound::Equal(1.0),
                    "",
                );
            }
        }
    }
}

#[test]
fn every_bad_scenario_file_is_refused_with_file_field_and_reason() {
    let bin = match workspace::plant_sim_binary() {
        Ok(b) => b,
        Err(e) => panic!("the plant-sim binary: {e}"),
    };
    let out_dir =
        std::env::temp_dir().join(format!("hil-tests-bad-scenarios-{}", std::process::id()));
    let results: Vec<RowResult> = SCENARIO_CASES
        .iter()
        .map(|case| {
            let mut r = RowResult::new(case.file, format!("{:?}", case.kind));
            check_scenario_case(case, &bin, &out_dir, &mut r);
            r
        })
        .collect();
    let _ = std::fs::remove_dir_all(&out_dir);
    assert_all_passed("bad scenario files", &results);
}
