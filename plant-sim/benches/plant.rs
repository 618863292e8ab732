//! Cost of one plant step (the closed loop needs 3 million control periods
//! per second, controller included) and of the events that rediscretise.

use std::f64::consts::TAU;
use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use num_complex::Complex64;
use plant_sim::plant::{FilterParams, GridParams, Plant, SensorModel};

/// Paper Table I converter on the Sec. III grid (SCR 18, C_g = 1.75 pu), 4 kHz.
fn table_i(c_g_f: f64) -> Plant {
    let filter = FilterParams {
        l_f_h: 0.15 * 1600.0 / (TAU * 50.0),
        r_f_ohm: 24.0,
    };
    let grid = GridParams {
        l_g_h: 0.282,
        r_g_ohm: 4.44,
        c_g_f,
        v_ll_rms_v: 400e3,
        f_hz: 50.0,
        phase_rad: 0.0,
    };
    let mut plant = Plant::new(filter, grid, 250e-6).expect("valid Table I parameters");
    let e = plant.source_phasor_ab() * Complex64::from_polar(1.05, 0.1);
    plant.set_steady_state(e).expect("damped network");
    plant
}

/// One period of a 50 Hz converter voltage sampled at 4 kHz, so the state
/// stays at its operating point however long criterion runs.
fn e_table() -> Vec<[f64; 3]> {
    let v = 1.05 * 400e3 * gfm_firmware::PEAK_PER_LL_RMS;
    (0..80)
        .map(|k| {
            let th = TAU * k as f64 / 80.0 + 0.1;
            [
                v * th.cos(),
                v * (th - TAU / 3.0).cos(),
                v * (th + TAU / 3.0).cos(),
            ]
        })
        .collect()
}

fn bench_plant(c: &mut Criterion) {
    let e = e_table();
    for (name, c_g_f) in [("step/with_c_g", 3.5e-6), ("step/without_c_g", 0.0)] {
        let mut plant = table_i(c_g_f);
        let mut k = 0usize;
        c.bench_function(name, |b| {
            b.iter(|| {
                k = (k + 1) % e.len();
                plant.step(black_box(e[k]));
            })
        });
        black_box(plant.true_state());
    }

    let mut plant = table_i(3.5e-6);
    let mut k = 0usize;
    c.bench_function("measure_and_step/ideal_sensors", |b| {
        b.iter(|| {
            k = (k + 1) % e.len();
            black_box(plant.measure());
            plant.step(black_box(e[k]));
        })
    });

    let mut plant = table_i(3.5e-6);
    plant
        .set_sensor_model(SensorModel {
            noise_i_a: 1.0,
            noise_v_v: 100.0,
            seed: 1,
            ..SensorModel::default()
        })
        .expect("valid sensor model");
    c.bench_function("measure_and_step/noisy_sensors", |b| {
        b.iter(|| {
            k = (k + 1) % e.len();
            black_box(plant.measure());
            plant.step(black_box(e[k]));
        })
    });

    let mut plant = table_i(3.5e-6);
    // +1 mHz/s for 1e6 s: still ramping when criterion is done.
    plant.start_frequency_ramp(1e-3, 1e6).expect("valid ramp");
    c.bench_function("step/during_frequency_ramp", |b| {
        b.iter(|| {
            k = (k + 1) % e.len();
            plant.step(black_box(e[k]));
        })
    });
    assert!(plant.grid().f_hz > 50.0 && plant.grid().f_hz < 50.0 + 1e-3 * 1e6);

    let mut plant = table_i(3.5e-6);
    c.bench_function("event/set_grid_impedance", |b| {
        b.iter(|| {
            plant
                .set_grid_impedance(black_box(0.282), 4.44, 3.5e-6)
                .expect("valid impedance");
        })
    });
}

criterion_group!(benches, bench_plant);
criterion_main!(benches);
