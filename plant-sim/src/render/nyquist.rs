//! Nyquist figures (the generalized Nyquist curves and the critical point).

use super::*;

// ----- Nyquist -----------------------------------------------------------------

pub(super) struct NyquistPainter<'a> {
    pub(super) fig: &'a Figure,
    pub(super) plot: &'a NyquistPlot,
}

pub(super) const NYQ_PLOT_PX: u32 = 960;

pub(super) fn nyquist_entries(plot: &NyquistPlot) -> Vec<Entry> {
    let mut e = Vec::new();
    for c in &plot.cases {
        e.push(Entry {
            label: format!("{} (N = {})", c.label, c.result.encirclements_cw),
            style: Some(style_of(
                Curve::Outer { tau_d_s: 1.0 },
                Some(c.va),
                Some(c.f_ff_hz),
                Colouring::Design,
            )),
        });
        e.push(Entry {
            label: "z-domain linearisation".into(),
            style: Some(style_of(
                Curve::Simulation { tau_d_s: 1.0 },
                Some(c.va),
                Some(c.f_ff_hz),
                Colouring::Design,
            )),
        });
    }
    e.push(Entry {
        label: "negative frequencies (dashed);  + critical point −1".into(),
        style: None,
    });
    e
}

impl NyquistPainter<'_> {
    pub(super) fn rows_of<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
    ) -> Vec<Vec<usize>> {
        legend_rows(area, &nyquist_entries(self.plot), W_WIDE as i32 - 200)
    }
}

/// Bounding box of all curves, with `-1` and `0`, padded.
pub(super) fn nyquist_bounds(plot: &NyquistPlot) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (-1.2f64, 0.2f64, -0.2f64, 0.2f64);
    for c in &plot.cases {
        for l in c.result.l_m.iter().chain(c.dots.iter().map(|(_, l)| l)) {
            if l.re.is_finite() && l.im.is_finite() {
                x0 = x0.min(l.re);
                x1 = x1.max(l.re);
                y0 = y0.min(-l.im.abs());
                y1 = y1.max(l.im.abs());
            }
        }
    }
    let (px, py) = (0.06 * (x1 - x0), 0.06 * (y1 - y0));
    ((x0 - px, x1 + px), (y0 - py, y1 + py))
}

