//! `gfm_va.Controller`: the firmware's `Controller<f32>`, the code that runs
//! on the Cortex-M4F. Inputs are rounded to `f32` as the MCU's ADC scaling
//! would hand them over (round to nearest, as numpy's `float32`); outputs are
//! the `f32` results widened to Python floats, exactly.

use crate::errors::{Raise, Raised};
use gfm_firmware::{Complex, Feedforward, Measurements, Params, Status, Supervisor};
use plant_sim::engine::StatusCode;
use plant_sim::scenario::{load_converter, Scenario};
use pyo3::prelude::*;
use pyo3::types::{PyComplex, PyDict};
use std::path::PathBuf;

/// The grid-forming controller of the firmware (`f32`).
///
/// `Controller(path)` builds it from a converter file
/// (`params/converters/table-i.toml`), `Controller.from_scenario(path,
/// set=None)` from a scenario's converter. It starts disabled: call
/// `enable()` (or `start()`, which synchronises its PLL first), then
/// `tick(i_abc, v_abc, v_dc)` once per control period `ts_s`.
#[pyclass(module = "gfm_va")]
pub struct Controller {
    inner: gfm_firmware::Controller<f32>,
    /// The dc-link voltage of the file \[V\].
    #[pyo3(get)]
    v_dc_v: f64,
    /// The control period \[s\].
    #[pyo3(get)]
    ts_s: f64,
    /// The file it was built from.
    #[pyo3(get)]
    file: String,
}

/// One tick's outputs.
#[pyclass(module = "gfm_va", frozen, get_all)]
pub struct TickOutput {
    /// Duty cycles of the three legs, in [0, 1].
    duty: (f64, f64, f64),
    /// Whether the PWM should switch (False: gates blocked).
    gates_enabled: bool,
    /// The dq converter-voltage reference e_r [V] (controller frame).
    e_ref_dq_v: (f64, f64),
    /// The status: `running`, `limiting_current`, `fault_overcurrent`, ...
    /// (the names of the CSV's status column).
    status: String,
}

#[pymethods]
impl TickOutput {
    fn __repr__(&self) -> String {
        format!(
            "TickOutput(duty={:?}, gates_enabled={}, e_ref_dq_v={:?}, status={:?})",
            self.duty,
            if self.gates_enabled { "True" } else { "False" },
            self.e_ref_dq_v,
            self.status
        )
    }
}

fn build(
    py: Python<'_>,
    params: &Params<f64>,
    v_dc_v: f64,
    file: &std::path::Path,
) -> PyResult<Controller> {
    let inner = gfm_firmware::Controller::new(&Params::<f32>::from_f64(params))
        .map_err(|e| Raised::param(Some(file), &e).into_pyerr(py))?;
    Ok(Controller {
        ts_s: 1.0 / params.f_s_hz,
        inner,
        v_dc_v,
        file: file.display().to_string(),
    })
}

