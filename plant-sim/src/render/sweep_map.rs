//! The stability map of a sweep ([`crate::sweep::map::StabilityMap`]):
//! one panel per facet, cells coloured on viridis, the stable/unstable
//! boundary black, a colour bar at the right.

use super::*;
use crate::sweep::map::StabilityMap;

struct MapPainter<'a> {
    map: &'a StabilityMap,
}

const MAP_PANEL_PX: u32 = 1100;
const MAP_BAR_PX: u32 = 260;
const MAP_HEIGHT_PX: u32 = 1000;

/// Draws a sweep's stability map (cells coloured by their value on viridis,
/// failed cases grey, the stable/unstable boundary of the eigenvalue verdict
/// drawn black between cells, a colour bar at the right) as PNG or SVG by
/// the extension of `path`.
pub fn draw_map(map: &StabilityMap, path: &Path) -> Result<(), PlotError> {
    render(path, &MapPainter { map })
}

/// Cell edges on one axis, in the axis' own scale (log10 where logarithmic):
/// midway between neighbouring values, the outer ones mirrored.
fn cell_edges(v: &[f64], log: bool) -> Vec<f64> {
    let t: Vec<f64> = v.iter().map(|x| if log { x.log10() } else { *x }).collect();
    let half = |a: f64, b: f64| 0.5 * (a + b);
    let mut e = Vec::with_capacity(t.len() + 1);
    let first_step = if t.len() > 1 { t[1] - t[0] } else { 1.0 };
    let last_step = if t.len() > 1 {
        t[t.len() - 1] - t[t.len() - 2]
    } else {
        1.0
    };
    e.push(t[0] - 0.5 * first_step);
    for w in t.windows(2) {
        e.push(half(w[0], w[1]));
    }
    e.push(t[t.len() - 1] + 0.5 * last_step);
    e
}

/// A tick label of a map axis at `v` (its log10 on a log axis): decades as
/// such, other values to three significant digits.
fn map_tick(v: f64, log: bool) -> String {
    if !log {
        return tick(v);
    }
    let x = 10f64.powf(v);
    if (v - v.round()).abs() < 1e-9 {
        decade_label(x)
    } else {
        let digits = (2 - x.log10().floor() as i32).max(0) as usize;
        tick(format!("{x:.digits$}").parse().unwrap_or(x))
    }
}

