//! Scope figures: phase currents and voltages of a run, as on the lab scope.

use super::*;

// ----- scope -------------------------------------------------------------------

pub(super) struct ScopePainter<'a> {
    pub(super) fig: &'a Figure,
    pub(super) runs: &'a [ScopeRun],
}

pub(super) const SCOPE_I_PX: u32 = 400;
pub(super) const SCOPE_V_PX: u32 = 470;
/// Share of the width for the whole run (the rest is the zoom).
pub(super) const SCOPE_WHOLE_SHARE: f64 = 0.64;

/// `(t, min, max)` of `x` at `px` column centres over `[t0, t1]`, each over
/// the window `t -+ window_s/2` (a fundamental period: the envelope of a
/// 50 Hz wave, not the wave).
pub(super) fn envelope(
    t: &[f64],
    x: &[f64],
    (t0, t1): (f64, f64),
    px: usize,
    window_s: f64,
) -> Vec<(f64, f64, f64)> {
    let n = t.len().min(x.len());
    let px = px.max(1);
    let dt = (t1 - t0) / px as f64;
    let half = 0.5 * window_s.max(dt);
    let mut out = Vec::with_capacity(px);
    let mut start = 0;
    for b in 0..px {
        let tc = t0 + (b as f64 + 0.5) * dt;
        while start < n && t[start] < tc - half {
            start += 1;
        }
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let mut k = start;
        while k < n && t[k] <= tc + half {
            if x[k].is_finite() {
                lo = lo.min(x[k]);
                hi = hi.max(x[k]);
            }
            k += 1;
        }
        if lo <= hi {
            out.push((tc, lo, hi));
        }
    }
    out
}

pub(super) fn scope_entries(run: &ScopeRun) -> Vec<Entry> {
    let mut e: Vec<Entry> = ["phase a", "phase b", "phase c"]
        .iter()
        .zip(PHASES)
        .map(|(l, c)| Entry {
            label: (*l).into(),
            style: Some(Style {
                colour: c,
                width: 3,
                dash: Line::Solid,
                marker: false,
            }),
        })
        .collect();
    e.push(Entry {
        label: format!(
            "left: the run (envelope of phase a), right: {}–{} s",
            tick(run.zoom_s.0),
            tick(run.zoom_s.1)
        ),
        style: None,
    });
    for (k, (t, l)) in run.events.iter().enumerate() {
        e.push(Entry {
            label: format!(
                "{}{} s: {}",
                if k == 0 { "events (dashed): " } else { "" },
                tick(*t),
                l.replace("->", "→")
            ),
            style: None,
        });
    }
    e
}

impl ScopePainter<'_> {
    pub(super) fn rows_of<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
    ) -> Vec<Vec<Vec<usize>>> {
        self.runs
            .iter()
            .map(|r| legend_rows(area, &scope_entries(r), W_WIDE as i32 - 200))
            .collect()
    }
    pub(super) fn run_height(rows: usize) -> u32 {
        PANEL_TITLE_PX + rows.max(1) as u32 * LEGEND_ROW_PX + 10 + SCOPE_I_PX + SCOPE_V_PX
    }
}

