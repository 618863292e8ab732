//! The stability map of a two-axis sweep, as data: per panel (one per value
//! of the facet axis, e.g. conventional beside IMC) a grid of cells over the
//! two swept axes, each with its colour value (`max |z|` of the eigenvalues,
//! or the Nyquist distance to `-1`) and its eigenvalue verdict, from which
//! the figure draws the stable/unstable boundary. `render::draw_map`
//! renders it.

use super::{Cell, MapSpec, Spec, Table};

/// One panel: cells on the grid `xs` x `ys`.
#[derive(Clone, Debug, PartialEq)]
pub struct MapPanel {
    /// Its title (the facet value, or empty).
    pub title: String,
    /// Distinct x values, ascending.
    pub xs: Vec<f64>,
    /// Distinct y values, ascending.
    pub ys: Vec<f64>,
    /// `cells[iy][ix]`: the colour value and whether the case is stable
    /// (eigenvalues); `None` where the case failed or is absent.
    pub cells: Vec<Vec<Option<(f64, bool)>>>,
}

/// A stability map.
#[derive(Clone, Debug, PartialEq)]
pub struct StabilityMap {
    /// Title above the panels.
    pub title: String,
    /// The x axis key.
    pub x_label: String,
    /// The y axis key.
    pub y_label: String,
    /// Log scale on x.
    pub x_log: bool,
    /// Log scale on y.
    pub y_log: bool,
    /// What the colour shows.
    pub z_label: String,
    /// The panels, in facet order.
    pub panels: Vec<MapPanel>,
}

fn number(c: &Cell) -> Option<f64> {
    match c {
        Cell::Float(x) => Some(*x),
        Cell::Int(i) => Some(*i as f64),
        _ => None,
    }
}

fn text(c: &Cell) -> String {
    match c {
        Cell::Text(s) => s.clone(),
        Cell::Float(x) => format!("{x}"),
        Cell::Int(i) => format!("{i}"),
        Cell::Bool(b) => format!("{b}"),
        Cell::Null => String::new(),
    }
}

/// The map `m` of the sweep `spec` from its result `table`; `None` when a
/// column it needs is missing or not numeric.
pub fn stability_map(spec: &Spec, m: &MapSpec, table: &Table) -> Option<StabilityMap> {
    let (cx, cy, cz) = (
        table.column(&m.x)?,
        table.column(&m.y)?,
        table.column(&m.z)?,
    );
    let cs = table.column("eigen_stable")?;
    let cf = m.facet.as_ref().and_then(|f| table.column(f));
    let mut facets: Vec<String> = Vec::new();
    for r in &table.rows {
        let f = cf.map(|c| text(&r[c])).unwrap_or_default();
        if !facets.contains(&f) {
            facets.push(f);
        }
    }
    let sorted = |c: usize| {
        let mut v: Vec<f64> = table.rows.iter().filter_map(|r| number(&r[c])).collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    };
    let (xs, ys) = (sorted(cx), sorted(cy));
    if xs.is_empty() || ys.is_empty() {
        return None;
    }
    let panels = facets
        .into_iter()
        .map(|f| {
            let mut cells = vec![vec![None; xs.len()]; ys.len()];
            for r in &table.rows {
                if cf.is_some_and(|c| text(&r[c]) != f) {
                    continue;
                }
                let (Some(x), Some(y)) = (number(&r[cx]), number(&r[cy])) else {
                    continue;
                };
                let (ix, iy) = (
                    xs.iter().position(|v| *v == x),
                    ys.iter().position(|v| *v == y),
                );
                if let (Some(ix), Some(iy), Some(z), Cell::Bool(st)) =
                    (ix, iy, number(&r[cz]), &r[cs])
                {
                    cells[iy][ix] = Some((z, *st));
                }
            }
            MapPanel {
                title: m
                    .facet
                    .as_ref()
                    .map_or(String::new(), |k| format!("{k} = {f}")),
                xs: xs.clone(),
                ys: ys.clone(),
                cells,
            }
        })
        .collect();
    let log_of = |key: &str| spec.axes.iter().any(|a| a.key == key && a.log);
    Some(StabilityMap {
        title: if spec.description.is_empty() {
            format!("{}: stability map", spec.name)
        } else {
            spec.description.clone()
        },
        x_label: m.x.clone(),
        y_label: m.y.clone(),
        x_log: log_of(&m.x),
        y_log: log_of(&m.y),
        z_label: m.z.clone(),
        panels,
    })
}
