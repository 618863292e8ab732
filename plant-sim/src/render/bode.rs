//! Bode figures: magnitude and phase of the four dq entries.

use super::*;

// ----- Bode ------------------------------------------------------------------

pub(super) struct BodePainter<'a> {
    pub(super) fig: &'a Figure,
    pub(super) bode: &'a Bode,
}

pub(super) const MAG_ROW_PX: u32 = 500;
pub(super) const PHASE_ROW_PX: u32 = 470;
pub(super) const ENTRY_NAMES: [&str; 4] = ["dd", "dq", "qd", "qq"];

pub(super) fn bode_entries(bode: &Bode, panel: &crate::figures::BodePanel) -> Vec<Entry> {
    let mut out = Vec::new();
    for s in &panel.series {
        if let Colouring::FeedforwardMap { .. } = bode.colouring {
            if !matches!(s.curve, Curve::Target) {
                continue;
            }
        }
        out.push(Entry {
            label: s.label.clone(),
            style: Some(style_of(s.curve, s.va, s.f_ff_hz, bode.colouring)),
        });
    }
    out
}

impl BodePainter<'_> {
    pub(super) fn legend_rows_of<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
    ) -> Vec<Vec<Vec<usize>>> {
        let max_w = W_WIDE as i32 - 200 - if self.has_bar() { 900 } else { 0 };
        self.bode
            .panels
            .iter()
            .map(|p| legend_rows(area, &bode_entries(self.bode, p), max_w))
            .collect()
    }
    pub(super) fn has_bar(&self) -> bool {
        matches!(self.bode.colouring, Colouring::FeedforwardMap { .. })
    }
    pub(super) fn panel_height(&self, rows: usize) -> u32 {
        self.head_height(rows) + MAG_ROW_PX + PHASE_ROW_PX
    }
    pub(super) fn head_height(&self, rows: usize) -> u32 {
        PANEL_TITLE_PX
            + rows.max(1) as u32 * LEGEND_ROW_PX
            + 16
            + if self.has_bar() { BAR_EXTRA_PX } else { 0 }
    }
}

/// Magnitude axis range over every curve and entry of a panel: whole
/// decades, at most five below the largest value.
pub(super) fn magnitude_range(series: &[Series]) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi: f64 = 0.0;
    for s in series {
        for r in &s.rows {
            for v in r.y_pu.iter() {
                let m = v.norm();
                if m.is_finite() && m > 0.0 {
                    lo = lo.min(m);
                    hi = hi.max(m);
                }
            }
        }
    }
    if hi <= 0.0 {
        return (1e-3, 10.0);
    }
    let top = 10f64.powf(hi.log10().ceil());
    let bottom = 10f64.powf(lo.log10().floor()).max(top * 1e-5);
    (
        bottom,
        if top / bottom < 10.0 {
            bottom * 10.0
        } else {
            top
        },
    )
}

pub(super) fn phase_deg(y: Complex64) -> f64 {
    y.arg() * 180.0 / PI
}

/// Phase points with a break (NaN) where the angle wraps.
pub(super) fn phase_points(
    rows: &[crate::admittance::SweepRow],
    e: (usize, usize),
) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(rows.len());
    let mut last: Option<f64> = None;
    for r in rows {
        let p = phase_deg(r.y_pu[e]);
        if let Some(l) = last {
            if (p - l).abs() > 180.0 {
                out.push((r.f_hz, f64::NAN));
            }
        }
        out.push((r.f_hz, p));
        last = Some(p);
    }
    out
}

/// Draws a style's polyline, clipped.
pub(super) fn draw_line<DB: DrawingBackend, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    pts: &[(f64, f64)],
    s: &Style,
    clip: &Clip,
) -> Result<(), PlotError>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    if s.marker {
        let inside: Vec<(f64, f64)> = pts.iter().copied().filter(|p| clip.contains(*p)).collect();
        let r = dot_radius(s);
        chart
            .draw_series(inside.iter().map(|p| Circle::new(*p, r, s.colour.filled())))
            .map_err(err)?;
        chart
            .draw_series(
                inside
                    .iter()
                    .map(|p| Circle::new(*p, r, BLACK.stroke_width(1))),
            )
            .map_err(err)?;
        return Ok(());
    }
    let st = s.colour.stroke_width(s.width);
    for part in clip.polyline(pts) {
        match s.dash {
            Line::Solid => {
                chart.draw_series(LineSeries::new(part, st)).map_err(err)?;
            }
            Line::Dashed | Line::DashDot => {
                chart
                    .draw_series(DashedLineSeries::new(part, 16, 10, st))
                    .map_err(err)?;
            }
        }
    }
    Ok(())
}

