//! Drawing a [`Figure`] as PNG and SVG (plotters, the embedded DejaVu Sans
//! of [`crate::plot`]). The data layer says what a curve is
//! ([`Curve`], VA design, `f_ff`); the styles are chosen here, the same in
//! every figure:
//!
//! - colour: conventional VA vermillion, IMC blue (Okabe–Ito, safe for
//!   colour-blind readers); the lighter shade (orange, sky blue) for a slow
//!   feedforward (`f_ff` below 1 kHz, or off); delay-free models grey;
//!   target `Y_v` black; grid `Y_g` green; sweeps over `f_ff` on a
//!   viridis map with a colour bar;
//! - line: with outer loops solid, inner loops only dashed, target dashed,
//!   simulation dots as circles;
//! - axes: frequency logarithmic with decade labels, `|Y|` logarithmic,
//!   phase in degrees on -180..180, `lambda_min` linear with its zero line.
//!
//! Text `X_{ab}` is drawn with `ab` as a subscript.

use super::{Bode, Colouring, Content, Curve, Figure, LambdaPlot, NyquistPlot, ScopeRun, Series};
use crate::engine::trace::Trace;
use crate::plot::{draw_dq_stack, font_family, register_fonts, DqFigure, PlotError};
use gfm_firmware::VaDesign;
use num_complex::Complex64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::FontStyle;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

mod map;
pub use map::draw_map;

fn err<E: std::fmt::Debug>(e: E) -> PlotError {
    PlotError::backend(e)
}

// ----- palette ---------------------------------------------------------------

/// Conventional VA, fast feedforward (vermillion).
pub const CONVENTIONAL: RGBColor = RGBColor(213, 94, 0);
/// Conventional VA, slow feedforward (orange).
pub const CONVENTIONAL_SLOW: RGBColor = RGBColor(230, 159, 0);
/// IMC VA, fast feedforward (blue).
pub const IMC: RGBColor = RGBColor(0, 114, 178);
/// IMC VA, slow feedforward (sky blue).
pub const IMC_SLOW: RGBColor = RGBColor(86, 180, 233);
/// Grid admittance (bluish green).
pub const GRID: RGBColor = RGBColor(0, 158, 115);
/// Delay-free models.
pub const DELAY_FREE: RGBColor = RGBColor(150, 150, 150);
/// Markers, zero lines, events.
const GUIDE: RGBColor = RGBColor(80, 80, 80);
const LIGHT_LINE: RGBColor = RGBColor(236, 236, 236);
const BOLD_LINE: RGBColor = RGBColor(200, 200, 200);
/// Phases a, b, c of the scope figure.
const PHASES: [RGBColor; 3] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
];

/// Feedforward at or above this counts as fast (the paper's 1500 Hz and
/// inf, vs 50, 150 Hz and off).
const FAST_FF_HZ: f64 = 1000.0;

/// The colour of a converter curve.
pub fn design_colour(va: Option<VaDesign>, f_ff_hz: Option<f64>) -> RGBColor {
    let fast = f_ff_hz.is_none_or(|f| f >= FAST_FF_HZ);
    match (va, fast) {
        (Some(VaDesign::Conventional), true) => CONVENTIONAL,
        (Some(VaDesign::Conventional), false) => CONVENTIONAL_SLOW,
        (Some(VaDesign::Imc), true) => IMC,
        (Some(VaDesign::Imc), false) => IMC_SLOW,
        (None, _) => BLACK,
    }
}

/// Viridis, cut at 0.9 so the bright end stays visible on white.
fn viridis(t: f64) -> RGBColor {
    const STOPS: [(f64, (f64, f64, f64)); 6] = [
        (0.0, (68.0, 1.0, 84.0)),
        (0.2, (65.0, 68.0, 135.0)),
        (0.4, (42.0, 120.0, 142.0)),
        (0.6, (34.0, 168.0, 132.0)),
        (0.8, (122.0, 209.0, 81.0)),
        (1.0, (189.0, 223.0, 38.0)),
    ];
    let t = t.clamp(0.0, 1.0);
    let k = STOPS
        .iter()
        .rposition(|s| s.0 <= t)
        .unwrap_or(0)
        .min(STOPS.len() - 2);
    let (t0, a) = STOPS[k];
    let (t1, b) = STOPS[k + 1];
    let u = (t - t0) / (t1 - t0);
    let m = |x: f64, y: f64| (x + (y - x) * u).round() as u8;
    RGBColor(m(a.0, b.0), m(a.1, b.1), m(a.2, b.2))
}

