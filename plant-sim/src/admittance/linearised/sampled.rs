//! The sampled-data admittance of the linearised loop (module docs of
//! [`super`], "The sampled-data admittance"): the plant network's response
//! over a period to a continuous source perturbation, and `Y(e^{s T_s})`.

use super::*;

impl Linearised {
    /// `B_u(s)` of the module docs (10 x 2, network rows, alpha-beta pairs
    /// of the grid frame), for a source perturbation `U e^{s t}`.
    pub(super) fn source_input(&self, s: Complex64) -> SMatrix<Complex64, N_STATES, 2> {
        let t = self.ts_s;
        let w1 = self.omega_1_rad_s;
        let j = Complex64::new(0.0, 1.0);
        let m = |lambda: Complex64| {
            let mut f = SMatrix::<Complex64, { N_STATES + 2 }, { N_STATES + 2 }>::zeros();
            for r in 0..N_STATES {
                for c in 0..N_STATES {
                    f[(r, c)] = Complex64::new(self.model.a[(r, c)] * t, 0.0);
                }
                for c in 0..2 {
                    f[(r, N_STATES + c)] = Complex64::new(self.model.b_s[(r, c)] * t, 0.0);
                }
            }
            f[(N_STATES, N_STATES)] = lambda * t;
            f[(N_STATES + 1, N_STATES + 1)] = lambda * t;
            f.exp().fixed_view::<N_STATES, 2>(0, N_STATES).into_owned()
        };
        let half = Complex64::new(0.5, 0.0);
        let hj = j * 0.5;
        // P_+ = (I - jJ)/2, P_- = (I + jJ)/2, J = [0 -1; 1 0].
        let p_plus = Matrix2::new(half, hj, -hj, half);
        let p_minus = Matrix2::new(half, -hj, hj, half);
        let rot = Complex64::from_polar(1.0, -w1 * t);
        m(s + j * w1) * p_plus * rot + m(s - j * w1) * p_minus * rot.conj()
    }

    /// `[G_v; G_i](s)` (4 x 2): the sampled PCC voltage (V) and converter
    /// current (A) per volt of source perturbation along `d`, `q`.
    pub fn source_responses(&self, s: Complex64) -> Option<SMatrix<Complex64, 4, 2>> {
        let n = self.kept.len();
        let bu = self.source_input(s);
        let d = Complex64::new(self.d_v, 0.0);
        let mut b = DMatrix::<Complex64>::zeros(n, 2);
        for (k, &i) in self.kept.iter().enumerate() {
            for c in 0..2 {
                let net = if i < N_STATES {
                    bu[(i, c)]
                } else {
                    Complex64::new(0.0, 0.0)
                };
                b[(k, c)] = net + d * self.b_meas[(k, c)];
            }
        }
        let z = (s * self.ts_s).exp();
        let m = DMatrix::<Complex64>::from_fn(n, n, |r, c| {
            let id = if r == c { z } else { Complex64::new(0.0, 0.0) };
            id - Complex64::new(self.a[(r, c)], 0.0)
        });
        let x = m.lu().solve(&b)?;
        let cc = self.c.map(|v| Complex64::new(v, 0.0));
        let y = cc * x;
        let mut out = SMatrix::<Complex64, 4, 2>::zeros();
        for r in 0..4 {
            for c in 0..2 {
                out[(r, c)] = y[(r, c)];
            }
        }
        out[(0, 0)] += d;
        out[(1, 1)] += d;
        out.iter().all(|v| v.is_finite()).then_some(out)
    }

    /// `Y(e^{s T_s})` \[S\], eq. (ydef), from the source responses:
    /// `Y = -G_i G_v^-1`. NaN where undefined.
    pub fn y(&self, s: Complex64) -> Matrix2<Complex64> {
        let nan = Matrix2::from_element(Complex64::new(f64::NAN, f64::NAN));
        let Some(g) = self.source_responses(s) else {
            return nan;
        };
        let g_v = Matrix2::new(g[(0, 0)], g[(0, 1)], g[(1, 0)], g[(1, 1)]);
        let g_i = Matrix2::new(g[(2, 0)], g[(2, 1)], g[(3, 0)], g[(3, 1)]);
        crate::analysis::mat2::inverse(&g_v).map_or(nan, |gv| -(g_i * gv))
    }
}

impl Admittance for Linearised {
    fn y(&self, s: Complex64) -> Matrix2<Complex64> {
        Linearised::y(self, s)
    }
}
