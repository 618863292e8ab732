//! Text with subscripts, tick values and tick positions.

use super::*;

// ----- text ------------------------------------------------------------------

pub(super) fn font(size: u32) -> TextStyle<'static> {
    TextStyle::from((font_family(), size as f64).into_font())
}

/// `X_{ab}` -> `[("X", false), ("ab", true)]`.
pub(super) fn rich_parts(s: &str) -> Vec<(String, bool)> {
    let mut out = Vec::new();
    let mut rest = s;
    while let Some(i) = rest.find("_{") {
        if i > 0 {
            out.push((rest[..i].to_owned(), false));
        }
        let after = &rest[i + 2..];
        let j = after.find('}').unwrap_or(after.len());
        out.push((after[..j].to_owned(), true));
        rest = after.get(j + 1..).unwrap_or("");
    }
    if !rest.is_empty() {
        out.push((rest.to_owned(), false));
    }
    out
}

pub(super) fn part_style(size: u32, sub: bool, bold: bool, colour: RGBColor) -> TextStyle<'static> {
    let sz = if sub {
        (size as f64 * 0.72).round() as u32
    } else {
        size
    };
    let mut f = (font_family(), sz as f64).into_font();
    if bold {
        f = f.style(FontStyle::Bold);
    }
    let mut t = TextStyle::from(f).pos(Pos::new(HPos::Left, VPos::Center));
    t.color = colour.to_backend_color();
    t
}

pub(super) fn rich_width<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    s: &str,
    size: u32,
    bold: bool,
) -> i32 {
    rich_parts(s)
        .iter()
        .map(|(t, sub)| {
            area.estimate_text_size(t, &part_style(size, *sub, bold, BLACK))
                .map_or(0, |(w, _)| w as i32)
        })
        .sum()
}

/// Draws rich text with its left end at `x` and its centre line at `y`;
/// returns the width.
pub(super) fn draw_rich<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    s: &str,
    (x, y): (i32, i32),
    size: u32,
    bold: bool,
    colour: RGBColor,
) -> Result<i32, PlotError> {
    let mut x = x;
    for (t, sub) in rich_parts(s) {
        let st = part_style(size, sub, bold, colour);
        let dy = if sub { (size as f64 * 0.28) as i32 } else { 0 };
        area.draw_text(&t, &st, (x, y + dy)).map_err(err)?;
        x += area
            .estimate_text_size(&t, &st)
            .map_or(0, |(w, _)| w as i32);
    }
    Ok(x)
}

pub(super) fn draw_rich_centred<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    s: &str,
    (cx, y): (i32, i32),
    size: u32,
    bold: bool,
) -> Result<(), PlotError> {
    let w = rich_width(area, s, size, bold);
    draw_rich(area, s, (cx - w / 2, y), size, bold, BLACK).map(|_| ())
}

/// Tick label without float noise.
pub(super) fn tick(x: f64) -> String {
    let s = format!("{:.6}", x);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.replace('-', "−")
    }
}

/// Label of a power of ten: decimals from 0.001 to 10 000, else `10⁻⁴`.
pub(super) fn decade_label(x: f64) -> String {
    let e = x.log10().round() as i32;
    if (-3..=4).contains(&e) {
        tick(10f64.powi(e))
    } else {
        const SUP: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
        let mut s = String::from("10");
        if e < 0 {
            s.push('⁻');
        }
        for c in e.unsigned_abs().to_string().chars() {
            s.push(SUP[c.to_digit(10).unwrap_or(0) as usize]);
        }
        s
    }
}

/// Tick values of a log axis `[lo, hi]`: labelled ones (decades; also 2 and
/// 5 times a decade when the axis spans less than two decades) and grid
/// lines (every integer multiple of a decade).
pub(super) fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let (e0, e1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let short = hi / lo < 100.0;
    let mut bold = Vec::new();
    let mut light = Vec::new();
    for e in e0..=e1 {
        let d = 10f64.powi(e);
        for m in 1..10 {
            let v = d * m as f64;
            if v < lo * (1.0 - 1e-9) || v > hi * (1.0 + 1e-9) {
                continue;
            }
            if m == 1 || (short && (m == 2 || m == 5)) {
                bold.push(v);
            } else {
                light.push(v);
            }
        }
    }
    (bold, light)
}

pub(super) fn log_label(x: f64) -> String {
    let e = x.log10();
    if (e - e.round()).abs() < 1e-9 {
        decade_label(x)
    } else {
        tick(x)
    }
}

/// Ticks of a linear axis: about `n` at 1, 2, 5 times a power of ten.
pub(super) fn linear_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let span = (hi - lo).abs().max(1e-12);
    let raw = span / n.max(1) as f64;
    let p = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * p)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * p);
    let mut v = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while v <= hi + 1e-9 * span {
        out.push(if v.abs() < 1e-12 * span { 0.0 } else { v });
        v += step;
    }
    out
}
