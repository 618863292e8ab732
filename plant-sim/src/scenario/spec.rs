//! What the TOML files say, before any checking: one `serde` struct per file
//! kind, every field optional where a layer may leave it to another, unknown
//! fields refused (`deny_unknown_fields`).
//!
//! The resolved, validated forms are in the parent module.

use serde::de::{self, Deserializer, MapAccess, Visitor};
use serde::Deserialize;

use std::fmt;

/// `f_ff_hz` as written: a number (`0` = no feedforward), or `inf`
/// (the TOML float literal) or the string `"inf"` (unfiltered).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FfHz(pub f64);

impl<'de> Deserialize<'de> for FfHz {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = FfHz;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a cut-off frequency in Hz, 0 (no feedforward) or inf (unfiltered)")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<FfHz, E> {
                Ok(FfHz(v))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<FfHz, E> {
                Ok(FfHz(v as f64))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<FfHz, E> {
                Ok(FfHz(v as f64))
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<FfHz, E> {
                match v.trim().to_ascii_lowercase().as_str() {
                    "inf" | "+inf" | "infinity" => Ok(FfHz(f64::INFINITY)),
                    _ => Err(E::invalid_value(de::Unexpected::Str(v), &self)),
                }
            }
        }
        d.deserialize_any(V)
    }
}

impl FfHz {
    /// The paper's single number: `0` off, `inf` unfiltered, else a
    /// low-pass (whose range `Params::check_feedforward` checks).
    pub fn feedforward(self) -> Result<gfm_firmware::Feedforward<f64>, NegativeInfiniteFfHz> {
        if self.0 == f64::NEG_INFINITY {
            Err(NegativeInfiniteFfHz)
        } else {
            Ok(gfm_firmware::Feedforward::from_f_ff_hz(self.0))
        }
    }
}

/// `f_ff_hz = -inf`: no feedforward the single number can mean.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NegativeInfiniteFfHz;

impl fmt::Display for NegativeInfiniteFfHz {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("-inf Hz: must be 0 (off), a positive cut-off below f_s/2, or inf (unfiltered)")
    }
}

impl std::error::Error for NegativeInfiniteFfHz {}

/// The virtual-admittance design, as written.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VaName {
    /// `G_va = Y_v` (eq. Gvreg_conv).
    Conventional,
    /// Internal-model-control design (eq. Gvreg_prop).
    Imc,
}

/// The TOML type of each kind of `gfm_firmware::params_schema!` field.
#[allow(non_camel_case_types)]
pub mod kind {
    pub type real = f64;
    pub type count = u32;
    pub type flag = bool;
    pub type feedforward = super::FfHz;
    pub type va = super::VaName;
}

