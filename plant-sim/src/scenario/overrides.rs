//! `KEY=VALUE` overrides of a scenario, addressed by the key path the
//! errors use: `converter.f_ff_hz`, `grid.scr`, `grid.c_g_pu`,
//! `operating_point.p_r_pu`, `run.duration_s`, `events[1].t_s`.
//!
//! An override is written into the scenario's own TOML before it is
//! resolved, as if the user had edited the file: `grid = "../grids/x.toml"`
//! becomes `grid = { file = "../grids/x.toml", scr = 10 }`, and the result is
//! validated exactly as a file is, with the same errors naming the same
//! fields. A quantity that can be given in either of two units (`l_g_h` or
//! `scr`, `r_g_ohm` or `r_over_x`, `c_g_f` or `c_g_pu`, `v_grid_pu` or
//! `v_grid_ll_rms_v`) may be overridden in the other unit: the override
//! replaces the alternative, wherever in the layers it was set.
//!
//! The value is read as a TOML value (`1500`, `1e-6`, `true`, `[1, 0, 0]`,
//! `"imc"`); anything that is not one is taken as a string (`va=imc`,
//! `f_ff_hz=inf`).
//!
//! ```
//! use plant_sim::scenario::{Override, Scenario};
//! let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../params/scenarios/sim-imc-ff50.toml");
//! let sets = [Override::parse("grid.scr=10").unwrap(), Override::parse("converter.f_ff_hz=1500").unwrap()];
//! let s = Scenario::load_with(path, &sets).unwrap();
//! assert_eq!(s.converter.feedforward.f_ff_hz(), 1500.0);
//! ```

use std::fmt;
use toml::{Table, Value};

/// Fields that give the same quantity in two units: setting one removes
/// the other.
const ALTERNATIVES: [(&str, &str); 8] = [
    ("l_g_h", "scr"),
    ("r_g_ohm", "r_over_x"),
    ("c_g_f", "c_g_pu"),
    ("v_grid_pu", "v_grid_ll_rms_v"),
    ("c_f_f", "c_f_pu"),
    ("r_d_ohm", "r_d_pu"),
    ("l_fg_h", "l_fg_pu"),
    ("r_fg_ohm", "r_fg_pu"),
];

/// The other unit of `field`, if it has one.
pub(crate) fn alternative(field: &str) -> Option<&'static str> {
    ALTERNATIVES.iter().find_map(|&(a, b)| {
        if a == field {
            Some(b)
        } else if b == field {
            Some(a)
        } else {
            None
        }
    })
}

/// One step of a key path.
#[derive(Clone, Debug, PartialEq)]
pub enum KeyStep {
    /// A table key.
    Key(String),
    /// An array index (0-based, as in the errors' `events[1]`).
    Index(usize),
}

/// One `KEY=VALUE`.
#[derive(Clone, Debug, PartialEq)]
pub struct Override {
    /// The key path as written (`events[1].t_s`).
    pub key: String,
    /// The path, step by step.
    pub path: Vec<KeyStep>,
    /// The value.
    pub value: Value,
}

/// A malformed `KEY=VALUE`.
#[derive(Clone, Debug, PartialEq)]
pub struct OverrideError {
    /// What was given.
    pub given: String,
    /// Why it is refused.
    pub reason: String,
}

impl fmt::Display for OverrideError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "`{}`: {}", self.given, self.reason)
    }
}

impl std::error::Error for OverrideError {}

impl Override {
    /// Parses `KEY=VALUE` (see the [module docs](self)).
    pub fn parse(s: &str) -> Result<Self, OverrideError> {
        let err = |reason: &str| OverrideError {
            given: s.to_owned(),
            reason: reason.to_owned(),
        };
        let (key, value) = s
            .split_once('=')
            .ok_or_else(|| err("expected KEY=VALUE, e.g. grid.scr=10"))?;
        Self::new(key.trim(), parse_value(value.trim())).map_err(|e| OverrideError {
            given: s.into(),
            ..e
        })
    }

    /// The override of `key` (a key path) by `value`.
    pub fn new(key: &str, value: Value) -> Result<Self, OverrideError> {
        Ok(Self {
            key: key.to_owned(),
            path: parse_key(key)?,
            value,
        })
    }
}

