//! Figures of a run, like the paper's Fig. destab_ap1: two stacked panels,
//! `i_d`, `i_q` and `v_d`, `v_q` \[pu\] against time, events marked, as PNG
//! (and SVG for vector output), over the whole run and zoomed around the
//! instability.
//!

use super::*;
use crate::engine::overview::{DqChannel, DqSeries};
use crate::engine::summary::Summary;
use crate::scenario::Scenario;

/// What a dq figure shows.
#[derive(Clone, Debug, PartialEq)]
pub struct DqFigure {
    /// Title above the panels.
    pub title: String,
    /// Time window \[s\].
    pub t_range_s: (f64, f64),
    /// Events to mark: time and label.
    pub events: Vec<(f64, String)>,
    /// Size \[px\].
    pub size_px: (u32, u32),
}

/// The whole run, with the scenario's events.
pub fn full_figure(scenario: &Scenario, run: &dyn DqSeries) -> DqFigure {
    DqFigure {
        title: format!("{}: dq currents and PCC voltages", scenario.name),
        t_range_s: (0.0, run.ticks() as f64 * run.ts_s()),
        events: scenario
            .events
            .iter()
            .map(|e| (e.t_s, e.label.clone()))
            .collect(),
        size_px: (1600, 1100 + 38 * scenario.events.len() as u32),
    }
}

/// A zoom on the first unstable segment: about sixty periods of its
/// dominant oscillation ending thirty periods after the fitted exponential
/// growth ends (the onset of saturation, or the trip), so both the growth and
/// its end show; `None` when every segment is stable.
pub fn zoom_figure(scenario: &Scenario, summary: &Summary) -> Option<DqFigure> {
    let seg = summary.segments.iter().find(|s| s.stable == Some(false))?;
    let f = seg.dominant_hz.filter(|f| *f > 1.0).unwrap_or(50.0);
    let period = 1.0 / f;
    let growth_end = if seg.saturated && seg.growth_per_s.is_some_and(|g| g.abs() < 0.5) {
        // A limit cycle from the start: nothing grows in this segment.
        seg.t_start_s + 40.0 * period
    } else {
        seg.fit_end_s.unwrap_or(seg.t_end_s)
    };
    let end = (growth_end + 30.0 * period).min(seg.t_end_s);
    let start = (end - 60.0 * period)
        .max(seg.t_start_s - 5.0 * period)
        .max(0.0);
    let events: Vec<(f64, String)> = scenario
        .events
        .iter()
        .filter(|e| e.t_s >= start && e.t_s <= end)
        .map(|e| (e.t_s, e.label.clone()))
        .collect();
    Some(DqFigure {
        title: format!(
            "{}: zoom, {:.1} Hz in dq, growth {:+.2} 1/s",
            scenario.name,
            f,
            seg.growth_per_s.unwrap_or(0.0)
        ),
        t_range_s: (start, end),
        size_px: (1600, 1100 + 38 * events.len() as u32),
        events,
    })
}

/// Draws `fig` from `run` to a PNG (`.png`) or SVG (`.svg`) file.
pub fn draw_dq(path: &Path, run: &dyn DqSeries, fig: &DqFigure) -> Result<(), PlotError> {
    struct One<'a> {
        run: &'a dyn DqSeries,
        fig: &'a DqFigure,
    }
    impl Painter for One<'_> {
        fn size(&self) -> (u32, u32) {
            self.fig.size_px
        }
        fn paint<DB: DrawingBackend>(
            &self,
            root: &DrawingArea<DB, Shift>,
        ) -> Result<(), PlotError> {
            draw(root, self.run, self.fig)
        }
    }
    render(path, &One { run, fig })
}

fn range(series: &[&[(f64, f64)]]) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for &(_, y) in s.iter() {
            if y.is_finite() {
                lo = lo.min(y);
                hi = hi.max(y);
            }
        }
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(0.02);
    (lo - pad, hi + pad)
}

const D_COLOUR: RGBColor = RGBColor(0, 90, 181);
const Q_COLOUR: RGBColor = RGBColor(220, 50, 32);
const EVENT_COLOUR: RGBColor = RGBColor(90, 90, 90);

