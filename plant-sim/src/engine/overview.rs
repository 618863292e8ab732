//! What the figures of a run draw, in memory that does not grow with the
//! run: the dq currents and voltages as per-bucket minima and maxima over
//! the whole run ([`Overview`]), and every period of the first unstable
//! segment's analysed window for the zoom ([`PlotRecord`]).
//!
//! A figure is a few thousand pixels wide, so the whole run is drawn from
//! at most two points per pixel column anyway (the minimum and the maximum,
//! in time order, so the envelope of a fast oscillation survives). The
//! overview keeps those extremes for at most [`OVERVIEW_BUCKETS`] buckets of
//! equal length: when they are all full, neighbours merge in pairs and the
//! bucket length doubles. Its memory is fixed (about 0.5 MB) for a run of
//! any length.

use super::summary::SegmentRecord;
use super::trace::Trace;
use super::Sample;

/// Buckets an [`Overview`] keeps at most: between half and all of them are
/// in use, at least 2048, more than the pixel columns of a figure.
pub const OVERVIEW_BUCKETS: usize = 4096;

/// The four channels a dq figure draws.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DqChannel {
    /// `i_d` \[pu\].
    Id = 0,
    /// `i_q` \[pu\].
    Iq = 1,
    /// `v_d` \[pu\].
    Vd = 2,
    /// `v_q` \[pu\].
    Vq = 3,
}

/// A source of dq signals for a figure.
pub trait DqSeries {
    /// Control period \[s\].
    fn ts_s(&self) -> f64;
    /// Periods the run recorded.
    fn ticks(&self) -> u64;
    /// `(t, x)` points of `channel` over `[t0_s, t1_s]`, in time order,
    /// reduced to per-bucket minima and maxima when there are more than
    /// `4 px` (at most `4 px` points).
    fn points(&self, channel: DqChannel, t0_s: f64, t1_s: f64, px: usize) -> Vec<(f64, f64)>;
}

/// The extremes of one channel over a bucket: tick and value of its
/// minimum and of its maximum.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Extremes {
    lo: (u64, f64),
    hi: (u64, f64),
}

impl Extremes {
    fn at(k: u64, x: f64) -> Self {
        Self {
            lo: (k, x),
            hi: (k, x),
        }
    }

    /// Takes the later period `k`, value `x`, in place.
    fn include(&mut self, k: u64, x: f64) {
        if x < self.lo.1 {
            self.lo = (k, x);
        }
        if x > self.hi.1 {
            self.hi = (k, x);
        }
    }

    /// Both buckets as one (`self` is the earlier).
    fn merge(self, later: Self) -> Self {
        Self {
            lo: if later.lo.1 < self.lo.1 {
                later.lo
            } else {
                self.lo
            },
            hi: if later.hi.1 > self.hi.1 {
                later.hi
            } else {
                self.hi
            },
        }
    }

    /// The one or two points, in time order.
    fn points(self, ts_s: f64, out: &mut Vec<(f64, f64)>) {
        let (a, b) = if self.lo.0 <= self.hi.0 {
            (self.lo, self.hi)
        } else {
            (self.hi, self.lo)
        };
        out.push((a.0 as f64 * ts_s, a.1));
        if b.0 != a.0 {
            out.push((b.0 as f64 * ts_s, b.1));
        }
    }
}

/// The dq channels of a whole run as per-bucket minima and maxima, in
/// fixed memory (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct Overview {
    ts_s: f64,
    /// Periods per bucket (a power of two).
    width: u64,
    /// Full buckets, in time order: bucket `b` holds ticks
    /// `b width .. (b + 1) width`.
    full: Vec<[Extremes; 4]>,
    /// The bucket being filled, and how many periods it holds.
    open: Option<([Extremes; 4], u64)>,
    ticks: u64,
}

impl Overview {
    /// An empty overview of periods of `ts_s`.
    pub fn new(ts_s: f64) -> Self {
        Self {
            ts_s,
            width: 1,
            full: Vec::with_capacity(OVERVIEW_BUCKETS),
            open: None,
            ticks: 0,
        }
    }

    /// Takes the next period, `x = [i_d, i_q, v_d, v_q]`.
    pub fn push(&mut self, x: [f64; 4]) {
        let k = self.ticks;
        self.ticks += 1;
        let n = match &mut self.open {
            Some((bucket, n)) => {
                for (e, &x) in bucket.iter_mut().zip(&x) {
                    e.include(k, x);
                }
                *n += 1;
                *n
            }
            None => {
                self.open = Some((x.map(|x| Extremes::at(k, x)), 1));
                1
            }
        };
        if n < self.width {
            return;
        }
        if let Some((bucket, _)) = self.open.take() {
            self.full.push(bucket);
        }
        if self.full.len() == OVERVIEW_BUCKETS {
            self.full = self
                .full
                .chunks_exact(2)
                .map(|p| std::array::from_fn(|c| p[0][c].merge(p[1][c])))
                .collect();
            self.full.reserve_exact(OVERVIEW_BUCKETS - self.full.len());
            self.width *= 2;
        }
    }

