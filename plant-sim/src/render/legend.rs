//! Legends and the colour bar.

use super::*;

// ----- legend ----------------------------------------------------------------

/// One legend entry: label and sample (`None`: text only; `Some(colours)`
/// of a colour bar is drawn separately).
pub(super) struct Entry {
    pub(super) label: String,
    pub(super) style: Option<Style>,
}

pub(super) const SAMPLE_PX: i32 = 64;
pub(super) const ENTRY_GAP_PX: i32 = 44;

pub(super) fn entry_width<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, e: &Entry) -> i32 {
    let sample = if e.style.is_some() { SAMPLE_PX + 14 } else { 0 };
    sample + rich_width(area, &e.label, LEGEND_FONT, false)
}

/// Rows of entries fitting in `max_w`.
pub(super) fn legend_rows<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[Entry],
    max_w: i32,
) -> Vec<Vec<usize>> {
    let mut rows: Vec<Vec<usize>> = vec![Vec::new()];
    let mut x = 0;
    for (k, e) in entries.iter().enumerate() {
        let w = entry_width(area, e);
        if x > 0 && x + w > max_w {
            rows.push(Vec::new());
            x = 0;
        }
        if let Some(r) = rows.last_mut() {
            r.push(k);
        }
        x += w + ENTRY_GAP_PX;
    }
    rows.retain(|r| !r.is_empty());
    rows
}

pub(super) fn draw_sample<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    s: &Style,
    (x, y): (i32, i32),
) -> Result<(), PlotError> {
    if s.marker {
        draw_dot(area, s, (x + SAMPLE_PX / 2, y))?;
        return Ok(());
    }
    let st = s.colour.stroke_width(s.width + 1);
    match s.dash {
        Line::Solid => area
            .draw(&PathElement::new([(x, y), (x + SAMPLE_PX, y)], st))
            .map_err(err),
        Line::Dashed => {
            for k in 0..3 {
                let x0 = x + k * 24;
                area.draw(&PathElement::new([(x0, y), (x0 + 14, y)], st))
                    .map_err(err)?;
            }
            Ok(())
        }
        Line::DashDot => {
            for (a, b) in [(0, 22), (31, 35), (44, 64)] {
                area.draw(&PathElement::new([(x + a, y), (x + b, y)], st))
                    .map_err(err)?;
            }
            Ok(())
        }
    }
}

/// Simulation dots: radius 8 px, 10 px for a slow feedforward (drawn
/// first, so a coinciding fast one leaves a ring).
pub(super) fn dot_radius(s: &Style) -> i32 {
    6 + s.width as i32
}

pub(super) fn draw_dot<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    s: &Style,
    c: (i32, i32),
) -> Result<(), PlotError> {
    let r = dot_radius(s);
    area.draw(&Circle::new(c, r, s.colour.filled()))
        .map_err(err)?;
    area.draw(&Circle::new(c, r, BLACK.stroke_width(1)))
        .map_err(err)
}

/// Draws the legend rows from `(x0, y0)` (first row's centre line).
pub(super) fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[Entry],
    rows: &[Vec<usize>],
    (x0, y0): (i32, i32),
) -> Result<(), PlotError> {
    for (r, row) in rows.iter().enumerate() {
        let y = y0 + r as i32 * LEGEND_ROW_PX as i32;
        let mut x = x0;
        for &k in row {
            let e = &entries[k];
            if let Some(s) = &e.style {
                draw_sample(area, s, (x, y))?;
                x += SAMPLE_PX + 14;
            }
            x = draw_rich(area, &e.label, (x, y), LEGEND_FONT, false, BLACK)?;
            x += ENTRY_GAP_PX;
        }
    }
    Ok(())
}

/// A horizontal colour bar for `f_ff` from `(x, y)` (left end, centre line).
pub(super) fn draw_colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (x, y): (i32, i32),
    lo: f64,
    hi: f64,
) -> Result<i32, PlotError> {
    let x = draw_rich(area, "f_{ff}:", (x, y), LEGEND_FONT, false, BLACK)? + 56;
    let len = 560;
    let h = 22;
    for k in 0..len {
        let t = k as f64 / (len - 1) as f64;
        let c = viridis(t);
        area.draw(&Rectangle::new(
            [(x + k, y - h / 2), (x + k + 1, y + h / 2)],
            c.filled(),
        ))
        .map_err(err)?;
    }
    let st = font(TICK_FONT - 4)
        .color(&BLACK)
        .pos(Pos::new(HPos::Center, VPos::Top));
    let (bold, _) = log_ticks(lo, hi);
    let last = bold.last().copied().unwrap_or(lo);
    let end = if hi / last >= 3.0 { Some(hi) } else { None };
    for v in bold.iter().copied().chain(end) {
        let t = (v.ln() - lo.ln()) / (hi.ln() - lo.ln());
        let px = x + (t * (len - 1) as f64).round() as i32;
        area.draw(&PathElement::new(
            [(px, y + h / 2), (px, y + h / 2 + 6)],
            BLACK.stroke_width(2),
        ))
        .map_err(err)?;
        area.draw_text(&format!("{} Hz", log_label(v)), &st, (px, y + h / 2 + 7))
            .map_err(err)?;
    }
    Ok(x + len + 60)
}