macro_rules! converter_spec {
    (() $({ $(#[$doc:meta])* $field:ident $toml:ident $kind:ident $param:tt })*) => {
        /// A converter-and-control file (`params/converters/*.toml`), or the
        /// `\[converter\]` table of a scenario that overrides one: every field of
        /// `gfm_firmware::Params` (named as by `Param::name`, so `f_ff_hz` for the
        /// feedforward), plus the dc-link voltage `v_dc_v`. `file` names a file
        /// this layer is laid over (relative to the file that says it).
        #[derive(Clone, Debug, Default, PartialEq, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct ConverterSpec {
            pub file: Option<String>,
            pub description: Option<String>,
            $($(#[$doc])* pub $toml: Option<kind::$kind>,)*
            /// Dc-link voltage \[V\] (an ideal source).
            pub v_dc_v: Option<f64>,
        }
    };
}

gfm_firmware::params_schema!(converter_spec);

/// A grid impedance, given either in SI or against the converter's bases.
/// Each quantity one way only: `l_g_h` or `scr` (inductive:
/// `X_g = Z_base / SCR`, as the paper's SCR 18 -> 282 mH), `r_g_ohm` or
/// `r_over_x` (`R_g = r_over_x * X_g`), `c_g_f` or `c_g_pu`
/// (`omega_base C_g Z_base`; `0` or absent = no capacitor).
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImpedanceSpec {
    pub l_g_h: Option<f64>,
    pub scr: Option<f64>,
    pub r_g_ohm: Option<f64>,
    pub r_over_x: Option<f64>,
    pub c_g_f: Option<f64>,
    pub c_g_pu: Option<f64>,
}

/// A grid file (`params/grids/*.toml`) or the `\[grid\]` table of a scenario.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridSpec {
    pub file: Option<String>,
    pub description: Option<String>,
    pub v_ll_rms_v: Option<f64>,
    pub f_hz: Option<f64>,
    pub phase_deg: Option<f64>,
    pub l_g_h: Option<f64>,
    pub scr: Option<f64>,
    pub r_g_ohm: Option<f64>,
    pub r_over_x: Option<f64>,
    pub c_g_f: Option<f64>,
    pub c_g_pu: Option<f64>,
}

impl GridSpec {
    /// Unsets `field` if it is one of the impedance quantities (an override
    /// gave it in the other unit).
    pub fn clear(&mut self, field: &str) {
        let f = match field {
            "l_g_h" => &mut self.l_g_h,
            "scr" => &mut self.scr,
            "r_g_ohm" => &mut self.r_g_ohm,
            "r_over_x" => &mut self.r_over_x,
            "c_g_f" => &mut self.c_g_f,
            "c_g_pu" => &mut self.c_g_pu,
            _ => return,
        };
        *f = None;
    }

    pub fn impedance(&self) -> ImpedanceSpec {
        ImpedanceSpec {
            l_g_h: self.l_g_h,
            scr: self.scr,
            r_g_ohm: self.r_g_ohm,
            r_over_x: self.r_over_x,
            c_g_f: self.c_g_f,
            c_g_pu: self.c_g_pu,
        }
    }
}

/// A layer that may name a file it is laid over.
pub trait Layer: Default + for<'de> Deserialize<'de> {
    /// The file this layer is laid over, if any.
    fn file(&self) -> Option<&str>;
}

impl Layer for ConverterSpec {
    fn file(&self) -> Option<&str> {
        self.file.as_deref()
    }
}

impl Layer for GridSpec {
    fn file(&self) -> Option<&str> {
        self.file.as_deref()
    }
}

/// `converter = "path.toml"` or a `\[converter\]` table (with an optional
/// `file` and overrides): both give a `L`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FileOrTable<L>(pub L);

impl<'de, L: Layer + FileOnly> Deserialize<'de> for FileOrTable<L> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<L>(std::marker::PhantomData<L>);
        impl<'de, L: Layer + FileOnly> Visitor<'de> for V<L> {
            type Value = FileOrTable<L>;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a file name or a table")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Self::Value, E> {
                Ok(FileOrTable(L::file_only(v.to_owned())))
            }
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Self::Value, A::Error> {
                L::deserialize(de::value::MapAccessDeserializer::new(map)).map(FileOrTable)
            }
        }
        d.deserialize_any(V(std::marker::PhantomData))
    }
}

/// Builds a layer that only names a file.
pub trait FileOnly {
    fn file_only(file: String) -> Self;
}

impl FileOnly for ConverterSpec {
    fn file_only(file: String) -> Self {
        Self {
            file: Some(file),
            ..Self::default()
        }
    }
}

impl FileOnly for GridSpec {
    fn file_only(file: String) -> Self {
        Self {
            file: Some(file),
            ..Self::default()
        }
    }
}

/// `\[run\]`.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    pub duration_s: f64,
    pub computation_delay_periods: u32,
}

/// `\[operating_point\]`.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OperatingPointSpec {
    pub p_r_pu: f64,
    pub q_r_pu: f64,
    pub ramp_s: f64,
}

/// `\[analysis\]`.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnalysisSpec {
    pub settle_s: f64,
    pub floor_pu: f64,
}

/// `\[sensors\]` (all optional: ideal sensors).
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorSpec {
    pub noise_i_a: Option<f64>,
    pub noise_v_v: Option<f64>,
    pub gain_i: Option<[f64; 3]>,
    pub gain_v: Option<[f64; 3]>,
    pub offset_i_a: Option<[f64; 3]>,
    pub offset_v_v: Option<[f64; 3]>,
    pub seed: Option<u64>,
}

