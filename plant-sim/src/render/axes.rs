//! A linear axis with chosen ticks, and clipping of curves to the plot area.

use super::*;

// ----- axes ------------------------------------------------------------------

/// A linear axis with given tick values (plotters' own `WithKeyPoints` on a
/// float range loses the default label formatting the mesh needs).
#[derive(Clone, Debug)]
pub(super) struct Lin {
    pub(super) lo: f64,
    pub(super) hi: f64,
    pub(super) bold: Vec<f64>,
    pub(super) light: Vec<f64>,
}

impl Lin {
    pub(super) fn new(lo: f64, hi: f64, bold: Vec<f64>, light: Vec<f64>) -> Self {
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
pub(super) struct Clip {
    pub(super) x: (f64, f64),
    pub(super) y: (f64, f64),
    pub(super) x_log: bool,
    pub(super) y_log: bool,
}

impl Clip {
    pub(super) fn fwd(&self, (x, y): (f64, f64)) -> (f64, f64) {
        (
            if self.x_log { x.log10() } else { x },
            if self.y_log { y.log10() } else { y },
        )
    }
    pub(super) fn back(&self, (x, y): (f64, f64)) -> (f64, f64) {
        (
            if self.x_log { 10f64.powf(x) } else { x },
            if self.y_log { 10f64.powf(y) } else { y },
        )
    }
    pub(super) fn bounds(&self) -> ((f64, f64), (f64, f64)) {
        let f = |(a, b): (f64, f64), log: bool| if log { (a.log10(), b.log10()) } else { (a, b) };
        (f(self.x, self.x_log), f(self.y, self.y_log))
    }
    pub(super) fn contains(&self, p: (f64, f64)) -> bool {
        let ((x0, x1), (y0, y1)) = self.bounds();
        let (x, y) = self.fwd(p);
        x.is_finite() && y.is_finite() && x >= x0 && x <= x1 && y >= y0 && y <= y1
    }

    /// Liang–Barsky on one segment (in axis scale).
    pub(super) fn segment(&self, a: (f64, f64), b: (f64, f64)) -> Option<((f64, f64), (f64, f64))> {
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
    pub(super) fn polyline(&self, pts: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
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
