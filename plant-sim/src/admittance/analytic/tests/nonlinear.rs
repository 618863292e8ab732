use super::*;

// ------------------------------------------------------------------
// An independent check of Y_outer: the nonlinear continuous-time loops
// (Park rotations, power products, the VA/PI/filter states as the
// firmware realises them, a 4th-order Pade delay), linearised by
// central differences, Y = -C (sI - A)^-1 B.
// ------------------------------------------------------------------

const N_PADE: usize = 4;
// Complex states (two reals each), then real ones.
const X_I: usize = 0; // converter current, grid frame [A]
const X_PI: usize = 2; // PI integrator [V]
const X_VFF: usize = 4; // feedforward filter of v [V]
const X_ZX: usize = 6; // VA: feedforward filter of x = v_r - v [V]
const X_ZA: usize = 8; // VA: real-pole section [A]
const X_ZC: usize = 10; // VA: complex-pole section [A]
const X_DELTA: usize = 12; // theta - omega_1 t [rad]
const X_WINT: usize = 13; // k_ip int (P_r - P) [rad/s]
const X_EINT: usize = 14; // k_iq int (Q_r - Q) [pu]
const X_PF: usize = 15; // filtered P [pu]
const X_QF: usize = 16; // filtered Q [pu]
const X_PADE: usize = 17; // Pade states (complex)
const N_X: usize = X_PADE + 2 * N_PADE;

struct Nonlinear {
    d: Design<f64>,
    va: VaContinuous<f64>,
    w1: f64,
    tau: f64,
    tau_c: f64,
    p_r: f64,
    q_r: f64,
    /// P/Q filter cut-off \[rad/s\] as given to the firmware.
    w_pq: Option<f64>,
    /// Monic Pade denominator (tau = 1), lowest power first, and output row.
    pade_a: [f64; N_PADE],
    pade_c: [f64; N_PADE],
    pade_d: f64,
}

fn cx(x: &[f64], k: usize) -> Complex64 {
    Complex64::new(x[k], x[k + 1])
}

fn put(dx: &mut [f64], k: usize, z: Complex64) {
    dx[k] = z.re;
    dx[k + 1] = z.im;
}

fn factorial(n: usize) -> f64 {
    (1..=n).map(|k| k as f64).product()
}

impl Nonlinear {
    fn new(d: &Design<f64>, op: &OperatingPoint, tau: f64, f_pq_filter_hz: f64) -> Self {
        let n = N_PADE;
        let c: Vec<f64> = (0..=n)
            .map(|k| {
                factorial(2 * n - k) * factorial(n)
                    / (factorial(2 * n) * factorial(k) * factorial(n - k))
            })
            .collect();
        let mut pade_a = [0.0; N_PADE];
        let mut pade_c = [0.0; N_PADE];
        let b_n = if n % 2 == 0 { 1.0 } else { -1.0 };
        for k in 0..n {
            pade_a[k] = c[k] / c[n];
            let b_k = if k % 2 == 0 { 1.0 } else { -1.0 } * c[k] / c[n];
            pade_c[k] = b_k - b_n * pade_a[k];
        }
        Self {
            d: *d,
            va: VaContinuous::new(d),
            w1: op.omega_1_rad_s,
            tau,
            tau_c: if d.delay_compensation {
                1.5 * d.ts_s
            } else {
                0.0
            },
            p_r: op.p_pu,
            q_r: op.q_pu,
            w_pq: (f_pq_filter_hz > 0.0).then_some(2.0 * PI * f_pq_filter_hz),
            pade_a,
            pade_c,
            pade_d: b_n,
        }
    }

    fn w_ff(&self) -> f64 {
        match self.d.feedforward {
            Feedforward::LowPass { f_ff_hz } => 2.0 * PI * f_ff_hz,
            _ => 0.0,
        }
    }