impl Painter for ScopePainter<'_> {
    fn size(&self) -> (u32, u32) {
        let rows = scratch_rows(|a| self.rows_of(a));
        let h: u32 = rows.iter().map(|r| Self::run_height(r.len())).sum();
        (W_WIDE, TITLE_PX + h + 20)
    }

    fn paint<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        root.fill(&WHITE).map_err(err)?;
        draw_title(root, &self.fig.title)?;
        let all_rows = self.rows_of(root);
        let (_, mut rest) = root.split_vertically(TITLE_PX);
        for (run, rows) in self.runs.iter().zip(&all_rows) {
            let (area, below) = rest.split_vertically(Self::run_height(rows.len()));
            rest = below;
            let (head, body) = area
                .split_vertically(PANEL_TITLE_PX + rows.len().max(1) as u32 * LEGEND_ROW_PX + 10);
            draw_rich(
                &head,
                &run.title,
                (30, PANEL_TITLE_PX as i32 / 2 + 6),
                PANEL_FONT,
                true,
                BLACK,
            )?;
            let entries = scope_entries(run);
            draw_legend(
                &head,
                &entries,
                rows,
                (150, PANEL_TITLE_PX as i32 + LEGEND_ROW_PX as i32 / 2),
            )?;
            let (whole, zoom) = body.split_horizontally((W_WIDE as f64 * SCOPE_WHOLE_SHARE) as i32);
            let t_first = run.t_s.first().copied().unwrap_or(0.0);
            let t_last = run.t_s.last().copied().unwrap_or(1.0);
            for (is_zoom, col) in [(false, &whole), (true, &zoom)] {
                let (t0, t1) = if is_zoom {
                    run.zoom_s
                } else {
                    (t_first, t_last)
                };
                let (ia, va) = col.split_vertically(SCOPE_I_PX);
                for (is_i, a) in [(true, &ia), (false, &va)] {
                    let data: Vec<Vec<f64>> = (0..3)
                        .map(|p| {
                            if is_i {
                                run.i_abc_a.iter().map(|x| x[p]).collect()
                            } else {
                                run.v_abc_v.iter().map(|x| x[p]).collect()
                            }
                        })
                        .collect();
                    // The same amplitude scale in the run and its zoom.
                    let m = data
                        .iter()
                        .flatten()
                        .filter(|v| v.is_finite())
                        .fold(0.0f64, |a, b| a.max(b.abs()))
                        .max(1e-9)
                        * 1.08;
                    let mut chart = ChartBuilder::on(a)
                        .margin_top(AXIS_HEADER_PX)
                        .margin_right(40)
                        .margin_left(10)
                        .margin_bottom(6)
                        .x_label_area_size(if is_i { 14 } else { 96 })
                        .y_label_area_size(if is_zoom { 40 } else { 130 })
                        .build_cartesian_2d(
                            Lin::new(
                                t0,
                                t1,
                                linear_ticks(t0, t1, if is_zoom { 4 } else { 10 }),
                                Vec::new(),
                            ),
                            Lin::new(-m, m, linear_ticks(-m, m, 6), Vec::new()),
                        )
                        .map_err(err)?;
                    let fmt = |v: &f64| tick(*v);
                    let no_fmt = |_: &f64| String::new();
                    let mut mesh = chart.configure_mesh();
                    mesh.light_line_style(LIGHT_LINE)
                        .bold_line_style(BOLD_LINE)
                        .label_style(font(TICK_FONT))
                        .axis_desc_style(font(LABEL_FONT));
                    if is_zoom {
                        mesh.y_label_formatter(&no_fmt);
                    } else {
                        mesh.y_label_formatter(&fmt);
                    }
                    if is_i {
                        mesh.x_label_formatter(&no_fmt);
                    } else {
                        mesh.x_label_formatter(&fmt).x_desc("t [s]");
                    }
                    mesh.draw().map_err(err)?;
                    if !is_zoom {
                        // Where the zoom is.
                        chart
                            .draw_series(std::iter::once(Rectangle::new(
                                [(run.zoom_s.0, -m), (run.zoom_s.1, m)],
                                RGBColor(255, 236, 200).filled(),
                            )))
                            .map_err(err)?;
                    }
                    for (t, _) in &run.events {
                        if *t >= t0 && *t <= t1 {
                            chart
                                .draw_series(DashedLineSeries::new(
                                    [(*t, -m), (*t, m)],
                                    12,
                                    8,
                                    GUIDE.stroke_width(2),
                                ))
                                .map_err(err)?;
                        }
                    }
                    let (xr, yr) = chart.plotting_area().get_pixel_range();
                    if is_zoom {
                        for (p, x) in data.iter().enumerate() {
                            let pts: Vec<(f64, f64)> = run
                                .t_s
                                .iter()
                                .zip(x)
                                .filter(|(t, _)| **t >= t0 && **t <= t1)
                                .map(|(t, v)| (*t, *v))
                                .collect();
                            chart
                                .draw_series(LineSeries::new(pts, PHASES[p].stroke_width(3)))
                                .map_err(err)?;
                        }
                    } else {
                        let env = envelope(
                            &run.t_s,
                            &data[0],
                            (t0, t1),
                            (xr.end - xr.start).max(1) as usize,
                            run.period_s,
                        );
                        let poly: Vec<(f64, f64)> = env
                            .iter()
                            .map(|(t, _, hi)| (*t, *hi))
                            .chain(env.iter().rev().map(|(t, lo, _)| (*t, *lo)))
                            .collect();
                        chart
                            .draw_series(std::iter::once(Polygon::new(poly, PHASES[0].filled())))
                            .map_err(err)?;
                    }
                    let (bx, by) = a.get_base_pixel();
                    let header = match (is_i, is_zoom) {
                        (true, false) => "i_{a} [A]",
                        (false, false) => "v_{a} [V]",
                        (true, true) => "i_{abc}",
                        (false, true) => "v_{abc}",
                    };
                    draw_rich(
                        a,
                        header,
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
