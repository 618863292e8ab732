//! One full `Controller::tick()` per VA design, in f32 and f64, on the host.
//!
//! `cargo bench -p gfm-firmware --bench tick`
//!
//! - `tick/<design>/<type>`: normal operation. A closed loop (Table I's L
//!   filter to a stiff 1 pu grid, the converter voltage applied one period
//!   late) is run to steady state at `P_r = 0.5`, `Q_r = 0.3` pu and one
//!   second of its measurements recorded; the benchmark replays them on a
//!   copy of the controller taken where the recording starts, and goes
//!   back to that copy every 4 000 ticks, so that every timed tick is the
//!   tick of that closed loop, bit for bit (`Status::Running`, checked).
//!   Before criterion's run each prints the fastest of 100 runs of the same
//!   replay (the figure that does not carry a shared machine's load).
//! - `tick_limited/<design>/<type>`: open loop, rotating measurements that
//!   do not follow the controller (half the rated current, lagging): the
//!   current is limited on every tick.

use criterion::{criterion_group, criterion_main, Criterion};
use gfm_firmware::{
    clarke, inv_clarke, Complex, Controller, Measurements, Output, Params, Real, Status, VaDesign,
    TABLE_I,
};
use std::hint::black_box;
use std::time::Instant;

/// Ticks of the recording (1 s at Table I's 4 kHz).
const RECORDED_TICKS: usize = 4000;

fn params(va: VaDesign) -> gfm_firmware::Params<f64> {
    let mut p = TABLE_I;
    p.va = va;
    p
}

/// The closed loop's controller where the recording starts, and the
/// recorded measurements.
fn closed_loop<T: Real>(va: VaDesign) -> (Controller<T>, Vec<Measurements<T>>) {
    let p = params(va);
    let d = p.design().unwrap();
    let mut ctrl = Controller::<T>::new(&Params::from_f64(&p)).unwrap();
    ctrl.enable();
    let (l, r, ts, w) = (d.l_f_h, d.r_f_ohm, d.ts_s, d.bases.omega_rad_s);
    let (v_g, v_dc) = (d.bases.v_peak_v, 2.5 * d.bases.v_peak_v);
    let (mut i_ab, mut theta, mut e_next) =
        (Complex::new(0.0, 0.0), 0.0f64, Complex::new(v_g, 0.0));
    let ramp = (0.5 / ts) as usize;
    let settle = (1.5 / ts) as usize;
    let mut start = None;
    let mut recorded = Vec::with_capacity(RECORDED_TICKS);
    for k in 0..settle + RECORDED_TICKS {
        let x = (k as f64 / ramp as f64).min(1.0);
        ctrl.set_power_references(T::lit(0.5 * x), T::lit(0.3 * x))
            .unwrap();
        let m = Measurements {
            i_abc_a: inv_clarke(i_ab).map(T::lit),
            v_abc_v: inv_clarke(Complex::from_polar(v_g, theta)).map(T::lit),
            v_dc_v: T::lit(v_dc),
        };
        if k == settle {
            start = Some(ctrl.clone());
        }
        if k >= settle {
            recorded.push(m);
        }
        let out = ctrl.tick(&m);
        // The voltage computed now is applied over the next period.
        let e = clarke(&out.duty.map(|dk| (dk.to_f64_lossless() - 0.5) * v_dc));
        let e_now = std::mem::replace(&mut e_next, e);
        let n = 16;
        let h = ts / f64::from(n);
        for j in 0..n {
            let v = Complex::from_polar(v_g, theta + w * h * f64::from(j));
            i_ab += (e_now - v - i_ab * r) / l * h;
        }
        theta += w * ts;
    }
    let start = start.unwrap();
    let mut check = start.clone();
    for m in &recorded {
        assert_eq!(
            check.tick(m).status,
            Status::Running,
            "{va:?}: not a normal tick"
        );
    }
    (start, recorded)
}