impl Painter for BodePainter<'_> {
    fn size(&self) -> (u32, u32) {
        // Legend rows need text metrics; estimate them on a scratch area.
        let rows = scratch_rows(|a| self.legend_rows_of(a));
        let h: u32 = rows.iter().map(|r| self.panel_height(r.len())).sum();
        (W_WIDE, TITLE_PX + h + 20)
    }

    fn paint<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        root.fill(&WHITE).map_err(err)?;
        draw_title(root, &self.fig.title)?;
        let rows = self.legend_rows_of(root);
        let (_, mut rest) = root.split_vertically(TITLE_PX);
        let (f0, f1) = self.bode.f_range_hz;
        let (fb, fl) = log_ticks(f0, f1);
        for (panel, prow) in self.bode.panels.iter().zip(&rows) {
            let h = self.panel_height(prow.len());
            let (area, below) = rest.split_vertically(h);
            rest = below;
            let head_h = self.head_height(prow.len());
            let (head, body) = area.split_vertically(head_h);
            draw_rich(
                &head,
                &panel.title,
                (30, PANEL_TITLE_PX as i32 / 2 + 6),
                PANEL_FONT,
                true,
                BLACK,
            )?;
            let entries = bode_entries(self.bode, panel);
            let mut x0 = 150;
            if let Colouring::FeedforwardMap { f_min_hz, f_max_hz } = self.bode.colouring {
                x0 = draw_colour_bar(
                    &head,
                    (150, PANEL_TITLE_PX as i32 + LEGEND_ROW_PX as i32 / 2),
                    f_min_hz,
                    f_max_hz,
                )?;
            }
            draw_legend(
                &head,
                &entries,
                prow,
                (x0, PANEL_TITLE_PX as i32 + LEGEND_ROW_PX as i32 / 2),
            )?;
            let (mag_row, phase_row) = body.split_vertically(MAG_ROW_PX);
            let (m0, m1) = magnitude_range(&panel.series);
            let (mb, ml) = log_ticks(m0, m1);
            let mags = mag_row.split_evenly((1, 4));
            let phases = phase_row.split_evenly((1, 4));
            for (k, e) in [(0, 0), (0, 1), (1, 0), (1, 1)].into_iter().enumerate() {
                for (is_mag, a) in [(true, &mags[k]), (false, &phases[k])] {
                    let (y0, y1, yb, yl) = if is_mag {
                        (m0, m1, mb.clone(), ml.clone())
                    } else {
                        (
                            -180.0,
                            180.0,
                            vec![-180.0, -90.0, 0.0, 90.0, 180.0],
                            vec![-135.0, -45.0, 45.0, 135.0],
                        )
                    };
                    let mut chart = ChartBuilder::on(a)
                        .margin_top(AXIS_HEADER_PX)
                        .margin_right(34)
                        .margin_left(6)
                        .margin_bottom(6)
                        .x_label_area_size(if is_mag { 14 } else { 96 })
                        .y_label_area_size(112)
                        .build_cartesian_2d(
                            (f0..f1)
                                .log_scale()
                                .with_key_points(fb.clone())
                                .with_light_points(fl.clone()),
                            if is_mag {
                                // Log magnitude: plotted as log10 on a linear
                                // axis with decade labels.
                                Lin::new(
                                    y0.log10(),
                                    y1.log10(),
                                    yb.iter().map(|v| v.log10()).collect(),
                                    yl.iter().map(|v| v.log10()).collect(),
                                )
                            } else {
                                Lin::new(y0, y1, yb.clone(), yl.clone())
                            },
                        )
                        .map_err(err)?;
                    let y_fmt = |v: &f64| {
                        if is_mag {
                            decade_label(10f64.powf(*v))
                        } else {
                            tick(*v)
                        }
                    };
                    let no_fmt = |_: &f64| String::new();
                    let x_fmt = |v: &f64| log_label(*v);
                    let mut mesh = chart.configure_mesh();
                    mesh.light_line_style(LIGHT_LINE)
                        .bold_line_style(BOLD_LINE)
                        .label_style(font(TICK_FONT))
                        .axis_desc_style(font(LABEL_FONT))
                        .y_label_formatter(&y_fmt);
                    if is_mag {
                        mesh.x_label_formatter(&no_fmt);
                    } else {
                        mesh.x_label_formatter(&x_fmt).x_desc("f [Hz]");
                    }
                    mesh.draw().map_err(err)?;
                    let clip = Clip {
                        x: (f0, f1),
                        y: if is_mag {
                            (y0.log10(), y1.log10())
                        } else {
                            (y0, y1)
                        },
                        x_log: true,
                        y_log: false,
                    };
                    // Lines, then the target on top (it coincides with the
                    // IMC's delay-free admittance), then the dots.
                    let mut order: Vec<&Series> = panel.series.iter().collect();
                    order.sort_by_key(|s| match s.curve {
                        Curve::Target => 1,
                        Curve::Simulation { .. } => 2,
                        _ => 0,
                    });
                    for s in order {
                        let st = style_of(s.curve, s.va, s.f_ff_hz, self.bode.colouring);
                        let pts: Vec<(f64, f64)> = if is_mag {
                            s.rows
                                .iter()
                                .map(|r| (r.f_hz, r.y_pu[e].norm().log10()))
                                .collect()
                        } else {
                            phase_points(&s.rows, e)
                        };
                        draw_line(&mut chart, &pts, &st, &clip)?;
                    }
                    let (xr, yr) = chart.plotting_area().get_pixel_range();
                    let (bx, by) = a.get_base_pixel();
                    let header = if is_mag {
                        format!("|Y_{{{}}}| [pu]", ENTRY_NAMES[k])
                    } else {
                        format!("∠Y_{{{}}} [deg]", ENTRY_NAMES[k])
                    };
                    draw_rich(
                        a,
                        &header,
                        (xr.start - bx + 8, yr.start - by - 30),
                        LABEL_FONT,
                        false,
                        BLACK,
                    )?;
                }
            }
        }
        Ok(())
    }
}

/// Runs `f` on a 1x1 scratch bitmap (for text metrics before sizing).
pub(super) fn scratch_rows<T>(f: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> T) -> T {
    register_fonts();
    let mut buf = vec![0u8; 3 * 4 * 4];
    let root = BitMapBackend::with_buffer(&mut buf, (4, 4)).into_drawing_area();
    f(&root)
}