fn map_colour(f_ff_hz: f64, lo: f64, hi: f64) -> RGBColor {
    viridis((f_ff_hz.ln() - lo.ln()) / (hi.ln() - lo.ln()))
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Line {
    Solid,
    Dashed,
    /// Only for guides (the anti-resonance markers).
    DashDot,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Style {
    colour: RGBColor,
    width: u32,
    dash: Line,
    /// Circles instead of a line.
    marker: bool,
}

fn style_of(curve: Curve, va: Option<VaDesign>, f_ff_hz: Option<f64>, c: Colouring) -> Style {
    let colour = match (curve, c) {
        (Curve::Target, _) => BLACK,
        (Curve::Grid, _) => GRID,
        (Curve::Inner { tau_d_s } | Curve::Outer { tau_d_s }, _) if tau_d_s == 0.0 => DELAY_FREE,
        (_, Colouring::FeedforwardMap { f_min_hz, f_max_hz }) => {
            f_ff_hz.map_or(BLACK, |f| map_colour(f, f_min_hz, f_max_hz))
        }
        _ => design_colour(va, f_ff_hz),
    };
    let sweep = matches!(c, Colouring::FeedforwardMap { .. });
    // A slow feedforward's converter curves are drawn wider, so that where
    // they coincide with a fast one's (the IMC's) both show.
    let slow = !sweep
        && va.is_some()
        && f_ff_hz.is_some_and(|f| f < FAST_FF_HZ)
        && !matches!(curve, Curve::Inner { tau_d_s } | Curve::Outer { tau_d_s } if tau_d_s == 0.0);
    let wide = if slow { 2 } else { 0 };
    match curve {
        Curve::Target => Style {
            colour,
            width: 3,
            dash: Line::Dashed,
            marker: false,
        },
        Curve::Grid => Style {
            colour,
            width: 4,
            dash: Line::Solid,
            marker: false,
        },
        Curve::Inner { .. } => Style {
            colour,
            width: 3 + wide,
            dash: Line::Dashed,
            marker: false,
        },
        Curve::Outer { .. } => Style {
            colour,
            width: if sweep { 2 } else { 4 + wide },
            dash: Line::Solid,
            marker: false,
        },
        Curve::Simulation { .. } => Style {
            colour,
            width: 2 + wide,
            dash: Line::Solid,
            marker: true,
        },
    }
}

// ----- sizes -----------------------------------------------------------------

const W_WIDE: u32 = 2400;
const W_NARROW: u32 = 1800;
const TITLE_PX: u32 = 84;
const PANEL_TITLE_PX: u32 = 60;
const LEGEND_ROW_PX: u32 = 52;
const TICK_FONT: u32 = 32;
const LABEL_FONT: u32 = 36;
const LEGEND_FONT: u32 = 34;
const PANEL_FONT: u32 = 40;
const TITLE_FONT: u32 = 44;
/// Height of an axis header (the y quantity written above its axis).
const AXIS_HEADER_PX: u32 = 56;
/// Extra header height for a colour bar's tick labels.
const BAR_EXTRA_PX: u32 = 36;

// ----- text ------------------------------------------------------------------

fn font(size: u32) -> TextStyle<'static> {
    TextStyle::from((font_family(), size as f64).into_font())
}

/// `X_{ab}` -> `[("X", false), ("ab", true)]`.
fn rich_parts(s: &str) -> Vec<(String, bool)> {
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

fn part_style(size: u32, sub: bool, bold: bool, colour: RGBColor) -> TextStyle<'static> {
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

fn rich_width<DB: DrawingBackend>(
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
fn draw_rich<DB: DrawingBackend>(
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

fn draw_rich_centred<DB: DrawingBackend>(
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
fn tick(x: f64) -> String {
    let s = format!("{:.6}", x);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.replace('-', "−")
    }
}

/// Label of a power of ten: decimals from 0.001 to 10 000, else `10⁻⁴`.
fn decade_label(x: f64) -> String {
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
fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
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

fn log_label(x: f64) -> String {
    let e = x.log10();
    if (e - e.round()).abs() < 1e-9 {
        decade_label(x)
    } else {
        tick(x)
    }
}

/// Ticks of a linear axis: about `n` at 1, 2, 5 times a power of ten.
fn linear_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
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

// ----- axes ------------------------------------------------------------------

/// A linear axis with given tick values (plotters' own `WithKeyPoints` on a
/// float range loses the default label formatting the mesh needs).
#[derive(Clone, Debug)]
struct Lin {
    lo: f64,
    hi: f64,
    bold: Vec<f64>,
    light: Vec<f64>,
}

impl Lin {
    fn new(lo: f64, hi: f64, bold: Vec<f64>, light: Vec<f64>) -> Self {
        Self {
            lo,
            hi,
            bold,
            light,
        }
    }
}

impl Ranged for Lin {
    type FormatOption = plotters::coord::ranged1d::DefaultFormatting;
    type ValueType = f64;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let t = ((v - self.lo) / (self.hi - self.lo)).clamp(-10.0, 10.0);
        let t = if t.is_finite() { t } else { 0.0 };
        (limit.0 as f64 + t * (limit.1 - limit.0) as f64).round() as i32
    }

    fn key_points<H: plotters::coord::ranged1d::KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.light.clone()
        } else {
            self.bold.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
}

// ----- clipping --------------------------------------------------------------

/// Axis box for clipping, in the axes' own scale (log10 where logarithmic).
#[derive(Clone, Copy)]
struct Clip {
    x: (f64, f64),
    y: (f64, f64),
    x_log: bool,
    y_log: bool,
}

impl Clip {
    fn fwd(&self, (x, y): (f64, f64)) -> (f64, f64) {
        (
            if self.x_log { x.log10() } else { x },
            if self.y_log { y.log10() } else { y },
        )
    }
    fn back(&self, (x, y): (f64, f64)) -> (f64, f64) {
        (
            if self.x_log { 10f64.powf(x) } else { x },
            if self.y_log { 10f64.powf(y) } else { y },
        )
    }
    fn bounds(&self) -> ((f64, f64), (f64, f64)) {
        let f = |(a, b): (f64, f64), log: bool| if log { (a.log10(), b.log10()) } else { (a, b) };
        (f(self.x, self.x_log), f(self.y, self.y_log))
    }
    fn contains(&self, p: (f64, f64)) -> bool {
        let ((x0, x1), (y0, y1)) = self.bounds();
        let (x, y) = self.fwd(p);
        x.is_finite() && y.is_finite() && x >= x0 && x <= x1 && y >= y0 && y <= y1
    }

    /// Liang–Barsky on one segment (in axis scale).
    fn segment(&self, a: (f64, f64), b: (f64, f64)) -> Option<((f64, f64), (f64, f64))> {
        let ((x0, x1), (y0, y1)) = self.bounds();
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for (p, q) in [
            (-dx, a.0 - x0),
            (dx, x1 - a.0),
            (-dy, a.1 - y0),
            (dy, y1 - a.1),
        ] {
            if p == 0.0 {
                if q < 0.0 {
                    return None;
                }
            } else {
                let r = q / p;
                if p < 0.0 {
                    t0 = t0.max(r);
                } else {
                    t1 = t1.min(r);
                }
                if t0 > t1 {
                    return None;
                }
            }
        }
        Some((
            (a.0 + t0 * dx, a.1 + t0 * dy),
            (a.0 + t1 * dx, a.1 + t1 * dy),
        ))
    }

    /// The parts of a polyline inside the box (non-finite points break it).
    fn polyline(&self, pts: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
        let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
        let mut cur: Vec<(f64, f64)> = Vec::new();
        for w in pts.windows(2) {
            let (a, b) = (self.fwd(w[0]), self.fwd(w[1]));
            let ok = a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite();
            match ok.then(|| self.segment(a, b)).flatten() {
                Some((p, q)) => {
                    let (p, q) = (self.back(p), self.back(q));
                    let joins = cur.last().is_some_and(|l| {
                        (l.0 - p.0).abs() <= 1e-12 * p.0.abs().max(1e-300)
                            && (l.1 - p.1).abs() <= 1e-12 * p.1.abs().max(1e-300)
                    });
                    if !joins {
                        if cur.len() > 1 {
                            out.push(std::mem::take(&mut cur));
                        }
                        cur.clear();
                        cur.push(p);
                    }
                    cur.push(q);
                }
                None => {
                    if cur.len() > 1 {
                        out.push(std::mem::take(&mut cur));
                    }
                    cur.clear();
                }
            }
        }
        if cur.len() > 1 {
            out.push(cur);
        }
        out
    }
}

// ----- rendering ---------------------------------------------------------------

/// Something that paints onto any backend.
trait Painter {
    fn size(&self) -> (u32, u32);
    fn paint<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError>;
}

fn render(path: &Path, p: &impl Painter) -> Result<(), PlotError> {
    register_fonts();
    let svg = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("svg"));
    if svg {
        let root = SVGBackend::new(path, p.size()).into_drawing_area();
        p.paint(&root)?;
        root.present().map_err(err)
    } else {
        let root = BitMapBackend::new(path, p.size()).into_drawing_area();
        p.paint(&root)?;
        root.present().map_err(err)
    }
}

/// Draws `fig` as `DIR/ID.png` and `DIR/ID.svg`; returns the paths.
pub fn draw(fig: &Figure, dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    let mut out = Vec::new();
    for ext in ["png", "svg"] {
        let path = dir.join(format!("{}.{ext}", fig.id));
        let at = |e: PlotError| e.at(&path);
        match &fig.content {
            Content::Dq(runs) => {
                let items: Vec<(&Trace, &DqFigure)> = runs
                    .iter()
                    .flat_map(|r| r.views.iter().map(move |v| (&r.trace, v)))
                    .collect();
                draw_dq_stack(&path, &items).map_err(at)?;
            }
            Content::Bode(b) => render(&path, &BodePainter { fig, bode: b }).map_err(at)?,
            Content::Lambda(l) => render(&path, &LambdaPainter { fig, plot: l }).map_err(at)?,
            Content::Nyquist(n) => render(&path, &NyquistPainter { fig, plot: n }).map_err(at)?,
            Content::Scope(s) => render(&path, &ScopePainter { fig, runs: s }).map_err(at)?,
        }
        out.push(path);
    }
    Ok(out)
}

fn draw_title<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
) -> Result<(), PlotError> {
    let (w, _) = root.dim_in_pixel();
    draw_rich_centred(
        root,
        title,
        (w as i32 / 2, TITLE_PX as i32 / 2),
        TITLE_FONT,
        true,
    )
}

// ----- legend ----------------------------------------------------------------

/// One legend entry: label and sample (`None`: text only; `Some(colours)`
/// of a colour bar is drawn separately).
struct Entry {
    label: String,
    style: Option<Style>,
}

const SAMPLE_PX: i32 = 64;
const ENTRY_GAP_PX: i32 = 44;

fn entry_width<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, e: &Entry) -> i32 {
    let sample = if e.style.is_some() { SAMPLE_PX + 14 } else { 0 };
    sample + rich_width(area, &e.label, LEGEND_FONT, false)
}

/// Rows of entries fitting in `max_w`.
fn legend_rows<DB: DrawingBackend>(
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

fn draw_sample<DB: DrawingBackend>(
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
fn dot_radius(s: &Style) -> i32 {
    6 + s.width as i32
}

fn draw_dot<DB: DrawingBackend>(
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
fn draw_legend<DB: DrawingBackend>(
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
fn draw_colour_bar<DB: DrawingBackend>(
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

// ----- Bode ------------------------------------------------------------------

struct BodePainter<'a> {
    fig: &'a Figure,
    bode: &'a Bode,
}

const MAG_ROW_PX: u32 = 500;
const PHASE_ROW_PX: u32 = 470;
const ENTRY_NAMES: [&str; 4] = ["dd", "dq", "qd", "qq"];

fn bode_entries(bode: &Bode, panel: &super::BodePanel) -> Vec<Entry> {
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
    fn legend_rows_of<DB: DrawingBackend>(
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
    fn has_bar(&self) -> bool {
        matches!(self.bode.colouring, Colouring::FeedforwardMap { .. })
    }
    fn panel_height(&self, rows: usize) -> u32 {
        self.head_height(rows) + MAG_ROW_PX + PHASE_ROW_PX
    }
    fn head_height(&self, rows: usize) -> u32 {
        PANEL_TITLE_PX
            + rows.max(1) as u32 * LEGEND_ROW_PX
            + 16
            + if self.has_bar() { BAR_EXTRA_PX } else { 0 }
    }
}

/// Magnitude axis range over every curve and entry of a panel: whole
/// decades, at most five below the largest value.
fn magnitude_range(series: &[Series]) -> (f64, f64) {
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

fn phase_deg(y: Complex64) -> f64 {
    y.arg() * 180.0 / PI
}

/// Phase points with a break (NaN) where the angle wraps.
fn phase_points(rows: &[crate::admittance::SweepRow], e: (usize, usize)) -> Vec<(f64, f64)> {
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
fn draw_line<DB: DrawingBackend, X, Y>(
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
fn scratch_rows<T>(f: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> T) -> T {
    register_fonts();
    let mut buf = vec![0u8; 3 * 4 * 4];
    let root = BitMapBackend::with_buffer(&mut buf, (4, 4)).into_drawing_area();
    f(&root)
}

// ----- lambda_min --------------------------------------------------------------

struct LambdaPainter<'a> {
    fig: &'a Figure,
    plot: &'a LambdaPlot,
}

const LAMBDA_PLOT_PX: u32 = 700;

fn lambda_entries(plot: &LambdaPlot, panel: &super::LambdaPanel) -> Vec<Entry> {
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
    fn rows_of<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Vec<Vec<Vec<usize>>> {
        self.plot
            .panels
            .iter()
            .map(|p| legend_rows(area, &lambda_entries(self.plot, p), W_NARROW as i32 - 120))
            .collect()
    }
    fn head_height(&self, rows: usize) -> u32 {
        let bar = matches!(self.plot.colouring, Colouring::FeedforwardMap { .. });
        PANEL_TITLE_PX
            + rows.max(1) as u32 * LEGEND_ROW_PX
            + 12
            + if bar { BAR_EXTRA_PX } else { 0 }
    }
    fn panel_height(&self, rows: usize) -> u32 {
        self.head_height(rows) + LAMBDA_PLOT_PX
    }
}

fn lambda_range(plot: &LambdaPlot) -> (f64, f64) {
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
fn dash_dot<DB: DrawingBackend, X, Y>(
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
            let mut order: Vec<&super::LambdaSeries> = panel.series.iter().collect();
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

// ----- Nyquist -----------------------------------------------------------------

struct NyquistPainter<'a> {
    fig: &'a Figure,
    plot: &'a NyquistPlot,
}

const NYQ_PLOT_PX: u32 = 960;

fn nyquist_entries(plot: &NyquistPlot) -> Vec<Entry> {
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
    fn rows_of<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Vec<Vec<usize>> {
        legend_rows(area, &nyquist_entries(self.plot), W_WIDE as i32 - 200)
    }
}

/// Bounding box of all curves, with `-1` and `0`, padded.
fn nyquist_bounds(plot: &NyquistPlot) -> ((f64, f64), (f64, f64)) {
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
            let mut order: Vec<&super::NyquistCase> = self.plot.cases.iter().collect();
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

// ----- scope -------------------------------------------------------------------

struct ScopePainter<'a> {
    fig: &'a Figure,
    runs: &'a [ScopeRun],
}

const SCOPE_I_PX: u32 = 400;
const SCOPE_V_PX: u32 = 470;
/// Share of the width for the whole run (the rest is the zoom).
const SCOPE_WHOLE_SHARE: f64 = 0.64;

/// `(t, min, max)` of `x` at `px` column centres over `[t0, t1]`, each over
/// the window `t -+ window_s/2` (a fundamental period: the envelope of a
/// 50 Hz wave, not the wave).
fn envelope(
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

fn scope_entries(run: &ScopeRun) -> Vec<Entry> {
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
    fn rows_of<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Vec<Vec<Vec<usize>>> {
        self.runs
            .iter()
            .map(|r| legend_rows(area, &scope_entries(r), W_WIDE as i32 - 200))
            .collect()
    }
    fn run_height(rows: usize) -> u32 {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subscripts_are_split_out_of_labels() {
        assert_eq!(
            rich_parts("Y_{dd} and f_{ff} = 50 Hz"),
            vec![
                ("Y".to_owned(), false),
                ("dd".to_owned(), true),
                (" and f".to_owned(), false),
                ("ff".to_owned(), true),
                (" = 50 Hz".to_owned(), false)
            ]
        );
        assert_eq!(rich_parts("plain"), vec![("plain".to_owned(), false)]);
    }

    #[test]
    fn log_ticks_label_decades_and_add_2_and_5_on_short_axes() {
        let (b, l) = log_ticks(1.0, 2000.0);
        assert_eq!(b, vec![1.0, 10.0, 100.0, 1000.0]);
        assert!(l.contains(&2000.0) && l.contains(&20.0));
        let (b, _) = log_ticks(100.0, 1000.0);
        assert_eq!(b, vec![100.0, 200.0, 500.0, 1000.0]);
    }

    #[test]
    fn clipping_keeps_the_inside_of_a_crossing_segment() {
        let c = Clip {
            x: (0.0, 1.0),
            y: (0.0, 1.0),
            x_log: false,
            y_log: false,
        };
        let parts = c.polyline(&[
            (-1.0, 0.5),
            (2.0, 0.5),
            (2.0, 2.0),
            (0.5, 0.25),
            (0.5, 0.75),
        ]);
        assert_eq!(parts.len(), 2);
        assert_eq!(parts[0], vec![(0.0, 0.5), (1.0, 0.5)]);
        assert!((parts[1][0].0 - 1.0).abs() < 1e-12);
        assert_eq!(*parts[1].last().unwrap(), (0.5, 0.75));
    }

    #[test]
    fn design_colours_distinguish_va_and_feedforward_speed() {
        let c = |va, f| design_colour(Some(va), Some(f));
        assert_eq!(c(VaDesign::Conventional, 1500.0), CONVENTIONAL);
        assert_eq!(c(VaDesign::Conventional, 50.0), CONVENTIONAL_SLOW);
        assert_eq!(c(VaDesign::Imc, f64::INFINITY), IMC);
        assert_eq!(c(VaDesign::Imc, 0.0), IMC_SLOW);
    }

    #[test]
    fn decade_labels_are_plain_numbers_near_one_and_powers_far_from_it() {
        assert_eq!(decade_label(0.001), "0.001");
        assert_eq!(decade_label(1000.0), "1000");
        assert_eq!(decade_label(1e-5), "10⁻⁵");
        assert_eq!(decade_label(1e6), "10⁶");
    }
}

// ----- ride-through map --------------------------------------------------------

/// A ride-through map: operating points (rows) against events (columns),
/// each cell one outcome (`plant-sim ride-through-map`).
#[derive(Clone, Debug, PartialEq)]
pub struct OutcomeMap {
    /// Figure file stem.
    pub id: String,
    /// Title.
    pub title: String,
    /// Row labels (operating points), top to bottom.
    pub rows: Vec<String>,
    /// Column labels: `(group, severity)`, left to right.
    pub columns: Vec<(String, String)>,
    /// `cells[row][column]`; `None`: not a case (the event does not apply).
    pub cells: Vec<Vec<Option<crate::envelope::Outcome>>>,
}

/// The colour of an outcome (Okabe–Ito: bluish green, sky blue, orange,
/// vermillion, reddish purple; grey for a limited steady state).
pub fn outcome_colour(o: crate::envelope::Outcome) -> RGBColor {
    use crate::envelope::Outcome;
    match o {
        Outcome::RiddenThrough => RGBColor(0, 158, 115),
        Outcome::Restarted => RGBColor(86, 180, 233),
        Outcome::Slipped => RGBColor(230, 159, 0),
        Outcome::Tripped => RGBColor(213, 94, 0),
        Outcome::NotRecovered => RGBColor(204, 121, 167),
        Outcome::LimitedSteadyState => RGBColor(190, 190, 190),
    }
}

const MAP_CELL_W: i32 = 150;
const MAP_CELL_H: i32 = 64;
const MAP_ROW_LABEL_W: i32 = 300;
const MAP_HEADER_H: i32 = 150;
const MAP_LEGEND_H: i32 = 90;

struct MapPainter<'a> {
    map: &'a OutcomeMap,
}

impl Painter for MapPainter<'_> {
    fn size(&self) -> (u32, u32) {
        let w = MAP_ROW_LABEL_W + MAP_CELL_W * self.map.columns.len() as i32 + 40;
        let h = TITLE_PX as i32
            + MAP_HEADER_H
            + MAP_CELL_H * self.map.rows.len() as i32
            + MAP_LEGEND_H
            + 20;
        (w.max(1400) as u32, h as u32)
    }

    fn paint<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        use crate::envelope::Outcome;
        root.fill(&WHITE).map_err(err)?;
        draw_title(root, &self.map.title)?;
        let top = TITLE_PX as i32 + MAP_HEADER_H;
        let left = MAP_ROW_LABEL_W;
        let label = font(TICK_FONT - 6);
        let centred = |f: TextStyle<'static>| f.pos(Pos::new(HPos::Center, VPos::Center));
        // Column headers: the group above its run of columns, the severity
        // above each.
        let mut c0 = 0;
        while c0 < self.map.columns.len() {
            let group = &self.map.columns[c0].0;
            let mut c1 = c0;
            while c1 + 1 < self.map.columns.len() && &self.map.columns[c1 + 1].0 == group {
                c1 += 1;
            }
            let x0 = left + MAP_CELL_W * c0 as i32;
            let x1 = left + MAP_CELL_W * (c1 as i32 + 1);
            root.draw(&Text::new(
                group.clone(),
                ((x0 + x1) / 2, top - MAP_HEADER_H + 30),
                centred(font(LABEL_FONT - 4)),
            ))
            .map_err(err)?;
            root.draw(&PathElement::new(
                vec![
                    (x0 + 6, top - MAP_HEADER_H + 56),
                    (x1 - 6, top - MAP_HEADER_H + 56),
                ],
                GUIDE.stroke_width(2),
            ))
            .map_err(err)?;
            c0 = c1 + 1;
        }
        for (c, (_, sev)) in self.map.columns.iter().enumerate() {
            let x = left + MAP_CELL_W * c as i32 + MAP_CELL_W / 2;
            // Two lines at most: split a long severity at its last space.
            let (a, b) = match sev.rfind(' ') {
                Some(i) if sev.len() > 9 => (&sev[..i], &sev[i + 1..]),
                _ => (sev.as_str(), ""),
            };
            root.draw(&Text::new(
                a.to_owned(),
                (x, top - 62),
                centred(label.clone()),
            ))
            .map_err(err)?;
            if !b.is_empty() {
                root.draw(&Text::new(
                    b.to_owned(),
                    (x, top - 28),
                    centred(label.clone()),
                ))
                .map_err(err)?;
            }
        }
        for (r, row) in self.map.rows.iter().enumerate() {
            let y = top + MAP_CELL_H * r as i32;
            root.draw(&Text::new(
                row.clone(),
                (left - 14, y + MAP_CELL_H / 2),
                label.clone().pos(Pos::new(HPos::Right, VPos::Center)),
            ))
            .map_err(err)?;
            for (c, cell) in self.map.cells[r].iter().enumerate() {
                let x = left + MAP_CELL_W * c as i32;
                let rect = [(x + 2, y + 2), (x + MAP_CELL_W - 2, y + MAP_CELL_H - 2)];
                match cell {
                    Some(o) => root
                        .draw(&Rectangle::new(rect, outcome_colour(*o).filled()))
                        .map_err(err)?,
                    None => root
                        .draw(&Rectangle::new(rect, BOLD_LINE.stroke_width(1)))
                        .map_err(err)?,
                }
            }
        }
        // Legend.
        let y = top + MAP_CELL_H * self.map.rows.len() as i32 + MAP_LEGEND_H / 2;
        let mut x = 40;
        for o in Outcome::ALL {
            root.draw(&Rectangle::new(
                [(x, y - 16), (x + 40, y + 16)],
                outcome_colour(o).filled(),
            ))
            .map_err(err)?;
            let name = o.name().replace('_', " ");
            root.draw(&Text::new(
                name.clone(),
                (x + 52, y),
                font(LEGEND_FONT - 6).pos(Pos::new(HPos::Left, VPos::Center)),
            ))
            .map_err(err)?;
            x += 52 + rich_width(root, &name, LEGEND_FONT - 6, false) + 40;
        }
        Ok(())
    }
}

/// Draws `map` as `DIR/ID.png` and `DIR/ID.svg`; returns the paths.
pub fn draw_outcome_map(map: &OutcomeMap, dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    let mut out = Vec::new();
    for ext in ["png", "svg"] {
        let path = dir.join(format!("{}.{ext}", map.id));
        render(&path, &MapPainter { map }).map_err(|e| e.at(&path))?;
        out.push(path);
    }
    Ok(out)
}
