//! A minimal closed loop for the unit tests: the filter `L_f`, `R_f`
//! between the converter and an ideal (stiff, balanced) grid source that is
//! also the PCC, so the controller's own limits and loops can be checked
//! without the plant simulator (which depends on this crate, not the other
//! way round). The converter voltage computed at `t_k` is applied over
//! `[t_{k+1}, t_{k+2})` (`tau_d = 1.5 T_s`), the filter is integrated with
//! 16 RK4 sub-steps per period. Test-only.

use crate::controller::{Controller, Measurements, Output};
use crate::transforms::{clarke, inv_clarke};
use num_complex::Complex;

/// Filter, grid source and the delayed converter voltage (alpha-beta, SI).
pub(crate) struct Bench {
    pub ctrl: Controller<f64>,
    /// Filter current (alpha-beta) \[A\].
    pub i_ab: Complex<f64>,
    l_h: f64,
    r_ohm: f64,
    ts_s: f64,
    /// Grid source: amplitude \[V peak\], angle \[rad\], frequency \[rad/s\].
    pub v_g_v: f64,
    pub theta_g_rad: f64,
    pub omega_g_rad_s: f64,
    /// Unbalance: the negative-sequence amplitude \[V peak\] (0: balanced).
    pub v_neg_v: f64,
    /// Converter voltage computed last tick, applied over this period.
    e_prev: Complex<f64>,
    pub v_dc_v: f64,
    pub last: Option<Output<f64>>,
}

impl Bench {
    pub fn new(ctrl: Controller<f64>) -> Self {
        let d = *ctrl.design();
        let v_g_v = d.bases.v_peak_v;
        Self {
            ctrl,
            i_ab: Complex::new(0.0, 0.0),
            l_h: d.l_f_h,
            r_ohm: d.r_f_ohm,
            ts_s: d.ts_s,
            v_g_v,
            theta_g_rad: 0.0,
            omega_g_rad_s: d.bases.omega_rad_s,
            v_neg_v: 0.0,
            e_prev: Complex::new(v_g_v, 0.0),
            v_dc_v: 2.5 * v_g_v,
            last: None,
        }
    }

    fn v_grid(&self, theta: f64) -> Complex<f64> {
        Complex::from_polar(self.v_g_v, theta) + Complex::from_polar(self.v_neg_v, -theta)
    }

    /// The measurements at the present instant.
    pub fn measure(&self) -> Measurements<f64> {
        Measurements {
            i_abc_a: inv_clarke(self.i_ab),
            v_abc_v: inv_clarke(self.v_grid(self.theta_g_rad)),
            v_dc_v: self.v_dc_v,
        }
    }

    /// One control period: measure, tick, integrate the filter.
    pub fn step(&mut self) -> Output<f64> {
        let out = self.ctrl.tick(&self.measure());
        let e = if out.gates_enabled {
            let e_abc = out.duty.map(|d| (d - 0.5) * self.v_dc_v);
            clarke(&e_abc)
        } else {
            // Gates off: hold the current at zero (an open branch).
            self.i_ab = Complex::new(0.0, 0.0);
            self.v_grid(self.theta_g_rad + self.omega_g_rad_s * self.ts_s)
        };
        let e_apply = core::mem::replace(&mut self.e_prev, e);
        if out.gates_enabled {
            let n = 16;
            let h = self.ts_s / f64::from(n);
            let (v_g, v_n, r, l) = (self.v_g_v, self.v_neg_v, self.r_ohm, self.l_h);
            let f = |th: f64, i: Complex<f64>| {
                let v = Complex::from_polar(v_g, th) + Complex::from_polar(v_n, -th);
                (e_apply - v - i * r) / l
            };
            for k in 0..n {
                let th = self.theta_g_rad + self.omega_g_rad_s * h * f64::from(k);
                let w = self.omega_g_rad_s * h;
                let k1 = f(th, self.i_ab);
                let k2 = f(th + w / 2.0, self.i_ab + k1 * (h / 2.0));
                let k3 = f(th + w / 2.0, self.i_ab + k2 * (h / 2.0));
                let k4 = f(th + w, self.i_ab + k3 * h);
                self.i_ab += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            }
        }
        self.theta_g_rad += self.omega_g_rad_s * self.ts_s;
        self.last = Some(out);
        out
    }

    /// Seconds to periods.
    pub fn ticks(&self, t_s: f64) -> usize {
        (t_s / self.ts_s).round() as usize
    }
}