fn complex(py: Python<'_>, z: Complex<f32>) -> Bound<'_, PyComplex> {
    PyComplex::from_doubles(py, f64::from(z.re), f64::from(z.im))
}

fn triple(name: &str, v: [f64; 3]) -> PyResult<[f32; 3]> {
    if v.len() == 3 {
        Ok(v.map(|x| x as f32))
    } else {
        Err(pyo3::exceptions::PyValueError::new_err(format!(
            "{name}: three phases"
        )))
    }
}

#[pymethods]
impl Controller {
    #[new]
    fn new(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let (params, v_dc_v) = load_converter(&path).raise(py)?;
        build(py, &params, v_dc_v, &path)
    }

    /// The controller of a scenario's converter, with `set` overrides by key
    /// path (`{"converter.f_ff_hz": 1500}`).
    #[staticmethod]
    #[pyo3(signature = (path, set=None))]
    fn from_scenario(
        py: Python<'_>,
        path: PathBuf,
        set: Option<Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let pairs: Vec<(String, Bound<'_, PyAny>)> = match &set {
            Some(d) => d
                .iter()
                .map(|(k, v)| Ok((k.str()?.to_string(), v)))
                .collect::<PyResult<_>>()?,
            None => Vec::new(),
        };
        let sets = crate::overrides::from_python(py, &pairs)?;
        let s = Scenario::load_with(&path, &sets).raise(py)?;
        build(py, &s.converter, s.v_dc_v, &path)
    }

    /// One control period: phase currents [A], PCC phase voltages [V],
    /// dc-link voltage [V] (each rounded to f32). Never raises for bad
    /// measurements: a non-finite or absurd one trips the controller
    /// (status `fault_...`, duties 0.5, gates off).
    fn tick(&mut self, i_abc: [f64; 3], v_abc: [f64; 3], v_dc: f64) -> PyResult<TickOutput> {
        let m = Measurements {
            i_abc_a: triple("i_abc", i_abc)?,
            v_abc_v: triple("v_abc", v_abc)?,
            v_dc_v: v_dc as f32,
        };
        let out = self.inner.tick(&m);
        let [a, b, c] = out.duty.map(f64::from);
        Ok(TickOutput {
            duty: (a, b, c),
            gates_enabled: out.gates_enabled,
            e_ref_dq_v: (f64::from(out.e_ref_dq_v.re), f64::from(out.e_ref_dq_v.im)),
            status: StatusCode::from_status(out.status).name().to_owned(),
        })
    }

    /// Enables the controller at once (no PLL synchronisation).
    fn enable(&mut self) {
        self.inner.enable();
    }

    /// Starts it: the PLL locks onto the PCC voltage, then it enables.
    fn start(&mut self) {
        self.inner.start();
    }

    /// Disables it (outputs safe, gates off).
    fn disable(&mut self) {
        self.inner.disable();
    }

    /// Clears a latched fault and every state; disabled afterwards.
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// The power references P_r, Q_r [pu], reached through the ramp.
    /// Raises ParamError (field `p_r_pu` / `q_r_pu`) for a refused value.
    fn set_power_references(&mut self, py: Python<'_>, p_r_pu: f64, q_r_pu: f64) -> PyResult<()> {
        let file = PathBuf::from(&self.file);
        self.inner
            .set_power_references(p_r_pu as f32, q_r_pu as f32)
            .map_err(|e| Raised::param(Some(&file), &e).into_pyerr(py))
    }

    /// The feedforward cut-off f_ff [Hz] (0: off, inf: unfiltered), changed
    /// bumplessly (the filter keeps its state). Raises ParamError (field
    /// `f_ff_hz`) at or above f_s/2.
    fn set_feedforward(&mut self, py: Python<'_>, f_ff_hz: f64) -> PyResult<()> {
        let file = PathBuf::from(&self.file);
        self.inner
            .set_feedforward(Feedforward::from_f_ff_hz(f_ff_hz as f32))
            .map_err(|e| Raised::param(Some(&file), &e).into_pyerr(py))
    }

    /// The references set last (P_r, Q_r) [pu].
    #[getter]
    fn power_references(&self) -> (f64, f64) {
        let (p, q) = self.inner.power_references();
        (f64::from(p), f64::from(q))
    }

    /// The supervisor's mode: `disabled`, `synchronising`, `running`,
    /// `waiting` or `latched`.
    #[getter]
    fn supervisor(&self) -> &'static str {
        match self.inner.supervisor() {
            Supervisor::Disabled => "disabled",
            Supervisor::Synchronising => "synchronising",
            Supervisor::Running => "running",
            Supervisor::Waiting { .. } => "waiting",
            Supervisor::Latched { .. } => "latched",
        }
    }

    /// The latched or pending fault's status name (`fault_overcurrent`,
    /// ...), or None.
    #[getter]
    fn fault(&self) -> Option<&'static str> {
        self.inner
            .fault()
            .map(|f| StatusCode::from_status(Status::Fault(f)).name())
    }

    /// The last tick's internal signals: `theta_rad`, `omega_rad_s`, `e_pu`,
    /// `p_pu`, `q_pu` (floats) and `i_dq_a`, `v_dq_v`, `i_ref_dq_a`,
    /// `i_va_dq_a` (complex, d + jq).
    #[getter]
    fn telemetry<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let t = self.inner.telemetry();
        let d = PyDict::new(py);
        d.set_item("theta_rad", f64::from(t.theta_rad))?;
        d.set_item("omega_rad_s", f64::from(t.omega_rad_s))?;
        d.set_item("e_pu", f64::from(t.e_pu))?;
        d.set_item("p_pu", f64::from(t.p_pu))?;
        d.set_item("q_pu", f64::from(t.q_pu))?;
        d.set_item("i_dq_a", complex(py, t.i_dq_a))?;
        d.set_item("v_dq_v", complex(py, t.v_dq_v))?;
        d.set_item("i_ref_dq_a", complex(py, t.i_ref_dq_a))?;
        d.set_item("i_va_dq_a", complex(py, t.i_va_dq_a))?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "Controller({:?}, supervisor={:?})",
            self.file,
            self.supervisor()
        )
    }
}