    /// dx/dt for state `x` and PCC voltage `v` (grid frame).
    fn f(&self, x: &[f64], v: Complex64) -> Vec<f64> {
        let d = &self.d;
        let g = &d.power;
        let va = &self.va;
        let mut dx = vec![0.0; N_X];
        let i = cx(x, X_I);
        let delta = x[X_DELTA];
        let park = Complex64::from_polar(1.0, -delta);
        let (v_c, i_c) = (v * park, i * park);
        let s_base = d.bases.v_peak_v * d.bases.i_peak_a;
        let pq = v_c * i_c.conj() / s_base;
        let (p_f, q_f) = match self.w_pq {
            Some(w) => {
                dx[X_PF] = w * (pq.re - x[X_PF]);
                dx[X_QF] = w * (pq.im - x[X_QF]);
                (x[X_PF], x[X_QF])
            }
            None => {
                dx[X_PF] = -x[X_PF];
                dx[X_QF] = -x[X_QF];
                (pq.re, pq.im)
            }
        };
        let omega = g.omega0_rad_s + (g.k_pp + g.r_a_p) * (self.p_r - p_f) + x[X_WINT];
        dx[X_DELTA] = omega - self.w1;
        dx[X_WINT] = g.k_ip * (self.p_r - p_f);
        dx[X_EINT] = g.k_iq * (self.q_r - q_f);
        let e_pu = g.e0_pu + x[X_EINT];
        // VA on x = v_r - v_c.
        let xe = Complex64::new(e_pu * d.bases.v_peak_v, 0.0) - v_c;
        let w_ff = self.w_ff();
        let z_x = cx(x, X_ZX);
        let g_e = match d.feedforward {
            Feedforward::Off => -xe,
            Feedforward::LowPass { .. } => z_x - xe,
            Feedforward::Unfiltered => Complex64::new(0.0, 0.0),
        };
        put(
            &mut dx,
            X_ZX,
            if w_ff > 0.0 { (xe - z_x) * w_ff } else { -z_x },
        );
        let z_c = cx(x, X_ZC);
        put(&mut dx, X_ZC, va.c.p * z_c + va.c.r * xe);
        let i_r = match va.design {
            VaDesign::Conventional => {
                put(&mut dx, X_ZA, -cx(x, X_ZA));
                z_c
            }
            VaDesign::Imc => {
                let z_a = cx(x, X_ZA);
                put(
                    &mut dx,
                    X_ZA,
                    -z_a * va.a + va.r_a * xe - g_e * (va.a * va.inv_k_p),
                );
                xe * va.d + g_e * va.inv_k_p + z_a + z_c
            }
        };
        // Feedforward, PI, decoupling.
        let z_v = cx(x, X_VFF);
        put(
            &mut dx,
            X_VFF,
            if w_ff > 0.0 { (v_c - z_v) * w_ff } else { -z_v },
        );
        let v_ff = match d.feedforward {
            Feedforward::Off => Complex64::new(0.0, 0.0),
            Feedforward::LowPass { .. } => z_v,
            Feedforward::Unfiltered => v_c,
        };
        let err = i_r - i_c;
        put(&mut dx, X_PI, err * d.k_i);
        let e_r = err * d.k_p + cx(x, X_PI) + J * (d.omega_g_rad_s * d.l_f_h) * i_c + v_ff;
        // Inverse Park (with the optional compensation), into the grid
        // frame, then the stationary-frame delay seen in the grid frame.
        let w = e_r * Complex64::from_polar(1.0, delta + self.tau_c * omega - self.w1 * self.tau);
        let e = if self.tau > 0.0 {
            let xi: Vec<Complex64> = (0..N_PADE).map(|k| cx(x, X_PADE + 2 * k)).collect();
            for k in 0..N_PADE - 1 {
                put(&mut dx, X_PADE + 2 * k, xi[k + 1] / self.tau);
            }
            let top: Complex64 = (0..N_PADE)
                .map(|k| xi[k] * -self.pade_a[k])
                .sum::<Complex64>()
                + w;
            put(&mut dx, X_PADE + 2 * (N_PADE - 1), top / self.tau);
            (0..N_PADE)
                .map(|k| xi[k] * self.pade_c[k])
                .sum::<Complex64>()
                + w * self.pade_d
        } else {
            for k in 0..N_PADE {
                put(&mut dx, X_PADE + 2 * k, -cx(x, X_PADE + 2 * k));
            }
            w
        };
        let di = (e - v - Complex64::new(d.r_f_ohm, self.w1 * d.l_f_h) * i) / d.l_f_h;
        put(&mut dx, X_I, di);
        dx
    }