/// Pixel height of the title band.
const TITLE_PX: u32 = 70;
/// Pixel height of one line of the event list under the panels.
const CAPTION_LINE_PX: i32 = 38;

/// Height of the event list (the figure's size includes it).
fn caption_px(fig: &DqFigure) -> u32 {
    if fig.events.is_empty() {
        0
    } else {
        (fig.events.len() as i32 * CAPTION_LINE_PX + 12) as u32
    }
}

/// Pixel height of the legend band above each panel.
const LEGEND_PX: i32 = 56;

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    run: &dyn DqSeries,
    fig: &DqFigure,
) -> Result<(), PlotError> {
    root.fill(&WHITE).map_err(err)?;
    let (w, h) = fig.size_px;
    let (title, rest) = root.split_vertically(TITLE_PX);
    let (body, _caption) = rest.split_vertically(h - TITLE_PX - caption_px(fig));
    let title_style =
        TextStyle::from((FONT, 40).into_font()).pos(Pos::new(HPos::Center, VPos::Center));
    title
        .draw_text(
            &fig.title,
            &title_style,
            (w as i32 / 2, TITLE_PX as i32 / 2),
        )
        .map_err(err)?;
    let (upper, lower) = body.split_vertically((h - TITLE_PX - caption_px(fig)) as i32 / 2 - 20);
    let (t0, t1) = fig.t_range_s;
    let px = w as usize;
    struct Panel<'a, DB: DrawingBackend> {
        area: &'a DrawingArea<DB, Shift>,
        data: [DqChannel; 2],
        names: [&'static str; 2],
        y_label: &'static str,
        x_axis: bool,
    }
    let panels = [
        Panel {
            area: &upper,
            data: [DqChannel::Id, DqChannel::Iq],
            names: ["i_d", "i_q"],
            y_label: "current [pu]",
            x_axis: false,
        },
        Panel {
            area: &lower,
            data: [DqChannel::Vd, DqChannel::Vq],
            names: ["v_d", "v_q"],
            y_label: "PCC voltage [pu]",
            x_axis: true,
        },
    ];
    for Panel {
        area,
        data,
        names,
        y_label,
        x_axis,
    } in panels
    {
        let pd = run.points(data[0], t0, t1, px);
        let pq = run.points(data[1], t0, t1, px);
        let (y0, y1) = range(&[&pd, &pq]);
        let mut chart = ChartBuilder::on(area)
            .margin_left(20)
            .margin_right(40)
            .margin_top(LEGEND_PX as u32)
            .margin_bottom(10)
            .x_label_area_size(if x_axis { 100 } else { 50 })
            .y_label_area_size(140)
            .build_cartesian_2d(t0..t1, y0..y1)
            .map_err(err)?;
        let mut mesh = chart.configure_mesh();
        mesh.light_line_style(RGBColor(238, 238, 238))
            .bold_line_style(RGBColor(205, 205, 205))
            .axis_desc_style((FONT, 36))
            .label_style((FONT, 30))
            .y_desc(y_label)
            .x_labels(8)
            .y_labels(6)
            .x_label_formatter(&|x| format_tick(*x))
            .y_label_formatter(&|y| format_tick(*y));
        if x_axis {
            mesh.x_desc("t [s]");
        }
        mesh.draw().map_err(err)?;
        for &(t, _) in &fig.events {
            if t >= t0 && t <= t1 {
                chart
                    .draw_series(DashedLineSeries::new(
                        [(t, y0), (t, y1)],
                        12,
                        8,
                        EVENT_COLOUR.stroke_width(2),
                    ))
                    .map_err(err)?;
            }
        }
        // One path element per segment: plotters joins thick polylines with
        // unlimited miters, which spike at the sharp turns of a dense
        // oscillation.
        for (pts, colour) in [(&pd, D_COLOUR), (&pq, Q_COLOUR)] {
            chart
                .draw_series(
                    pts.windows(2)
                        .map(|s| PathElement::new([s[0], s[1]], colour.stroke_width(3))),
                )
                .map_err(err)?;
        }
        // Pixel ranges are absolute; the panel draws relative to its corner.
        let (xr, yr) = chart.plotting_area().get_pixel_range();
        let (bx, by) = area.get_base_pixel();
        let (xr, yr) = (xr.start - bx..xr.end - bx, yr.start - by..yr.end - by);
        // Legend, right-aligned in the band above the plotting area.
        let legend_y = yr.start - LEGEND_PX / 2;
        let label = TextStyle::from((FONT, 32).into_font()).pos(Pos::new(HPos::Left, VPos::Center));
        let mut x = xr.start + 20;
        for (name, colour) in [(names[0], D_COLOUR), (names[1], Q_COLOUR)] {
            area.draw(&PathElement::new(
                [(x, legend_y), (x + 50, legend_y)],
                colour.stroke_width(5),
            ))
            .map_err(err)?;
            area.draw_text(name, &label, (x + 62, legend_y))
                .map_err(err)?;
            x += 150;
        }
        // Event numbers in the band above the upper panel, at the markers.
        if !x_axis {
            let style = TextStyle::from((FONT, 28).into_font().style(FontStyle::Bold))
                .color(&EVENT_COLOUR)
                .pos(Pos::new(HPos::Center, VPos::Center));
            for (i, (t, _)) in fig.events.iter().enumerate() {
                if *t >= t0 && *t <= t1 {
                    let x = chart.backend_coord(&(*t, y1)).0 - bx;
                    area.draw_text(&format!("({})", i + 1), &style, (x, legend_y))
                        .map_err(err)?;
                }
            }
        }
    }
    // The event list, one line each, under the panels.
    let style = TextStyle::from((FONT, 28).into_font())
        .color(&EVENT_COLOUR)
        .pos(Pos::new(HPos::Left, VPos::Center));
    for (i, (t, text)) in fig.events.iter().enumerate() {
        let y = (h - caption_px(fig)) as i32 + CAPTION_LINE_PX / 2 + i as i32 * CAPTION_LINE_PX;
        root.draw_text(
            &format!("({}) t = {} s: {}", i + 1, format_tick(*t), text),
            &style,
            (160, y),
        )
        .map_err(err)?;
    }
    Ok(())
}

