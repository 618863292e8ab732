//! The figures' palette and line styles, and their sizes.

use super::*;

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
pub(super) const GUIDE: RGBColor = RGBColor(80, 80, 80);
pub(super) const LIGHT_LINE: RGBColor = RGBColor(236, 236, 236);
pub(super) const BOLD_LINE: RGBColor = RGBColor(200, 200, 200);
/// Phases a, b, c of the scope figure.
pub(super) const PHASES: [RGBColor; 3] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
];

/// Feedforward at or above this counts as fast (the paper's 1500 Hz and
/// inf, vs 50, 150 Hz and off).
pub(super) const FAST_FF_HZ: f64 = 1000.0;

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
pub(super) fn viridis(t: f64) -> RGBColor {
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

pub(super) fn map_colour(f_ff_hz: f64, lo: f64, hi: f64) -> RGBColor {
    viridis((f_ff_hz.ln() - lo.ln()) / (hi.ln() - lo.ln()))
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Line {
    Solid,
    Dashed,
    /// Only for guides (the anti-resonance markers).
    DashDot,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Style {
    pub(super) colour: RGBColor,
    pub(super) width: u32,
    pub(super) dash: Line,
    /// Circles instead of a line.
    pub(super) marker: bool,
}

pub(super) fn style_of(
    curve: Curve,
    va: Option<VaDesign>,
    f_ff_hz: Option<f64>,
    c: Colouring,
) -> Style {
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

pub(super) const W_WIDE: u32 = 2400;
pub(super) const W_NARROW: u32 = 1800;
pub(super) const TITLE_PX: u32 = 84;
pub(super) const PANEL_TITLE_PX: u32 = 60;
pub(super) const LEGEND_ROW_PX: u32 = 52;
pub(super) const TICK_FONT: u32 = 32;
pub(super) const LABEL_FONT: u32 = 36;
pub(super) const LEGEND_FONT: u32 = 34;
pub(super) const PANEL_FONT: u32 = 40;
pub(super) const TITLE_FONT: u32 = 44;
/// Height of an axis header (the y quantity written above its axis).
pub(super) const AXIS_HEADER_PX: u32 = 56;
/// Extra header height for a colour bar's tick labels.
pub(super) const BAR_EXTRA_PX: u32 = 36;