    /// Periods per bucket.
    pub fn bucket_ticks(&self) -> u64 {
        self.width
    }

    /// Buckets in use (full ones and the one being filled).
    pub fn buckets(&self) -> usize {
        self.full.len() + usize::from(self.open.is_some())
    }
}

impl DqSeries for Overview {
    fn ts_s(&self) -> f64 {
        self.ts_s
    }

    fn ticks(&self) -> u64 {
        self.ticks
    }

    fn points(&self, channel: DqChannel, t0_s: f64, t1_s: f64, px: usize) -> Vec<(f64, f64)> {
        let c = channel as usize;
        let (k0, k1) = tick_range(self.ts_s, t0_s, t1_s, self.ticks);
        let mut pts = Vec::new();
        let buckets = self.full.iter().chain(self.open.as_ref().map(|(b, _)| b));
        for (i, b) in buckets.enumerate() {
            let start = i as u64 * self.width;
            if start + self.width > k0 as u64 && start < k1 as u64 {
                b[c].points(self.ts_s, &mut pts);
            }
        }
        min_max(pts.len(), |j| pts[j], px)
    }
}

/// What `run --plot` keeps of a run: the [`Overview`] for the whole run and
/// every period of the first unstable segment's analysed window for the
/// zoom on it.
#[derive(Clone, Debug, PartialEq)]
pub struct PlotRecord {
    /// The whole run.
    pub overview: Overview,
    /// The first unstable segment's window, if any.
    pub zoom: Option<SegmentRecord>,
}

impl PlotRecord {
    /// The time span of the zoom record \[s\], if any.
    pub fn zoom_span_s(&self) -> Option<(f64, f64)> {
        let z = self.zoom.as_ref()?;
        let ts = self.overview.ts_s;
        Some((
            z.k0 as f64 * ts,
            (z.k0 + z.dq.len().saturating_sub(1) as u64) as f64 * ts,
        ))
    }
}

impl DqSeries for PlotRecord {
    fn ts_s(&self) -> f64 {
        self.overview.ts_s
    }

    fn ticks(&self) -> u64 {
        self.overview.ticks
    }

    /// Every period from the zoom record when it covers the window, the
    /// overview otherwise.
    fn points(&self, channel: DqChannel, t0_s: f64, t1_s: f64, px: usize) -> Vec<(f64, f64)> {
        let ts = self.overview.ts_s;
        match (&self.zoom, self.zoom_span_s()) {
            (Some(z), Some((a, b))) if t0_s >= a - 0.5 * ts && t1_s <= b + 0.5 * ts => {
                dq_points(&z.dq, z.k0, ts, channel, t0_s, t1_s, px)
            }
            _ => self.overview.points(channel, t0_s, t1_s, px),
        }
    }
}

impl DqSeries for Trace {
    fn ts_s(&self) -> f64 {
        self.ts_s
    }

    fn ticks(&self) -> u64 {
        self.dq.len() as u64
    }

    fn points(&self, channel: DqChannel, t0_s: f64, t1_s: f64, px: usize) -> Vec<(f64, f64)> {
        dq_points(&self.dq, 0, self.ts_s, channel, t0_s, t1_s, px)
    }
}

/// Periods `k0..k1` of a run of `ticks` that a window `[t0_s, t1_s]` draws
/// (one more at the end, so the line reaches the edge).
fn tick_range(ts_s: f64, t0_s: f64, t1_s: f64, ticks: u64) -> (usize, usize) {
    let n = usize::try_from(ticks).unwrap_or(usize::MAX);
    let k0 = ((t0_s / ts_s).floor().max(0.0) as usize).min(n);
    let k1 = ((t1_s / ts_s).ceil().max(0.0) as usize)
        .saturating_add(1)
        .min(n);
    (k0, k1)
}

/// Points of `channel` of `dq`, whose period `j` is tick `k_first + j`.
fn dq_points(
    dq: &super::trace::DqRecord,
    k_first: u64,
    ts_s: f64,
    channel: DqChannel,
    t0_s: f64,
    t1_s: f64,
    px: usize,
) -> Vec<(f64, f64)> {
    let x: &[f64] = match channel {
        DqChannel::Id => &dq.i_d,
        DqChannel::Iq => &dq.i_q,
        DqChannel::Vd => &dq.v_d,
        DqChannel::Vq => &dq.v_q,
    };
    let t_first = k_first as f64 * ts_s;
    let (j0, j1) = tick_range(ts_s, t0_s - t_first, t1_s - t_first, x.len() as u64);
    let t = |j: usize| (k_first + j as u64) as f64 * ts_s;
    min_max(j1.saturating_sub(j0), |j| (t(j0 + j), x[j0 + j]), px)
}

