//! Tests of the plant: exact step, steady state, events, sensors, the
//! unbalanced source.

use super::discrete::*;
use super::numerics::*;
use super::*;
use core::f64::consts::PI;
use nalgebra::SMatrix;

mod events;
mod lcl;
mod unbalanced;

// Paper Table I (100 MW, 400 kV, 50 Hz; Z_base = 1600 ohm) and the
// Sec. III scenario grid (SCR 18, C_g = 1.75 pu).
fn table_i_filter() -> FilterParams {
    FilterParams {
        l_f_h: 0.15 * 1600.0 / (TAU * 50.0),
        r_f_ohm: 0.015 * 1600.0,
    }
}

fn table_i_grid(c_g_f: f64) -> GridParams {
    GridParams {
        l_g_h: 0.282,
        r_g_ohm: 4.44,
        c_g_f,
        v_ll_rms_v: 400e3,
        f_hz: 50.0,
        phase_rad: 0.4,
    }
}

const TABLE_I_TS_S: f64 = 250e-6;
const TABLE_I_C_G_F: f64 = 3.5e-6;

// Paper Table II lab setup and its grid.
fn lab_filter() -> FilterParams {
    FilterParams {
        l_f_h: 950e-6,
        r_f_ohm: 0.115,
    }
}

fn lab_grid() -> GridParams {
    GridParams {
        l_g_h: 1.9e-3,
        r_g_ohm: 0.12,
        c_g_f: 170e-6,
        v_ll_rms_v: 100.0,
        f_hz: 50.0,
        phase_rad: -1.0,
    }
}

const LAB_TS_S: f64 = 20e-6;

fn network(p: &Plant) -> NetworkState {
    p.w.fixed_rows::<N_STATES>(0).into_owned()
}

fn ab(v: Complex64) -> Vector2<f64> {
    Vector2::new(v.re, v.im)
}

fn abc(v: Vector2<f64>) -> [f64; 3] {
    inverse_clarke(v)
}

