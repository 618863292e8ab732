//! Control periods per second of the closed loop (the firmware's `tick()`
//! plus the plant's exact step, events and the start-up ramp included;
//! recording and file output excluded) for the Table I scenarios.
//!
//! `cargo bench -p plant-sim --bench engine`; criterion reports the
//! throughput in periods ("elements") per second. Target: >= 3e6 on one core.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use gfm_firmware::Real;
use plant_sim::engine::Engine;
use plant_sim::scenario::Scenario;
use std::hint::black_box;
use std::path::Path;

/// Periods per measured batch: 2.5 s of a 4 kHz run.
const PERIODS: u64 = 10_000;

fn bench_scenario<T: Real>(c: &mut Criterion, name: &str, float: &str) {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../params/scenarios/{name}.toml"));
    let scenario = Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
    // Start from the operating point, 3 s in: the events at 4 s fall inside
    // the measured span.
    let mut engine = Engine::<T>::new(&scenario).unwrap();
    engine.run_for(12_000, |_| {}).unwrap();
    let mut group = c.benchmark_group("engine");
    group.throughput(Throughput::Elements(PERIODS));
    group.bench_function(format!("{name}/{float}"), |b| {
        b.iter_batched(
            || engine.clone(),
            |mut e| {
                e.run_for(PERIODS, |_| {}).unwrap();
                black_box(e.ticks_done())
            },
            BatchSize::SmallInput,
        )
    });
    group.finish();
}

fn engine(c: &mut Criterion) {
    // plotters is built with `ab_glyph` in this workspace: criterion's report
    // figures need the embedded font registered.
    plant_sim::render::register_fonts();
    for name in ["sim-conv-ff-step", "sim-imc-ff-step", "sim-imc-ff50"] {
        bench_scenario::<f32>(c, name, "f32");
    }
    bench_scenario::<f64>(c, "sim-imc-ff-step", "f64");
}

criterion_group!(benches, engine);
criterion_main!(benches);
