//! The converter layer: `params/converters/*.toml` resolved into a
//! validated `Params<f64>` (its fields generated from
//! `gfm_firmware::params_schema!`) and the dc-link voltage.

use super::layers::{read_layer, resolve_layers, Namer};
use super::spec::{ConverterSpec, FfHz, NegativeInfiniteFfHz, VaName};
use super::ScenarioError;
use gfm_firmware::{Design, Feedforward, Params, VaDesign};
use std::convert::Infallible;
use std::fmt;
use std::path::Path;

/// Reads a converter file alone (with the files it is laid over): the
/// controller parameters and the dc-link voltage \[V\], validated.
pub fn load_converter(path: impl AsRef<Path>) -> Result<(Params<f64>, f64), ScenarioError> {
    let path = path.as_ref();
    let (params, _, v_dc_v) = resolve_converter(read_layer(path)?, path, "", "file")?;
    Ok((params, v_dc_v))
}

/// The converter layer `spec` of `path` (its `section`, `""` for a
/// converter file, whose `file_key` names the file below) laid over the
/// files it names, resolved and validated: the parameters, their design and
/// the dc-link voltage \[V\].
pub(super) fn resolve_converter(
    spec: ConverterSpec,
    path: &Path,
    section: &'static str,
    file_key: &str,
) -> Result<(Params<f64>, Design<f64>, f64), ScenarioError> {
    let (conv, origin) = resolve_layers(spec, path, file_key, 0)?;
    let namer = Namer {
        scenario: path,
        section,
        origin: &origin,
    };
    let params = converter_params(&conv, &namer)?;
    let design = params.design().map_err(|e| namer.param_error(&e))?;
    let v_dc_v = conv.v_dc_v.ok_or_else(|| namer.missing("v_dc_v"))?;
    check_v_dc(v_dc_v, &design, &namer)?;
    Ok((params, design, v_dc_v))
}

fn check_v_dc(v_dc_v: f64, design: &Design<f64>, namer: &Namer<'_>) -> Result<(), ScenarioError> {
    let (lo, hi) = (design.limits.v_dc_min_v, design.limits.v_dc_max_v);
    if v_dc_v.is_finite() && v_dc_v >= lo && v_dc_v <= hi {
        Ok(())
    } else {
        Err(namer.err(
            "v_dc_v",
            format!(
                "{v_dc_v} V is outside the controller's dc-link window [{lo}, {hi}] V \
                 (v_dc_min_pu, v_dc_max_pu times the peak phase base voltage): it would trip at once"
            ),
        ))
    }
}

macro_rules! converter_params {
    (() $({ $(#[$doc:meta])* $field:ident $toml:ident $kind:ident $param:tt })*) => {
        /// The controller parameters of a resolved converter layer: every
        /// field must be set somewhere in the layers.
        fn converter_params(
            c: &ConverterSpec,
            n: &Namer<'_>,
        ) -> Result<Params<f64>, ScenarioError> {
            Ok(Params {
                $($field: spec_value(c.$toml, n, stringify!($toml))?,)*
            })
        }
    };
}

gfm_firmware::params_schema!(converter_params);

/// A value as a converter file gives it, and what [`Params`] holds.
trait SpecValue: Copy {
    type Value;
    /// Why a value that parses is refused.
    type Error: fmt::Display;
    /// The value, or why it is refused.
    fn value(self) -> Result<Self::Value, Self::Error>;
}

/// The kinds that hold their value as written.
macro_rules! as_written {
    ($($t:ty),*) => {$(
        impl SpecValue for $t {
            type Value = $t;
            type Error = Infallible;
            fn value(self) -> Result<$t, Infallible> {
                Ok(self)
            }
        }
    )*};
}

as_written!(f64, u32, bool);

impl SpecValue for FfHz {
    type Value = Feedforward<f64>;
    type Error = NegativeInfiniteFfHz;
    fn value(self) -> Result<Feedforward<f64>, NegativeInfiniteFfHz> {
        self.feedforward()
    }
}

impl SpecValue for VaName {
    type Value = VaDesign;
    type Error = Infallible;
    fn value(self) -> Result<VaDesign, Infallible> {
        Ok(match self {
            VaName::Conventional => VaDesign::Conventional,
            VaName::Imc => VaDesign::Imc,
        })
    }
}

/// Field `name` of a converter layer, which must be set.
fn spec_value<S: SpecValue>(
    v: Option<S>,
    n: &Namer<'_>,
    name: &str,
) -> Result<S::Value, ScenarioError> {
    v.ok_or_else(|| n.missing(name))?
        .value()
        .map_err(|r| n.err(name, r.to_string()))
}
