//! `set={"grid.scr": 10, ...}` -> the library's [`Override`]s: the key path
//! is parsed by [`Override::parse`] (the CLI's `--set`), the value taken
//! from the Python object with its type (so `"true"` stays a string and
//! `True` a boolean).

use crate::errors::Raise;
use plant_sim::scenario::Override;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyFloat, PyInt, PyList, PyString, PyTuple};
use toml::Value;

/// The overrides, in order.
pub fn from_python(py: Python<'_>, set: &[(String, Bound<'_, PyAny>)]) -> PyResult<Vec<Override>> {
    set.iter()
        .map(|(key, v)| {
            let mut o = Override::parse(&format!("{key}=0")).raise(py)?;
            o.value = value(key, v)?;
            Ok(o)
        })
        .collect()
}

fn value(key: &str, v: &Bound<'_, PyAny>) -> PyResult<Value> {
    if v.is_instance_of::<PyBool>() {
        Ok(Value::Boolean(v.extract()?))
    } else if v.is_instance_of::<PyInt>() {
        Ok(Value::Integer(v.extract()?))
    } else if v.is_instance_of::<PyFloat>() {
        Ok(Value::Float(v.extract()?))
    } else if v.is_instance_of::<PyString>() {
        Ok(Value::String(v.extract()?))
    } else if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: Vec<Bound<'_, PyAny>> = v.try_iter()?.collect::<PyResult<_>>()?;
        Ok(Value::Array(
            items
                .iter()
                .map(|x| value(key, x))
                .collect::<PyResult<_>>()?,
        ))
    } else if let Ok(i) = v.call_method0("__index__").and_then(|i| i.extract::<i64>()) {
        // numpy integers
        Ok(Value::Integer(i))
    } else if let Ok(x) = v.call_method0("__float__").and_then(|x| x.extract::<f64>()) {
        // numpy floats and other real numbers
        Ok(Value::Float(x))
    } else {
        Err(PyTypeError::new_err(format!(
            "set[{key:?}]: a bool, int, float, str or list, not {}",
            v.get_type().name()?
        )))
    }
}
