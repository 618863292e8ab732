//! Every figure the simulator draws, as PNG and SVG (plotters, with DejaVu
//! Sans compiled into the binary: the `dejavu` crate, through plotters'
//! `ab_glyph` backend, so no system fonts or font libraries are needed).
//! Computing never draws: the analyses and [`crate::figures`] return data;
//! this tree paints it.
//!
//! - [`dq`]: a run's dq currents and voltages against time, like the
//!   paper's Fig. destab_ap1 (`plant-sim run --plot`);
//! - [`draw`]: a [`Figure`] of `plant-sim reproduce` (Bode, `lambda_min`,
//!   Nyquist, scope, dq);
//! - [`draw_map`]: the stability map of a sweep;
//! - [`draw_outcome_map`]: the ride-through map.
//!
//! The styles are the same in every figure:
//!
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

use crate::engine::trace::Trace;
use crate::figures::{
    Bode, Colouring, Content, Curve, Figure, LambdaPlot, NyquistPlot, ScopeRun, Series,
};
use gfm_firmware::VaDesign;
use num_complex::Complex64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{register_font, FontStyle};
use std::f64::consts::PI;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Once;

mod axes;
mod bode;
pub mod dq;
mod lambda;
mod legend;
mod nyquist;
mod outcome_map;
mod scope;
mod style;
mod sweep_map;
mod text;

use axes::*;
use bode::*;
pub use dq::{draw_dq, draw_dq_stack, full_figure, zoom_figure, DqFigure};
use lambda::*;
use legend::*;
use nyquist::*;
pub use outcome_map::{draw_outcome_map, outcome_colour, OutcomeMap};
use scope::*;
pub use style::*;
pub use sweep_map::draw_map;
use text::*;

/// Why a figure could not be drawn.
#[derive(Debug, Clone, PartialEq)]
pub enum PlotError {
    /// The drawing backend failed (plotters' error, as it describes
    /// itself: its type depends on the backend).
    Backend(String),
    /// Drawing into `path` failed.
    File {
        /// The image file.
        path: std::path::PathBuf,
        /// Why.
        source: Box<PlotError>,
    },
}

impl PlotError {
    /// A backend error.
    pub(crate) fn backend<E: fmt::Debug>(e: E) -> Self {
        Self::Backend(format!("{e:?}"))
    }

    /// This error, as met drawing into `path`.
    pub fn at(self, path: &std::path::Path) -> Self {
        Self::File {
            path: path.to_owned(),
            source: Box::new(self),
        }
    }

    fn body(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Backend(m) => f.write_str(m),
            Self::File { path, source } => {
                write!(f, "{}: ", path.display())?;
                source.body(f)
            }
        }
    }
}

impl fmt::Display for PlotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("plot: ")?;
        self.body(f)
    }
}

impl std::error::Error for PlotError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Backend(_) => None,
            Self::File { source, .. } => Some(source.as_ref()),
        }
    }
}

fn err<E: fmt::Debug>(e: E) -> PlotError {
    PlotError::backend(e)
}

/// The family name the embedded font is registered under.
const FONT: &str = "sans-serif";

/// Registers the embedded DejaVu Sans as plotters' `"sans-serif"` (idempotent).
/// Anything else in the process that draws text with plotters (criterion's
/// reports, say) needs this too, as plotters is built with `ab_glyph` here.
pub fn register_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // Valid TrueType files from the `dejavu` crate: these cannot fail.
        let _ = register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
        let _ = register_font(FONT, FontStyle::Bold, dejavu::sans::bold());
        let _ = register_font(FONT, FontStyle::Italic, dejavu::sans::oblique());
        let _ = register_font(FONT, FontStyle::Oblique, dejavu::sans::oblique());
    });
}

/// The family name under which [`register_fonts`] registers the embedded
/// DejaVu Sans.
pub fn font_family() -> &'static str {
    FONT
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
