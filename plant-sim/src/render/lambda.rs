//! `lambda_min` figures (the passivity index against frequency).

use super::*;

// ----- lambda_min --------------------------------------------------------------

pub(super) struct LambdaPainter<'a> {
    pub(super) fig: &'a Figure,
    pub(super) plot: &'a LambdaPlot,
}

pub(super) const LAMBDA_PLOT_PX: u32 = 700;

pub(super) fn lambda_entries(plot: &LambdaPlot, panel: &crate::figures::LambdaPanel) -> Vec<Entry> {
    if let Colouring::FeedforwardMap { .. } = plot.colouring {
        return Vec::new();
    }
    panel
        .series
        .iter()
        .map(|s| Entry {
            label: s.label.clone(),
            style: Some(style_of(s.curve, s.va, s.f_ff_hz, plot.colouring)),
        })
        .chain(panel.markers.first().map(|_| Entry {
            label: "grid anti-resonance in dq".into(),
            style: Some(Style {
                colour: GUIDE,
                width: 2,
                dash: Line::DashDot,
                marker: false,
            }),
        }))
        .collect()
}

impl LambdaPainter<'_> {
    pub(super) fn rows_of<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
    ) -> Vec<Vec<Vec<usize>>> {
        self.plot
            .panels
            .iter()
            .map(|p| legend_rows(area, &lambda_entries(self.plot, p), W_NARROW as i32 - 120))
            .collect()
    }
    pub(super) fn head_height(&self, rows: usize) -> u32 {
        let bar = matches!(self.plot.colouring, Colouring::FeedforwardMap { .. });
        PANEL_TITLE_PX
            + rows.max(1) as u32 * LEGEND_ROW_PX
            + 12
            + if bar { BAR_EXTRA_PX } else { 0 }
    }
    pub(super) fn panel_height(&self, rows: usize) -> u32 {
        self.head_height(rows) + LAMBDA_PLOT_PX
    }
}

pub(super) fn lambda_range(plot: &LambdaPlot) -> (f64, f64) {
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    let (f0, f1) = plot.f_range_hz;
    for p in &plot.panels {
        for s in &p.series {
            for &(f, l) in &s.points {
                if l.is_finite() && f >= f0 && f <= f1 {
                    lo = lo.min(l);
                    hi = hi.max(l);
                }
            }
        }
    }
    let pad = 0.08 * (hi - lo).max(1e-3);
    (lo - pad, hi + pad)
}

/// A dash-dot vertical line at `x` over `[y0, y1]` (linear y).
pub(super) fn dash_dot<DB: DrawingBackend, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    x: f64,
    (y0, y1): (f64, f64),
    px_height: i32,
) -> Result<(), PlotError>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let per_px = (y1 - y0) / px_height.max(1) as f64;
    let pattern = [(22.0, true), (9.0, false), (4.0, true), (9.0, false)];
    let mut y = y0;
    let mut k = 0;
    let st = GUIDE.stroke_width(3);
    while y < y1 {
        let (len, on) = pattern[k % 4];
        let y_end = (y + len * per_px).min(y1);
        if on {
            chart
                .draw_series(std::iter::once(PathElement::new([(x, y), (x, y_end)], st)))
                .map_err(err)?;
        }
        y = y_end;
        k += 1;
    }
    Ok(())
}

impl Painter for LambdaPainter<'_> {
    fn size(&self) -> (u32, u32) {
        let rows = scratch_rows(|a| self.rows_of(a));
        let h: u32 = rows.iter().map(|r| self.panel_height(r.len())).sum();
        (W_NARROW, TITLE_PX + h + 20)
    }

    fn paint<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        root.fill(&WHITE).map_err(err)?;
        draw_title(root, &self.fig.title)?;
        let rows = self.rows_of(root);
        let (_, mut rest) = root.split_vertically(TITLE_PX);
        let (f0, f1) = self.plot.f_range_hz;
        let (fb, fl) = log_ticks(f0, f1);
        let (y0, y1) = lambda_range(self.plot);
        let yt = linear_ticks(y0, y1, 6);
        for (panel, prow) in self.plot.panels.iter().zip(&rows) {
            let (area, below) = rest.split_vertically(self.panel_height(prow.len()));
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
            let entries = lambda_entries(self.plot, panel);
            let legend_y = PANEL_TITLE_PX as i32 + LEGEND_ROW_PX as i32 / 2;
            let mut x0 = 150;
            if let Colouring::FeedforwardMap { f_min_hz, f_max_hz } = self.plot.colouring {
                x0 = draw_colour_bar(&head, (150, legend_y), f_min_hz, f_max_hz)?;
            }
            draw_legend(&head, &entries, prow, (x0, legend_y))?;
            let mut chart = ChartBuilder::on(&body)
                .margin_top(AXIS_HEADER_PX)
                .margin_right(40)
                .margin_left(10)
                .margin_bottom(6)
                .x_label_area_size(96)
                .y_label_area_size(120)
                .build_cartesian_2d(
                    (f0..f1)
                        .log_scale()
                        .with_key_points(fb.clone())
                        .with_light_points(fl.clone()),
                    Lin::new(y0, y1, yt.clone(), Vec::new()),
                )
                .map_err(err)?;
            chart
                .configure_mesh()
                .light_line_style(LIGHT_LINE)
                .bold_line_style(BOLD_LINE)
                .label_style(font(TICK_FONT))
                .axis_desc_style(font(LABEL_FONT))
                .x_label_formatter(&|v: &f64| log_label(*v))
                .y_label_formatter(&|v: &f64| tick(*v))
                .x_desc("f [Hz]")
                .draw()
                .map_err(err)?;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    [(f0, 0.0), (f1, 0.0)],
                    GUIDE.stroke_width(2),
                )))
                .map_err(err)?;
            let (xr, yr) = chart.plotting_area().get_pixel_range();
            let px_h = yr.end - yr.start;
            for (f, _) in &panel.markers {
                dash_dot(&mut chart, *f, (y0, y1), px_h)?;
            }
            let clip = Clip {
                x: (f0, f1),
                y: (y0, y1),
                x_log: true,
                y_log: false,
            };
            // Slow feedforward first (drawn wider), so that coinciding
            // curves (the IMC's) both show.
            let mut order: Vec<&crate::figures::LambdaSeries> = panel.series.iter().collect();
            order.sort_by_key(|s| s.f_ff_hz.is_some_and(|f| f >= FAST_FF_HZ));
            for s in order {
                let st = style_of(s.curve, s.va, s.f_ff_hz, self.plot.colouring);
                draw_line(&mut chart, &s.points, &st, &clip)?;
            }
            let (bx, by) = body.get_base_pixel();
            for (f, label) in &panel.markers {
                let c = chart.backend_coord(&(*f, y1));
                draw_rich(
                    &body,
                    label,
                    (c.0 - bx + 10, c.1 - by + 24),
                    TICK_FONT - 4,
                    false,
                    GUIDE,
                )?;
            }
            draw_rich(
                &body,
                "λ_{min} [pu]",
                (xr.start - bx + 8, yr.start - by - 30),
                LABEL_FONT,
                false,
                BLACK,
            )?;
        }
        Ok(())
    }
}