/// One `[\[events\]]` entry: a time and one or more actions.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EventSpec {
    pub t_s: f64,
    pub label: Option<String>,
    pub f_ff_hz: Option<FfHz>,
    pub p_r_pu: Option<f64>,
    pub q_r_pu: Option<f64>,
    pub v_grid_pu: Option<f64>,
    pub v_grid_ll_rms_v: Option<f64>,
    pub v_grid_abc_pu: Option<[f64; 3]>,
    pub v_grid_abc_deg: Option<[f64; 3]>,
    pub phase_jump_deg: Option<f64>,
    pub f_grid_hz: Option<f64>,
    pub rocof_hz_s: Option<f64>,
    pub ramp_duration_s: Option<f64>,
    pub l_g_h: Option<f64>,
    pub scr: Option<f64>,
    pub r_g_ohm: Option<f64>,
    pub r_over_x: Option<f64>,
    pub c_g_f: Option<f64>,
    pub c_g_pu: Option<f64>,
    pub v_dc_v: Option<f64>,
    pub v_dc_pu: Option<f64>,
    pub sensor_nan: Option<String>,
    #[serde(default)]
    pub reset_enable: bool,
}

impl EventSpec {
    pub fn impedance(&self) -> ImpedanceSpec {
        ImpedanceSpec {
            l_g_h: self.l_g_h,
            scr: self.scr,
            r_g_ohm: self.r_g_ohm,
            r_over_x: self.r_over_x,
            c_g_f: self.c_g_f,
            c_g_pu: self.c_g_pu,
        }
    }
}

/// `topology` in `[network]`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TopologyName {
    /// The L filter (the grid's `C_g` at the PCC).
    #[default]
    L,
    /// The LCL filter.
    Lcl,
}

/// `[network]`: the topology and, for the LCL filter, each quantity in SI
/// or in per unit on the converter's bases (`c_f_pu = omega_base C_f
/// Z_base`, `r_d_pu = R_d / Z_base`, `l_fg_pu = omega_base L_fg / Z_base`,
/// `r_fg_pu = R_fg / Z_base`), one way each.
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkSpec {
    pub topology: Option<TopologyName>,
    pub c_f_f: Option<f64>,
    pub c_f_pu: Option<f64>,
    pub r_d_ohm: Option<f64>,
    pub r_d_pu: Option<f64>,
    pub l_fg_h: Option<f64>,
    pub l_fg_pu: Option<f64>,
    pub r_fg_ohm: Option<f64>,
    pub r_fg_pu: Option<f64>,
}

/// A scenario file (`params/scenarios/*.toml`).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSpec {
    pub description: Option<String>,
    pub converter: FileOrTable<ConverterSpec>,
    pub grid: FileOrTable<GridSpec>,
    /// The network between the converter-side inductor and the grid
    /// (`[network]`, `topology = "l"` (default) or `"lcl"` with its fields).
    #[serde(default)]
    pub network: NetworkSpec,
    pub run: RunSpec,
    pub operating_point: OperatingPointSpec,
    pub analysis: AnalysisSpec,
    pub sensors: Option<SensorSpec>,
    #[serde(default)]
    pub events: Vec<EventSpec>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn f_ff_accepts_numbers_inf_and_the_string_inf() {
        #[derive(Deserialize)]
        struct W {
            f: FfHz,
        }
        let get = |s: &str| toml::from_str::<W>(s).map(|w| w.f.0);
        assert_eq!(get("f = 50").unwrap(), 50.0);
        assert_eq!(get("f = 1500.5").unwrap(), 1500.5);
        assert_eq!(get("f = inf").unwrap(), f64::INFINITY);
        assert_eq!(get("f = \"inf\"").unwrap(), f64::INFINITY);
        assert!(get("f = \"fast\"").is_err());
    }

    #[test]
    fn a_layer_is_a_file_name_or_a_table() {
        #[derive(Deserialize)]
        struct W {
            converter: FileOrTable<ConverterSpec>,
        }
        let w: W = toml::from_str("converter = \"a.toml\"").unwrap();
        assert_eq!(w.converter.0.file.as_deref(), Some("a.toml"));
        let w: W = toml::from_str("[converter]\nfile = \"a.toml\"\nva = \"conventional\"").unwrap();
        assert_eq!(w.converter.0.va, Some(VaName::Conventional));
        let e = toml::from_str::<W>("[converter]\nl_ff_pu = 1")
            .err()
            .unwrap();
        assert!(e.to_string().contains("unknown field `l_ff_pu`"), "{e}");
    }
}