/// Tick labels without float noise (`0.30000000000000004` -> `0.3`).
fn format_tick(x: f64) -> String {
    let s = format!("{:.6}", x);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_owned()
    } else {
        s.to_owned()
    }
}

/// Draws several dq figures stacked top to bottom into one PNG (`.png`) or
/// SVG (`.svg`) file, each as [`draw_dq`] would draw it alone (the paper's
/// "(a) the run, (b) zoom" layout). The file is as wide as the widest
/// figure and as high as all of them.
pub fn draw_dq_stack(path: &Path, figures: &[(&Trace, &DqFigure)]) -> Result<(), PlotError> {
    struct Stack<'a, 'b>(&'b [(&'a Trace, &'a DqFigure)]);
    impl Painter for Stack<'_, '_> {
        fn size(&self) -> (u32, u32) {
            let w = self.0.iter().map(|(_, f)| f.size_px.0).max().unwrap_or(1);
            let h: u32 = self.0.iter().map(|(_, f)| f.size_px.1).sum::<u32>().max(1);
            (w, h)
        }
        fn paint<DB: DrawingBackend>(
            &self,
            root: &DrawingArea<DB, Shift>,
        ) -> Result<(), PlotError> {
            root.fill(&WHITE).map_err(err)?;
            let mut rest = root.clone();
            for (trace, fig) in self.0 {
                let (top, bottom) = rest.split_vertically(fig.size_px.1);
                draw(&top, *trace, fig)?;
                rest = bottom;
            }
            Ok(())
        }
    }
    render(path, &Stack(figures))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_drop_float_noise() {
        assert_eq!(format_tick(0.30000000000000004), "0.3");
        assert_eq!(format_tick(4.0), "4");
        assert_eq!(format_tick(-0.0), "0");
        assert_eq!(format_tick(-1.25), "-1.25");
    }
}