/// Fine-step RK4 of `dx/dt = A x + B_e e(k, t) + B_s v_s(t)` over `n`
/// periods of `n_sub` steps each, `k` the period index (for a held `e`);
/// returns the states at the period boundaries.
fn rk4(
    model: &ContinuousModel,
    x0: NetworkState,
    ts_s: f64,
    n: usize,
    n_sub: usize,
    e: impl Fn(usize, f64) -> Vector2<f64>,
    v_s: impl Fn(f64) -> Vector2<f64>,
) -> Vec<NetworkState> {
    let h = ts_s / n_sub as f64;
    let mut x = x0;
    let mut out = vec![x];
    for k in 0..n {
        let f = |t: f64, x: &NetworkState| model.a * x + model.b_e * e(k, t) + model.b_s * v_s(t);
        for j in 0..n_sub {
            let t = k as f64 * ts_s + j as f64 * h;
            let k1 = f(t, &x);
            let k2 = f(t + h / 2.0, &(x + k1 * (h / 2.0)));
            let k3 = f(t + h / 2.0, &(x + k2 * (h / 2.0)));
            let k4 = f(t + h, &(x + k3 * h));
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        out.push(x);
    }
    out
}

/// Largest error relative to the largest reference value, per physical
/// quantity (the state pairs i_f, v, i_g, v_pcc, i_fg), over a trajectory
/// (a pair that stays zero in the reference: its absolute error).
fn relative_errors(got: &[NetworkState], want: &[NetworkState]) -> [f64; N_PAIRS] {
    let mut out = [0.0; N_PAIRS];
    for (q, idx) in (0..N_STATES).step_by(2).enumerate() {
        let (mut err, mut scale) = (0.0f64, 0.0f64);
        for (g, w) in got.iter().zip(want) {
            for r in idx..idx + 2 {
                err = err.max((g[r] - w[r]).abs());
                scale = scale.max(w[r].abs());
            }
        }
        out[q] = if scale > 0.0 { err / scale } else { err };
    }
    out
}

/// Continuous source of a plant built from `grid`: V_hat (cos, sin)(omega t + phase).
fn source_of(grid: &GridParams) -> impl Fn(f64) -> Vector2<f64> {
    let (v_peak, w, ph) = (
        PEAK_PER_LL_RMS * grid.v_ll_rms_v,
        TAU * grid.f_hz,
        grid.phase_rad,
    );
    move |t| Vector2::new(v_peak * (w * t + ph).cos(), v_peak * (w * t + ph).sin())
}

/// An arbitrary converter voltage: positive sequence at 50 Hz plus a
/// negative-sequence 5th harmonic, sampled at `t`.
fn arbitrary_e(v_peak: f64) -> impl Fn(f64) -> Vector2<f64> {
    move |t| {
        let p = Complex64::from_polar(1.05 * v_peak, TAU * 50.0 * t + 0.9);
        let n = Complex64::from_polar(0.04 * v_peak, -TAU * 250.0 * t - 0.3);
        ab(p + n)
    }
}

fn exact_step_vs_rk4(
    filter: FilterParams,
    grid: GridParams,
    ts_s: f64,
    n: usize,
) -> [f64; N_PAIRS] {
    let plant = Plant::new(filter, grid, ts_s).unwrap();
    let model = continuous_model(&filter, &grid).unwrap();
    assert_eq!(&model, plant.model());
    plant_vs_rk4(plant, n, 32)
}

/// `n` exact steps of `plant` from rest against an RK4 of its continuous
/// model with `n_sub` steps per period.
fn plant_vs_rk4(mut plant: Plant, n: usize, n_sub: usize) -> [f64; N_PAIRS] {
    let (grid, ts_s) = (*plant.grid(), plant.ts_s());
    let e = arbitrary_e(PEAK_PER_LL_RMS * grid.v_ll_rms_v);
    let mut got = vec![network(&plant)];
    for k in 0..n {
        plant.step(abc(e(k as f64 * ts_s)));
        got.push(network(&plant));
    }
    let want = rk4(
        plant.model(),
        NetworkState::zeros(),
        ts_s,
        n,
        n_sub,
        |k, _| e(k as f64 * ts_s),
        source_of(&grid),
    );
    relative_errors(&got, &want)
}

#[test]
fn exact_step_matches_fine_rk4_with_pcc_capacitor() {
    // 0.2 s of Table I from rest: excites the 160 Hz anti-resonance.
    let err = exact_step_vs_rk4(
        table_i_filter(),
        table_i_grid(TABLE_I_C_G_F),
        TABLE_I_TS_S,
        800,
    );
    assert!(err.iter().all(|&e| e < 1e-6), "relative errors {err:?}");
}

#[test]
fn exact_step_matches_fine_rk4_without_pcc_capacitor() {
    let err = exact_step_vs_rk4(table_i_filter(), table_i_grid(0.0), TABLE_I_TS_S, 800);
    assert!(err[0] < 1e-6 && err[2] < 1e-6, "relative errors {err:?}");
}

#[test]
fn exact_step_matches_fine_rk4_on_the_lab_grid() {
    // 0.2 s at 50 kHz.
    let err = exact_step_vs_rk4(lab_filter(), lab_grid(), LAB_TS_S, 10_000);
    assert!(err.iter().all(|&e| e < 1e-6), "relative errors {err:?}");
}

#[test]
fn continuous_model_is_kirchhoffs_laws() {
    let (filter, grid) = (table_i_filter(), table_i_grid(TABLE_I_C_G_F));
    let m = continuous_model(&filter, &grid).unwrap();
    let x = NetworkState::from_column_slice(&[
        310.0, -95.0, 3.1e5, 1.2e5, 280.0, -60.0, 0.0, 0.0, 0.0, 0.0,
    ]);
    let (e, v_s) = (Vector2::new(3.3e5, -2.0e4), Vector2::new(3.2e5, 1.0e4));
    let dx = m.a * x + m.b_e * e + m.b_s * v_s;
    for ax in 0..2 {
        let (i_f, v, i_g) = (x[ax], x[2 + ax], x[4 + ax]);
        let di_f = (e[ax] - filter.r_f_ohm * i_f - v) / filter.l_f_h;
        let dv = (i_f - i_g) / grid.c_g_f;
        let di_g = (v - grid.r_g_ohm * i_g - v_s[ax]) / grid.l_g_h;
        assert!((dx[ax] - di_f).abs() <= 1e-12 * di_f.abs());
        assert!((dx[2 + ax] - dv).abs() <= 1e-12 * dv.abs());
        assert!((dx[4 + ax] - di_g).abs() <= 1e-12 * di_g.abs());
    }
}

#[test]
fn pcc_voltage_without_capacitor_is_the_inductive_divider() {
    let (filter, grid) = (table_i_filter(), table_i_grid(0.0));
    let mut plant = Plant::new(filter, grid, TABLE_I_TS_S).unwrap();
    let e = arbitrary_e(PEAK_PER_LL_RMS * grid.v_ll_rms_v);
    for k in 0..37 {
        plant.step(abc(e(k as f64 * TABLE_I_TS_S)));
    }
    // Sample with the voltage of the period that starts now.
    let e_next = e(37.0 * TABLE_I_TS_S);
    plant.hold_converter_voltage(abc(e_next));
    let m = plant.measure();
    let (i, v, i_g, v_s) = (
        clarke(m.i_abc_a),
        clarke(m.v_abc_v),
        clarke(m.i_g_abc_a),
        clarke(m.v_g_abc_v),
    );
    let (l, r) = (filter.l_f_h + grid.l_g_h, filter.r_f_ohm + grid.r_g_ohm);
    for ax in 0..2 {
        let di_dt = (e_next[ax] - v_s[ax] - r * i[ax]) / l;
        // KVL from the converter side and from the grid side.
        let v_conv = e_next[ax] - filter.r_f_ohm * i[ax] - filter.l_f_h * di_dt;
        let v_grid = v_s[ax] + grid.r_g_ohm * i[ax] + grid.l_g_h * di_dt;
        assert!(
            (v[ax] - v_conv).abs() < 1e-9 * v_s.norm(),
            "{} {}",
            v[ax],
            v_conv
        );
        assert!(
            (v[ax] - v_grid).abs() < 1e-9 * v_s.norm(),
            "{} {}",
            v[ax],
            v_grid
        );
        assert_eq!(i[ax], i_g[ax]);
    }
}

/// Complex phasor of the state for an input rotating at `omega`: the
/// state at time `t` is `x = Re(z) w_alpha(t) + Im(z) w_beta(t)`.
fn respond(z: &SMatrix<Complex64, N_STATES, 2>, col: usize, w: Vector2<f64>) -> NetworkState {
    NetworkState::from_fn(|r, _| z[(r, col)].re * w[0] + z[(r, col)].im * w[1])
}

fn energy_norm(x: &NetworkState, filter: &FilterParams, grid: &GridParams) -> f64 {
    // The L filter's: the v_pcc and i_fg slots are unused.
    let w = if grid.c_g_f > 0.0 {
        [filter.l_f_h, grid.c_g_f, grid.l_g_h, 0.0, 0.0]
    } else {
        [filter.l_f_h + grid.l_g_h, 0.0, 0.0, 0.0, 0.0]
    };
    (0..N_STATES)
        .map(|r| w[r / 2] * x[r] * x[r])
        .sum::<f64>()
        .sqrt()
}

#[test]
fn steady_state_is_a_periodic_orbit_of_the_continuous_network() {
    // Independent of the discretisation: fine RK4 of the continuous ODE
    // with the continuous sinusoidal e, over one fundamental period.
    for c_g_f in [TABLE_I_C_G_F, 0.0] {
        let (filter, grid) = (table_i_filter(), table_i_grid(c_g_f));
        let mut plant = Plant::new(filter, grid, TABLE_I_TS_S).unwrap();
        for _ in 0..123 {
            plant.step([0.0; 3]);
        }
        let t0 = plant.time_s();
        let e_phasor = plant.source_phasor_ab() * Complex64::from_polar(1.08, 0.35);
        plant.set_steady_state(e_phasor).unwrap();
        let x0 = network(&plant);
        let w = TAU * grid.f_hz;
        let e = |t: f64| ab(e_phasor * Complex64::from_polar(1.0, w * t));
        let v_s = source_of(&grid);
        // One period of 20 ms in 10 us RK4 steps.
        let traj = rk4(
            plant.model(),
            x0,
            0.02,
            1,
            2000,
            |_, t| e(t0 + t),
            |t| v_s(t0 + t),
        );
        let err = relative_errors(&traj[1..], &[x0]);
        assert!(err[0] < 1e-6 && err[2] < 1e-6, "C_g = {c_g_f}: {err:?}");
        if c_g_f > 0.0 {
            assert!(err[1] < 1e-6, "{err:?}");
        }
    }
}

#[test]
fn steady_state_survives_a_fundamental_matched_zoh_input_within_the_aliasing_bound() {
    // Applying e_k = E^ exp(j omega t_k) with E^ = E exp(j omega T/2)/sinc(omega T/2)
    // makes the staircase's fundamental exactly E exp(j omega t); its images are
    // E omega/Omega_m exp(j Omega_m t), Omega_m = omega + m omega_s. Sampled, they alias
    // onto omega, so the discrete periodic steady state is
    //   x_d(t_k) = x_c(t_k) + sum_{m != 0} H(j Omega_m) E omega/Omega_m exp(j omega t_k),
    // computed here from the continuous model only. The deviation from x_c is the
    // constant aliasing offset plus the decaying response to the initial mismatch,
    // which the passive network cannot amplify in the energy norm:
    //   ||x_k - x_c(t_k)||_W <= ||x_d - x_c||_W(t_0) + ||x_d - x_c||_W(t_k).
    for c_g_f in [TABLE_I_C_G_F, 0.0] {
        let (filter, grid) = (table_i_filter(), table_i_grid(c_g_f));
        let ts = TABLE_I_TS_S;
        let mut plant = Plant::new(filter, grid, ts).unwrap();
        let e_phasor = plant.source_phasor_ab() * Complex64::from_polar(1.1, 0.2);
        plant.set_steady_state(e_phasor).unwrap();
        let model = *plant.model();
        let w = TAU * grid.f_hz;
        let w_s = TAU / ts;
        let half = w * ts / 2.0;
        let e_hat = e_phasor * Complex64::from_polar(half / half.sin(), half);
        let gain_c = phasor_gains(&model, w).unwrap();
        // Images |m| <= 20 000; the i_f terms fall as 1/m^2, so the tail left
        // off is ~1e-4 of the first image.
        let (mut alias_cos, mut alias_sin) = (NetworkState::zeros(), NetworkState::zeros());
        for m in (1..=20_000i32).flat_map(|m| [m, -m]) {
            let big_w = w + m as f64 * w_s;
            let g = phasor_gains(&model, big_w).unwrap();
            let c = e_phasor * (w / big_w);
            alias_cos += respond(&g, 0, ab(c));
            alias_sin += respond(&g, 0, ab(c * Complex64::i()));
        }
        let aliasing = |t: f64| alias_cos * (w * t).cos() + alias_sin * (w * t).sin();
        let v_s = source_of(&grid);
        let continuous = |t: f64| {
            respond(&gain_c, 0, ab(e_phasor * Complex64::from_polar(1.0, w * t)))
                + respond(&gain_c, 1, v_s(t))
        };
        let scale = energy_norm(&continuous(0.0), &filter, &grid);
        let offset_0 = energy_norm(&aliasing(0.0), &filter, &grid);
        assert!(
            offset_0 < 1e-2 * scale,
            "ZOH aliasing offset {offset_0} vs {scale}"
        );
        let n = 8000; // 2 s: the slowest network mode has decayed by > 1e-6.
        let mut worst_ratio = 0.0f64;
        for k in 0..n {
            let t = k as f64 * ts;
            let x = network(&plant);
            let offset_k = energy_norm(&aliasing(t), &filter, &grid);
            let dev = energy_norm(&(x - continuous(t)), &filter, &grid);
            worst_ratio = worst_ratio.max(dev / (offset_0 + offset_k));
            let e_k = e_hat * Complex64::from_polar(1.0, w * t);
            plant.step(abc(ab(e_k)));
        }
        // The truncated image sum underestimates the offsets by ~1e-4 of themselves.
        assert!(
            worst_ratio <= 1.0 + 1e-3,
            "C_g = {c_g_f}: bound exceeded {worst_ratio}"
        );
        // And it settles exactly on the aliased phasor sum.
        let t = n as f64 * ts;
        let x_d = continuous(t) + aliasing(t);
        let err = energy_norm(&(network(&plant) - x_d), &filter, &grid);
        assert!(err < 1e-6 * scale, "C_g = {c_g_f}: {err} vs {scale}");
    }
}