/// A TOML value, or else the text as a string.
pub fn parse_value(text: &str) -> Value {
    toml::from_str::<Table>(&format!("v = {text}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| Value::String(text.to_owned()))
}

/// `a.b[2].c` as steps.
pub fn parse_key(key: &str) -> Result<Vec<KeyStep>, OverrideError> {
    let err = |reason: String| OverrideError {
        given: key.to_owned(),
        reason,
    };
    let mut path = Vec::new();
    for part in key.split('.') {
        let (name, mut rest) = part.split_once('[').map_or((part, ""), |(n, r)| (n, r));
        let valid = |c: char| c.is_ascii_alphanumeric() || c == '_';
        if name.is_empty() || !name.chars().all(valid) {
            return Err(err(format!(
                "`{part}` is not a key: expected names such as grid.scr or events[1].t_s"
            )));
        }
        path.push(KeyStep::Key(name.to_owned()));
        while !rest.is_empty() {
            let (index, after) = rest
                .split_once(']')
                .ok_or_else(|| err(format!("`{part}`: unclosed `[`")))?;
            let i = index
                .parse::<usize>()
                .map_err(|_| err(format!("`[{index}]` is not an index (0, 1, ...)")))?;
            path.push(KeyStep::Index(i));
            rest = after.strip_prefix('[').unwrap_or(after);
            if !after.is_empty() && !after.starts_with('[') {
                return Err(err(format!("`{part}`: text after `]`")));
            }
        }
    }
    Ok(path)
}

/// What an applied set of overrides leaves for the resolution: the fields
/// of the converter and grid layers whose alternative was overridden (the
/// alternative must be dropped from every file below too).
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct Applied {
    /// `(section, field)` to clear after the layers are merged.
    pub cleared: Vec<(&'static str, &'static str)>,
}

/// Writes `overrides` into the scenario's TOML `doc`. The error names the
/// override's key path (`given`) and the reason.
pub(crate) fn apply(doc: &mut Table, overrides: &[Override]) -> Result<Applied, OverrideError> {
    let mut applied = Applied::default();
    for o in overrides {
        let fail = |reason: String| OverrideError {
            given: o.key.clone(),
            reason,
        };
        let Some((KeyStep::Key(last), parents)) = o.path.split_last().map(|(l, p)| (l.clone(), p))
        else {
            return Err(fail("the last step must be a field name".into()));
        };
        let mut table = &mut *doc;
        let mut walked = String::new();
        let mut steps = parents.iter().peekable();
        while let Some(step) = steps.next() {
            let KeyStep::Key(name) = step else {
                return Err(fail(format!("`{walked}` is not a list")));
            };
            if !walked.is_empty() {
                walked.push('.');
            }
            walked.push_str(name);
            let entry = table
                .entry(name.clone())
                .or_insert_with(|| Value::Table(Table::new()));
            // A layer given as a file name becomes a table laid over it.
            if let Value::String(file) = entry {
                if matches!(name.as_str(), "converter" | "grid") && table_depth(&walked) == 1 {
                    let mut t = Table::new();
                    t.insert("file".into(), Value::String(std::mem::take(file)));
                    *entry = Value::Table(t);
                }
            }
            let mut node = entry;
            while let Some(KeyStep::Index(i)) = steps.peek() {
                steps.next();
                let Value::Array(items) = node else {
                    return Err(fail(format!("`{walked}` is not a list")));
                };
                let n = items.len();
                node = items.get_mut(*i).ok_or_else(|| {
                    fail(format!(
                        "no `{walked}[{i}]`: the scenario has {n} (numbered from 0)"
                    ))
                })?;
                walked.push_str(&format!("[{i}]"));
            }
            table = match node {
                Value::Table(t) => t,
                _ => return Err(fail(format!("`{walked}` is not a table"))),
            };
        }
        table.insert(last.clone(), o.value.clone());
        if let Some(alt) = alternative(&last) {
            let alt_set = overrides.iter().any(|p| {
                p.path.len() == o.path.len()
                    && p.path[..p.path.len() - 1] == o.path[..o.path.len() - 1]
                    && p.path.last() == Some(&KeyStep::Key(alt.to_owned()))
            });
            if !alt_set {
                table.remove(alt);
                if let [KeyStep::Key(section)] = parents {
                    if let Some(section) = ["converter", "grid"].into_iter().find(|s| s == section)
                    {
                        applied.cleared.push((section, alt));
                    }
                }
            }
        }
    }
    Ok(applied)
}

fn table_depth(walked: &str) -> usize {
    walked.split('.').count()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_paths_parse_into_names_and_indices() {
        assert_eq!(
            parse_key("events[1].t_s").unwrap(),
            vec![
                KeyStep::Key("events".into()),
                KeyStep::Index(1),
                KeyStep::Key("t_s".into())
            ]
        );
        assert_eq!(parse_key("grid.scr").unwrap().len(), 2);
        for bad in [
            "",
            "grid.",
            "events[x].t_s",
            "events[1",
            "a b",
            "events[1]x.t_s",
        ] {
            assert!(parse_key(bad).is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn values_are_toml_or_else_strings() {
        assert_eq!(parse_value("1500"), Value::Integer(1500));
        assert_eq!(parse_value("1e-6"), Value::Float(1e-6));
        assert_eq!(parse_value("true"), Value::Boolean(true));
        assert_eq!(parse_value("imc"), Value::String("imc".into()));
        assert_eq!(parse_value("inf"), Value::Float(f64::INFINITY));
        assert!(Override::parse("grid.scr").is_err());
    }

    #[test]
    fn a_layer_file_name_becomes_a_table_and_the_alternative_unit_is_dropped() {
        let mut doc: Table =
            toml::from_str("grid = \"g.toml\"\n[[events]]\nt_s = 1.0\nv_grid_pu = 0.5\n").unwrap();
        let sets = [
            Override::parse("grid.c_g_pu=0.1").unwrap(),
            Override::parse("events[0].v_grid_ll_rms_v=200").unwrap(),
        ];
        let applied = apply(&mut doc, &sets).unwrap();
        assert_eq!(applied.cleared, vec![("grid", "c_g_f")]);
        let grid = doc["grid"].as_table().unwrap();
        assert_eq!(grid["file"].as_str(), Some("g.toml"));
        assert_eq!(grid["c_g_pu"].as_float(), Some(0.1));
        let ev = doc["events"].as_array().unwrap()[0].as_table().unwrap();
        assert!(!ev.contains_key("v_grid_pu"));
        assert_eq!(ev["v_grid_ll_rms_v"].as_integer(), Some(200));
        let missing = apply(&mut doc, &[Override::parse("events[3].t_s=1").unwrap()]);
        let missing = missing.unwrap_err();
        assert_eq!(missing.given, "events[3].t_s");
        assert!(missing.reason.contains("has 1"), "{missing}");
    }
}