/// The recorded measurements ticked in turn on a copy of the controller,
/// which goes back to its start at the end of the recording.
struct Replay<'a, T> {
    start: &'a Controller<T>,
    ctrl: Controller<T>,
    ms: &'a [Measurements<T>],
    k: usize,
}

impl<'a, T: Real> Replay<'a, T> {
    fn new(start: &'a Controller<T>, ms: &'a [Measurements<T>]) -> Self {
        Self {
            start,
            ctrl: start.clone(),
            ms,
            k: 0,
        }
    }

    #[inline(always)]
    fn tick(&mut self) -> Output<T> {
        if self.k == self.ms.len() {
            self.k = 0;
            self.ctrl.clone_from(self.start);
        }
        let out = self.ctrl.tick(black_box(&self.ms[self.k]));
        self.k += 1;
        out
    }
}

/// The replay timed without criterion: the fastest of `RUNS` runs of
/// `TICKS` ticks each, in ns per tick. On a shared machine the other
/// guests' load only ever adds time, so the fastest run is the figure that
/// is reproducible from run to run; criterion's mean carries the load of
/// the moment.
fn best_of_runs<T: Real>(replay: &mut Replay<'_, T>) -> f64 {
    const RUNS: usize = 100;
    const TICKS: usize = 200_000;
    let mut best = f64::INFINITY;
    for _ in 0..RUNS {
        let t0 = Instant::now();
        for _ in 0..TICKS {
            black_box(replay.tick());
        }
        best = best.min(t0.elapsed().as_secs_f64() * 1e9 / TICKS as f64);
    }
    best
}

fn bench_closed_loop<T: Real>(c: &mut Criterion, name: &str, va: VaDesign) {
    let (start, ms) = closed_loop::<T>(va);
    println!(
        "{name}: fastest of 100 runs of 200 000 ticks: {:.1} ns per tick",
        best_of_runs(&mut Replay::new(&start, &ms))
    );
    let mut replay = Replay::new(&start, &ms);
    c.bench_function(name, |b| b.iter(|| black_box(replay.tick())));
}

fn rotating<T: Real>(n: usize) -> Vec<Measurements<T>> {
    let d = TABLE_I.design().unwrap();
    (0..n)
        .map(|k| {
            let th = k as f64 * 2.0 * std::f64::consts::PI * 50.0 * d.ts_s;
            let ph = |a: f64, s: f64| inv_clarke(Complex::from_polar(a, th + s)).map(T::lit);
            Measurements {
                i_abc_a: ph(0.5 * d.bases.i_peak_a, -0.5),
                v_abc_v: ph(d.bases.v_peak_v, 0.0),
                v_dc_v: T::lit(800e3),
            }
        })
        .collect()
}

fn bench_limited<T: Real>(c: &mut Criterion, name: &str, va: VaDesign) {
    let mut ctrl = Controller::<T>::new(&Params::from_f64(&params(va))).unwrap();
    ctrl.set_power_references(T::lit(0.5), T::lit(0.3)).unwrap();
    ctrl.enable();
    let ms = rotating::<T>(80);
    let mut k = 0;
    c.bench_function(name, |b| {
        b.iter(|| {
            k = (k + 1) % ms.len();
            black_box(ctrl.tick(black_box(&ms[k])))
        })
    });
}

fn ticks(c: &mut Criterion) {
    bench_closed_loop::<f32>(c, "tick/conventional/f32", VaDesign::Conventional);
    bench_closed_loop::<f32>(c, "tick/imc/f32", VaDesign::Imc);
    bench_closed_loop::<f64>(c, "tick/conventional/f64", VaDesign::Conventional);
    bench_closed_loop::<f64>(c, "tick/imc/f64", VaDesign::Imc);
    bench_limited::<f32>(c, "tick_limited/conventional/f32", VaDesign::Conventional);
    bench_limited::<f32>(c, "tick_limited/imc/f32", VaDesign::Imc);
}

criterion_group! {
    name = benches;
    // No report figures: plotters' font setup differs between workspace builds.
    config = Criterion::default().without_plots();
    targets = ticks
}
criterion_main!(benches);
