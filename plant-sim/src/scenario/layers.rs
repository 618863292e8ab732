//! Layers: a converter or grid table laid over the files it names
//! (`file = ...`), field by field, remembering which file gave each field
//! so that an error names the file the user must edit.

use super::spec::{ConverterSpec, GridSpec, Layer};
use super::{ScenarioError, ScenarioErrorKind};
use gfm_firmware::ParamError;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// How deep `file = ...` layers may nest (a guard against include cycles).
const MAX_LAYERS: usize = 8;

/// Which file each field came from.
pub(super) type Origin = HashMap<&'static str, PathBuf>;

pub(super) fn read_layer<L: Layer>(path: &Path) -> Result<L, ScenarioError> {
    let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::io(path, &e))?;
    toml::from_str(&text).map_err(|e| ScenarioError::syntax(path, &e))
}

/// Lays `top` (from `top_file`) over the chain of files it names.
pub(super) fn resolve_layers<L: Layer + Overlay>(
    top: L,
    top_file: &Path,
    field: &str,
    depth: usize,
) -> Result<(L, Origin), ScenarioError> {
    let Some(name) = top.file().map(str::to_owned) else {
        let mut origin = Origin::new();
        top.record_origin(top_file, &mut origin);
        return Ok((top, origin));
    };
    if depth >= MAX_LAYERS {
        return Err(ScenarioError::invalid(
            top_file,
            field,
            format!("more than {MAX_LAYERS} nested `file` layers (an include cycle?)"),
        ));
    }
    let base_path = top_file.parent().unwrap_or(Path::new("")).join(&name);
    let base: L = read_layer(&base_path).map_err(|e| {
        if e.kind == ScenarioErrorKind::Io {
            ScenarioError::invalid(
                top_file,
                field,
                format!("{}: {}", base_path.display(), e.reason),
            )
        } else {
            e
        }
    })?;
    let (base, mut origin) = resolve_layers(base, &base_path, "file", depth + 1)?;
    top.record_origin(top_file, &mut origin);
    Ok((top.over(base), origin))
}

/// Field-wise "this layer, else the one below".
pub(super) trait Overlay: Sized {
    fn over(self, base: Self) -> Self;
    fn record_origin(&self, file: &Path, origin: &mut Origin);
}

macro_rules! overlay {
    ($ty:ty { $($f:ident),* $(,)? }) => {
        impl Overlay for $ty {
            fn over(self, base: Self) -> Self {
                Self { file: None, $($f: self.$f.or(base.$f)),* }
            }
            fn record_origin(&self, file: &Path, origin: &mut Origin) {
                $(if self.$f.is_some() { origin.insert(stringify!($f), file.to_owned()); })*
            }
        }
    };
}

macro_rules! converter_overlay {
    (() $({ $(#[$doc:meta])* $field:ident $toml:ident $kind:ident $param:tt })*) => {
        overlay!(ConverterSpec { description, $($toml,)* v_dc_v });
    };
}

gfm_firmware::params_schema!(converter_overlay);

overlay!(GridSpec {
    description,
    v_ll_rms_v,
    f_hz,
    phase_deg,
    l_g_h,
    scr,
    r_g_ohm,
    r_over_x,
    c_g_f,
    c_g_pu,
});

/// Names a field for an error: `section.field` when it was set in the
/// scenario itself, `field` when set in an included file.
pub(super) struct Namer<'a> {
    pub(super) scenario: &'a Path,
    pub(super) section: &'static str,
    pub(super) origin: &'a Origin,
}

impl Namer<'_> {
    pub(super) fn file(&self, field: &str) -> PathBuf {
        self.origin
            .get(field)
            .cloned()
            .unwrap_or_else(|| self.scenario.to_owned())
    }

    pub(super) fn err(&self, field: &str, reason: impl Into<String>) -> ScenarioError {
        let file = self.file(field);
        let name = if file == self.scenario && !self.section.is_empty() {
            format!("{}.{field}", self.section)
        } else {
            field.to_owned()
        };
        ScenarioError::invalid(&file, name, reason)
    }

    pub(super) fn missing(&self, field: &str) -> ScenarioError {
        let files: Vec<String> = {
            let mut v: Vec<&PathBuf> = self.origin.values().collect();
            v.sort();
            v.dedup();
            v.iter().map(|p| p.display().to_string()).collect()
        };
        let (name, place) = if self.section.is_empty() {
            (field.to_owned(), "this file".to_owned())
        } else {
            (
                format!("{}.{field}", self.section),
                format!("the [{}] table", self.section),
            )
        };
        ScenarioError::invalid(
            self.scenario,
            name,
            format!(
                "missing: set it in {place} or in a file it names (read: {})",
                if files.is_empty() {
                    "none".to_owned()
                } else {
                    files.join(", ")
                }
            ),
        )
    }

    pub(super) fn param_error(&self, e: &ParamError) -> ScenarioError {
        self.err(e.param.name(), e.to_string())
    }
}