    /// The equilibrium implied by the operating point.
    fn equilibrium(&self, op: &OperatingPoint) -> Vec<f64> {
        let d = &self.d;
        let va = &self.va;
        let mut x = vec![0.0; N_X];
        put(&mut x, X_I, op.i_a);
        x[X_WINT] = self.w1 - d.power.omega0_rad_s;
        x[X_EINT] = op.e_pu - d.power.e0_pu;
        x[X_PF] = if self.w_pq.is_some() { op.p_pu } else { 0.0 };
        x[X_QF] = if self.w_pq.is_some() { op.q_pu } else { 0.0 };
        let xe = Complex64::new(op.e_pu * d.bases.v_peak_v, 0.0) - op.v_v;
        let lp = matches!(d.feedforward, Feedforward::LowPass { .. });
        if lp {
            put(&mut x, X_ZX, xe);
            put(&mut x, X_VFF, op.v_v);
        }
        let g_e = if d.feedforward == Feedforward::Off {
            -xe
        } else {
            Complex64::new(0.0, 0.0)
        };
        if va.design == VaDesign::Imc {
            put(
                &mut x,
                X_ZA,
                (va.r_a * xe - g_e * (va.a * va.inv_k_p)) / va.a,
            );
        }
        put(&mut x, X_ZC, -va.c.r * xe / va.c.p);
        let v_ff = d.feedforward.eval(Complex64::new(0.0, 0.0)) * op.v_v;
        let e_r0 = op.e_v * Complex64::from_polar(1.0, self.w1 * (self.tau - self.tau_c));
        put(
            &mut x,
            X_PI,
            e_r0 - J * (d.omega_g_rad_s * d.l_f_h) * op.i_a - v_ff,
        );
        if self.tau > 0.0 {
            put(&mut x, X_PADE, op.e_v / self.pade_a[0]);
        }
        x
    }

    /// Typical magnitude of each state (finite-difference steps, checks).
    fn scales(&self) -> Vec<f64> {
        let (v_b, i_b) = (self.d.bases.v_peak_v, self.d.bases.i_peak_a);
        (0..N_X)
            .map(|k| match k {
                X_DELTA | X_EINT | X_PF | X_QF => 1.0,
                X_WINT => self.d.power.omega0_rad_s,
                // Currents: i and the VA's two sections.
                k if k < X_PI || (X_ZA..X_DELTA).contains(&k) => i_b,
                // Voltages: PI integrator, both feedforward filters, Pade.
                _ => v_b,
            })
            .collect()
    }

    /// Y(s) of the linearisation at `x0`, `v0`.
    fn y(&self, x0: &[f64], v0: Complex64, freqs: &[f64]) -> Vec<M2> {
        let sc = self.scales();
        let mut a = DMatrix::<f64>::zeros(N_X, N_X);
        for k in 0..N_X {
            let h = 1e-7 * sc[k];
            let (mut xp, mut xm) = (x0.to_vec(), x0.to_vec());
            xp[k] += h;
            xm[k] -= h;
            let (fp, fm) = (self.f(&xp, v0), self.f(&xm, v0));
            for r in 0..N_X {
                a[(r, k)] = (fp[r] - fm[r]) / (2.0 * h);
            }
        }
        let mut b = DMatrix::<f64>::zeros(N_X, 2);
        let h = 1e-7 * self.d.bases.v_peak_v;
        for (k, dv) in [Complex64::new(h, 0.0), Complex64::new(0.0, h)]
            .into_iter()
            .enumerate()
        {
            let (fp, fm) = (self.f(x0, v0 + dv), self.f(x0, v0 - dv));
            for r in 0..N_X {
                b[(r, k)] = (fp[r] - fm[r]) / (2.0 * h);
            }
        }
        // Equilibrium check: the Newton step to the true equilibrium is tiny.
        let f0 = DMatrix::from_column_slice(N_X, 1, &self.f(x0, v0));
        let step = a.clone().lu().solve(&f0).expect("regular linearisation");
        for k in 0..N_X {
            assert!(
                step[k].abs() < 1e-9 * sc[k],
                "state {k} off equilibrium by {}",
                step[k]
            );
        }
        let ac = a.map(|z| Complex64::new(z, 0.0));
        let bc = b.map(|z| Complex64::new(z, 0.0));
        freqs
            .iter()
            .map(|&f| {
                let m = DMatrix::<Complex64>::identity(N_X, N_X) * s_of_hz(f) - &ac;
                let t = m.lu().solve(&bc).expect("s not a pole");
                -Matrix2::new(t[(X_I, 0)], t[(X_I, 1)], t[(X_I + 1, 0)], t[(X_I + 1, 1)])
            })
            .collect()
    }
}