impl Painter for NyquistPainter<'_> {
    fn size(&self) -> (u32, u32) {
        let rows = scratch_rows(|a| self.rows_of(a)).len() as u32;
        (
            W_WIDE,
            TITLE_PX + PANEL_TITLE_PX + rows * LEGEND_ROW_PX + 20 + NYQ_PLOT_PX + 20,
        )
    }

    fn paint<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        root.fill(&WHITE).map_err(err)?;
        draw_title(root, &self.fig.title)?;
        let rows = self.rows_of(root);
        let entries = nyquist_entries(self.plot);
        let (_, rest) = root.split_vertically(TITLE_PX);
        let head_h = PANEL_TITLE_PX + rows.len() as u32 * LEGEND_ROW_PX + 20;
        let (head, body) = rest.split_vertically(head_h);
        draw_rich(
            &head,
            "L_{m} = det(I + Y_{g}⁻¹ Y_{c}) − 1: (a) whole curve, (b) around −1",
            (30, PANEL_TITLE_PX as i32 / 2 + 6),
            PANEL_FONT,
            true,
            BLACK,
        )?;
        draw_legend(
            &head,
            &entries,
            &rows,
            (150, PANEL_TITLE_PX as i32 + LEGEND_ROW_PX as i32 / 2),
        )?;
        let halves = body.split_evenly((1, 2));
        let h = self.plot.zoom_half_width;
        let views = [
            ("(a)", nyquist_bounds(self.plot)),
            ("(b)", ((-1.0 - h, -1.0 + h), (-h, h))),
        ];
        for (area, (tag, ((x0, x1), (y0, y1)))) in halves.iter().zip(views) {
            let xt = linear_ticks(x0, x1, 6);
            let yt = linear_ticks(y0, y1, 6);
            let mut chart = ChartBuilder::on(area)
                .margin_top(AXIS_HEADER_PX)
                .margin_right(40)
                .margin_left(10)
                .margin_bottom(10)
                .x_label_area_size(96)
                .y_label_area_size(130)
                .build_cartesian_2d(
                    Lin::new(x0, x1, xt, Vec::new()),
                    Lin::new(y0, y1, yt, Vec::new()),
                )
                .map_err(err)?;
            chart
                .configure_mesh()
                .light_line_style(LIGHT_LINE)
                .bold_line_style(BOLD_LINE)
                .label_style(font(TICK_FONT))
                .axis_desc_style(font(LABEL_FONT))
                .x_label_formatter(&|v: &f64| tick(*v))
                .y_label_formatter(&|v: &f64| tick(*v))
                .draw()
                .map_err(err)?;
            let clip = Clip {
                x: (x0, x1),
                y: (y0, y1),
                x_log: false,
                y_log: false,
            };
            for axis in [[(x0, 0.0), (x1, 0.0)], [(0.0, y0), (0.0, y1)]] {
                draw_line(
                    &mut chart,
                    &axis,
                    &Style {
                        colour: GUIDE,
                        width: 1,
                        dash: Line::Solid,
                        marker: false,
                    },
                    &clip,
                )?;
            }
            // Slow feedforward first (wider), so coinciding curves both show.
            let mut order: Vec<&crate::figures::NyquistCase> = self.plot.cases.iter().collect();
            order.sort_by_key(|c| c.f_ff_hz >= FAST_FF_HZ);
            for c in order {
                let st = style_of(
                    Curve::Outer { tau_d_s: 1.0 },
                    Some(c.va),
                    Some(c.f_ff_hz),
                    Colouring::Design,
                );
                let pos: Vec<(f64, f64)> = c.result.l_m.iter().map(|l| (l.re, l.im)).collect();
                let neg: Vec<(f64, f64)> = c.result.l_m.iter().map(|l| (l.re, -l.im)).collect();
                draw_line(&mut chart, &pos, &st, &clip)?;
                draw_line(
                    &mut chart,
                    &neg,
                    &Style {
                        dash: Line::Dashed,
                        width: 3,
                        ..st
                    },
                    &clip,
                )?;
                let dot = style_of(
                    Curve::Simulation { tau_d_s: 1.0 },
                    Some(c.va),
                    Some(c.f_ff_hz),
                    Colouring::Design,
                );
                let dots: Vec<(f64, f64)> = c.dots.iter().map(|(_, l)| (l.re, l.im)).collect();
                draw_line(&mut chart, &dots, &dot, &clip)?;
            }
            // The critical point.
            let (bx, by) = area.get_base_pixel();
            let p = chart.backend_coord(&(-1.0, 0.0));
            let (px, py) = (p.0 - bx, p.1 - by);
            let red = RGBColor(200, 0, 0).stroke_width(4);
            area.draw(&PathElement::new([(px - 16, py), (px + 16, py)], red))
                .map_err(err)?;
            area.draw(&PathElement::new([(px, py - 16), (px, py + 16)], red))
                .map_err(err)?;
            let (xr, yr) = chart.plotting_area().get_pixel_range();
            draw_rich(
                area,
                "Im L_{m}",
                (xr.start - bx + 8, yr.start - by - 30),
                LABEL_FONT,
                false,
                BLACK,
            )?;
            draw_rich_centred(
                area,
                "Re L_{m}",
                ((xr.start + xr.end) / 2 - bx, yr.end - by + 72),
                LABEL_FONT,
                false,
            )?;
            draw_rich(
                area,
                tag,
                (xr.end - bx - 70, yr.start - by - 30),
                LABEL_FONT,
                true,
                BLACK,
            )?;
        }
        Ok(())
    }
}