impl Painter for MapPainter<'_> {
    fn size(&self) -> (u32, u32) {
        (
            MAP_PANEL_PX * self.map.panels.len().max(1) as u32 + MAP_BAR_PX,
            MAP_HEIGHT_PX + TITLE_PX,
        )
    }

    fn paint<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let m = self.map;
        root.fill(&WHITE).map_err(err)?;
        let (title, body) = root.split_vertically(TITLE_PX);
        draw_title(&title, &m.title)?;
        let values = m
            .panels
            .iter()
            .flat_map(|p| p.cells.iter().flatten().flatten().map(|c| c.0))
            .filter(|z| z.is_finite());
        let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), z| {
            (a.min(z), b.max(z))
        });
        let (lo, hi) = if lo < hi {
            (lo, hi)
        } else {
            (lo - 0.5, lo + 0.5)
        };
        let (panels, bar) = body.split_horizontally(MAP_PANEL_PX * m.panels.len().max(1) as u32);
        let areas = panels.split_evenly((1, m.panels.len().max(1)));
        let grey = RGBColor(200, 200, 200);
        for (p, area) in m.panels.iter().zip(&areas) {
            let xe = cell_edges(&p.xs, m.x_log);
            let ye = cell_edges(&p.ys, m.y_log);
            let (x0, x1) = (xe[0], xe[xe.len() - 1]);
            let (y0, y1) = (ye[0], ye[ye.len() - 1]);
            let mut chart = ChartBuilder::on(area)
                .caption(&p.title, font(PANEL_FONT))
                .margin(24)
                .x_label_area_size(110)
                .y_label_area_size(150)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(err)?;
            let fmt_x = |v: &f64| map_tick(*v, m.x_log);
            let fmt_y = |v: &f64| map_tick(*v, m.y_log);
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc(m.x_label.as_str())
                .y_desc(m.y_label.as_str())
                .x_label_formatter(&fmt_x)
                .y_label_formatter(&fmt_y)
                .label_style(font(TICK_FONT))
                .axis_desc_style(font(LABEL_FONT))
                .draw()
                .map_err(err)?;
            for (iy, row) in p.cells.iter().enumerate() {
                for (ix, c) in row.iter().enumerate() {
                    let colour = match c {
                        Some((z, _)) if z.is_finite() => viridis((z - lo) / (hi - lo)),
                        _ => grey,
                    };
                    chart
                        .draw_series(std::iter::once(Rectangle::new(
                            [(xe[ix], ye[iy]), (xe[ix + 1], ye[iy + 1])],
                            colour.filled(),
                        )))
                        .map_err(err)?;
                }
            }
            // The boundary: the edges between a stable and an unstable cell.
            let stable = |ix: usize, iy: usize| p.cells[iy][ix].map(|c| c.1);
            let mut edges = Vec::new();
            for iy in 0..p.ys.len() {
                for ix in 0..p.xs.len() {
                    let here = stable(ix, iy);
                    if ix + 1 < p.xs.len() {
                        if let (Some(a), Some(b)) = (here, stable(ix + 1, iy)) {
                            if a != b {
                                edges.push([(xe[ix + 1], ye[iy]), (xe[ix + 1], ye[iy + 1])]);
                            }
                        }
                    }
                    if iy + 1 < p.ys.len() {
                        if let (Some(a), Some(b)) = (here, stable(ix, iy + 1)) {
                            if a != b {
                                edges.push([(xe[ix], ye[iy + 1]), (xe[ix + 1], ye[iy + 1])]);
                            }
                        }
                    }
                }
            }
            chart
                .draw_series(
                    edges
                        .into_iter()
                        .map(|e| PathElement::new(e.to_vec(), BLACK.stroke_width(5))),
                )
                .map_err(err)?;
        }
        // Colour bar.
        let (bw, bh) = bar.dim_in_pixel();
        let (top, bottom) = (80i32, bh as i32 - 140);
        let x = 40i32;
        let n = (bottom - top).max(1);
        for k in 0..n {
            let t = 1.0 - k as f64 / (n - 1).max(1) as f64;
            bar.draw(&Rectangle::new(
                [(x, top + k), (x + 44, top + k + 1)],
                viridis(t).filled(),
            ))
            .map_err(err)?;
        }
        let st = font(TICK_FONT - 4)
            .color(&BLACK)
            .pos(Pos::new(HPos::Left, VPos::Center));
        for v in linear_ticks(lo, hi, 6) {
            let py = top + ((hi - v) / (hi - lo) * (n - 1) as f64).round() as i32;
            bar.draw(&PathElement::new(
                [(x + 44, py), (x + 54, py)],
                BLACK.stroke_width(2),
            ))
            .map_err(err)?;
            bar.draw_text(&tick(v), &st, (x + 60, py)).map_err(err)?;
        }
        let label = font(LABEL_FONT - 6)
            .color(&BLACK)
            .pos(Pos::new(HPos::Left, VPos::Top));
        bar.draw_text(&m.z_label, &label, (10, 20)).map_err(err)?;
        let note = font(TICK_FONT - 8)
            .color(&BLACK)
            .pos(Pos::new(HPos::Left, VPos::Top));
        bar.draw_text("black: stable |", &note, (10, bottom + 30))
            .map_err(err)?;
        bar.draw_text("unstable boundary", &note, (10, bottom + 60))
            .map_err(err)?;
        let _ = bw;
        Ok(())
    }
}