#[test]
fn outer_admittance_equals_the_numerical_linearisation_of_the_nonlinear_loops() {
    struct Case {
        base: Params<f64>,
        va: VaDesign,
        ff: Feedforward<f64>,
        tau: f64,
        f_pq_filter_hz: f64,
        compensation: bool,
        f_grid_hz: f64,
        pq: (f64, f64),
    }
    let cases = [
        Case {
            base: TABLE_I,
            va: VaDesign::Imc,
            ff: low_pass(50.0),
            tau: 0.0,
            f_pq_filter_hz: 0.0,
            compensation: false,
            f_grid_hz: 50.0,
            pq: (0.5, 0.3),
        },
        Case {
            base: TABLE_I,
            va: VaDesign::Conventional,
            ff: low_pass(1500.0),
            tau: 375e-6,
            f_pq_filter_hz: 0.0,
            compensation: false,
            f_grid_hz: 50.0,
            pq: (0.5, 0.3),
        },
        Case {
            base: TABLE_I,
            va: VaDesign::Imc,
            ff: low_pass(1500.0),
            tau: 375e-6,
            f_pq_filter_hz: 100.0,
            compensation: true,
            f_grid_hz: 50.2,
            pq: (-0.3, 0.2),
        },
        Case {
            base: TABLE_I,
            va: VaDesign::Conventional,
            ff: Feedforward::Off,
            tau: 0.0,
            f_pq_filter_hz: 60.0,
            compensation: false,
            f_grid_hz: 49.9,
            pq: (0.7, -0.1),
        },
        Case {
            base: TABLE_II_5KW,
            va: VaDesign::Imc,
            ff: Feedforward::Unfiltered,
            tau: 30e-6,
            f_pq_filter_hz: 0.0,
            compensation: false,
            f_grid_hz: 50.0,
            pq: (0.5, 0.3),
        },
    ];
    for (n, c) in cases.iter().enumerate() {
        let mut p = c.base;
        p.va = c.va;
        p.feedforward = c.ff;
        p.f_pq_filter_hz = c.f_pq_filter_hz;
        p.delay_compensation = c.compensation;
        let d = p.design().unwrap();
        let z_b = d.bases.z_ohm;
        let l_b = z_b / d.bases.omega_rad_s;
        // Table I: the SCR-18 grid; Table II: its lab grid scaled to the base.
        let grid = GridParams {
            l_g_h: 0.0554 * l_b,
            r_g_ohm: 0.05 * 0.0554 * z_b,
            c_g_f: if c.tau > 100e-6 {
                1.75 / (z_b * d.bases.omega_rad_s)
            } else {
                0.0
            },
            v_ll_rms_v: p.v_base_ll_rms_v,
            f_hz: c.f_grid_hz,
            phase_rad: 0.0,
        };
        let op = OperatingPoint::solve(&d, &grid, c.pq.0, c.pq.1).unwrap();
        let model = OuterLoops::new(&d, &op, c.tau).unwrap();
        let nl = Nonlinear::new(&d, &op, c.tau, c.f_pq_filter_hz);
        // The 4th-order Pade is good to ~1e-8 up to omega tau ~ 1.2.
        let f_max = if c.tau > 0.0 {
            (1.2 / (2.0 * PI * c.tau)).min(2000.0)
        } else {
            2000.0
        };
        let freqs = log_space(0.05, f_max, 80);
        let y_num = nl.y(&nl.equilibrium(&op), op.v_v, &freqs);
        let mut worst: f64 = 0.0;
        for (f, y) in freqs.iter().zip(&y_num) {
            let err = rel_diff(&model.y(s_of_hz(*f)), y);
            worst = worst.max(err);
            assert!(
                err < 1e-6,
                "case {n} at {f} Hz: {err}\n{}\n{}",
                model.y(s_of_hz(*f)),
                y
            );
        }
        eprintln!("case {n}: Y_outer vs numerical linearisation, worst relative difference {worst:.2e} up to {f_max:.0} Hz");
    }
}