/// The `n` points `p(0..n)` (in time order), reduced to per-bucket minima
/// and maxima (in time order) when there are many more than `px`.
fn min_max(n: usize, p: impl Fn(usize) -> (f64, f64), px: usize) -> Vec<(f64, f64)> {
    if n <= 4 * px.max(1) {
        return (0..n).map(p).collect();
    }
    let bucket = n.div_ceil(px);
    let mut out = Vec::with_capacity(2 * px + 2);
    let mut j = 0;
    while j < n {
        let e = (j + bucket).min(n);
        let (mut lo, mut hi) = (p(j), p(j));
        for i in j + 1..e {
            let q = p(i);
            if q.1 < lo.1 {
                lo = q;
            }
            if q.1 > hi.1 {
                hi = q;
            }
        }
        let (a, b) = if lo.0 <= hi.0 { (lo, hi) } else { (hi, lo) };
        out.push(a);
        if b.0 != a.0 {
            out.push(b);
        }
        j = e;
    }
    out
}

/// `[i_d, i_q, v_d, v_q]` of `s`.
pub fn dq_of(s: &Sample) -> [f64; 4] {
    [s.i_dq_pu[0], s.i_dq_pu[1], s.v_dq_pu[0], s.v_dq_pu[1]]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wave(k: u64) -> f64 {
        (k as f64 * 0.7).sin() * (1.0 + k as f64 * 1e-6)
    }

    #[test]
    fn min_max_reduction_keeps_the_extremes_in_time_order() {
        let x: Vec<f64> = (0..10_000).map(|k| ((k as f64) * 0.7).sin()).collect();
        let p = min_max(x.len(), |k| (k as f64, x[k]), 100);
        assert!(p.len() <= 2 * 100 + 2);
        assert!(p.windows(2).all(|w| w[0].0 < w[1].0));
        let (lo, hi) = p
            .iter()
            .fold((1.0f64, -1.0f64), |(l, h), &(_, y)| (l.min(y), h.max(y)));
        assert!(lo < -0.999 && hi > 0.999);
    }

    #[test]
    fn the_overview_stays_within_its_buckets_however_long_the_run() {
        let mut o = Overview::new(1e-3);
        let n = 1_000_003u64;
        for k in 0..n {
            o.push([wave(k), -wave(k), 0.5, k as f64]);
        }
        assert!(o.buckets() <= OVERVIEW_BUCKETS);
        assert!(o.buckets() >= OVERVIEW_BUCKETS / 2);
        assert_eq!(o.full.capacity(), OVERVIEW_BUCKETS);
        assert_eq!(o.ticks(), n);
        // Every period is in exactly one bucket.
        assert_eq!(
            o.full.len() as u64 * o.bucket_ticks() + o.open.map_or(0, |(_, m)| m),
            n
        );
    }

    #[test]
    fn the_overview_keeps_each_buckets_extremes_where_they_happened() {
        let mut o = Overview::new(1e-3);
        let n = 300_000u64;
        let x: Vec<f64> = (0..n).map(wave).collect();
        for &v in &x {
            o.push([v, 0.0, 0.0, 0.0]);
        }
        let w = o.bucket_ticks() as usize;
        for (b, e) in o.full.iter().enumerate() {
            let chunk = &x[b * w..(b + 1) * w];
            let lo = chunk.iter().cloned().fold(f64::INFINITY, f64::min);
            let hi = chunk.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            assert_eq!(e[0].lo.1, lo);
            assert_eq!(e[0].hi.1, hi);
            assert_eq!(x[e[0].lo.0 as usize], lo);
            assert_eq!(x[e[0].hi.0 as usize], hi);
        }
        // Drawn over the whole run, the overview and every period agree on
        // the range and on the time order.
        let p = o.points(DqChannel::Id, 0.0, n as f64 * 1e-3, 1600);
        assert!(p.len() <= 4 * 1600);
        assert!(p.windows(2).all(|w| w[0].0 < w[1].0));
        let lo = p.iter().map(|q| q.1).fold(f64::INFINITY, f64::min);
        let hi = p.iter().map(|q| q.1).fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(lo, x.iter().cloned().fold(f64::INFINITY, f64::min));
        assert_eq!(hi, x.iter().cloned().fold(f64::NEG_INFINITY, f64::max));
    }
}
