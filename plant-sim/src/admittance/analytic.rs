//! Analytic (continuous, s-domain) dq admittance of the converter: `Y_inner`
//! of eq. (y), and `Y_outer`, the same with the power loops the firmware
//! implements (`gfm_firmware::power_loops`), linearised at an
//! [`OperatingPoint`]. The derivation, with every sign, is in
//! `docs/admittance-model.md`; the summary:
//!
//! ```text
//! plant (grid frame):   G_Lf i = e - v                                   eq. (GLf)
//! delay:                e = G_del (e_r + j e_r0 (1 + s tau_c) theta)     eq. (Gdel)
//! Park at theta:        v_c = v - j v0 theta,   i_c = i - j i0 theta
//! VA:                   i_r = G_va (v_r - v_c),  v_r = V_base (E + j0)
//! PI + dec + ff:        e_r = G_ireg (i_r - i_c) - G_dec i_c + G_ff v_c
//! powers [pu]:          P = G_vp v + G_ip i,     Q = G_vq v + G_iq i
//! angle:                theta = -H_pq (k_pp + R_a^p + k_ip/s)/s P
//! back-EMF [pu]:        E = -H_pq k_iq/s Q
//! ```
//!
//! Eliminating `theta` and `E` (scalars) leaves a 2x2 problem:
//!
//! ```text
//! Y_outer = A^-1 B
//! A = G + G_del (G_p m_th G_ip + G_q m_E G_iq),   G = G_Lf + G_del (G_ireg + G_dec)
//! B = N + G_del (G_p m_th G_vp + G_q m_E G_vq),   N = I + G_del G_ireg G_va - G_del G_ff
//! m_th = j e_r0 (1 + s tau_c) - G_ff j v0 + (G_ireg + G_dec) j i0 + G_ireg G_va j v0
//! m_E  = G_ireg G_va [V_base, 0]^T
//! ```
//!
//! With the outer-loop gains zero, `A = G`, `B = N` and `Y_outer = G^-1 N =
//! Y_inner` exactly (the paper's remark below eq. y_outer).
//!
//! Approximations: every block is its continuous design (the firmware's
//! Tustin sections are the bilinear images of these, exact at DC and close
//! well below `f_s/2`: at `f` the discrete response equals the continuous one
//! at `(f_s/pi) tan(pi f/f_s)`, e.g. 1273 Hz for 1 kHz at 4 kHz); the
//! forward-Euler integrators of the power loops are `1/s`; the 1.5-sample
//! computation-plus-PWM delay is the pure delay `tau_d`; no limiter or clamp
//! is active at the operating point (checked by [`OperatingPoint`]).

use super::{sweep_at, Admittance, SweepRow};
use crate::analysis::mat2;
use crate::plant::network::y_grid_dq;
use crate::plant::{GridParams, Topology};
use gfm_firmware::{Design, FirstOrder, Section, VaContinuous};
use nalgebra::{Matrix2, Vector2};
use num_complex::Complex64;
use std::fmt;

const J: Complex64 = Complex64 { re: 0.0, im: 1.0 };
const ONE: Complex64 = Complex64 { re: 1.0, im: 0.0 };
use gfm_firmware::PEAK_PER_LL_RMS;

/// Why an analytic model or operating point could not be built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AnalyticError {
    /// The delay `tau_d` is negative or not finite.
    InvalidDelay {
        /// The refused value \[s\].
        tau_d_s: f64,
    },
    /// A grid or operating-point input is unusable (`name` as the field).
    InvalidInput {
        /// Field name.
        name: &'static str,
        /// The refused value.
        value: f64,
        /// The bound it misses (`finite`, `finite and > 0`, ...).
        need: &'static str,
    },
    /// No steady state was found: the requested power exceeds what the
    /// converter and grid can transfer, or Newton did not converge.
    NoSteadyState {
        /// Remaining `|S - (P_r + j Q_r)|` \[pu\].
        residual_pu: f64,
    },
    /// The steady state needs a clamped or limited signal, so the linear
    /// model does not describe the firmware there.
    Saturated {
        /// Which signal (`"E"`, `"omega - omega_0"`, `"|i_r|"`).
        signal: &'static str,
        /// Its steady value \[pu, rad/s or A\].
        value: f64,
        /// The limit it reaches \[same unit\].
        limit: f64,
    },
}

impl fmt::Display for AnalyticError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            AnalyticError::InvalidDelay { tau_d_s } => {
                write!(f, "delay tau_d = {tau_d_s} s: must be finite and >= 0")
            }
            AnalyticError::InvalidInput { name, value, need } => {
                write!(f, "`{name}` = {value}: must be {need}")
            }
            AnalyticError::NoSteadyState { residual_pu } => write!(
                f,
                "no steady state for the requested P_r, Q_r on this grid (power mismatch {residual_pu:.3e} pu)"
            ),
            AnalyticError::Saturated { signal, value, limit } => write!(
                f,
                "steady state needs {signal} = {value} beyond its limit {limit}: the linear model does not apply"
            ),
        }
    }
}

impl std::error::Error for AnalyticError {}

fn check_delay(tau_d_s: f64) -> Result<f64, AnalyticError> {
    if tau_d_s.is_finite() && tau_d_s >= 0.0 {
        Ok(tau_d_s)
    } else {
        Err(AnalyticError::InvalidDelay { tau_d_s })
    }
}

/// dq matrix of the complex-vector transfer function `g` at `s`.
fn dq(g: impl Fn(Complex64) -> Complex64, s: Complex64) -> Matrix2<Complex64> {
    mat2::complex_vector_to_dq(g(s), g(s.conj()))
}

/// A dq 2-vector (column) of a complex vector `x_d + j x_q`.
fn col(x: Complex64) -> Vector2<Complex64> {
    Vector2::new(Complex64::new(x.re, 0.0), Complex64::new(x.im, 0.0))
}

fn nan_matrix() -> Matrix2<Complex64> {
    Matrix2::from_element(Complex64::new(f64::NAN, f64::NAN))
}

/// The blocks of Fig. 1(c) as dq matrices at one `s` \[SI units\].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InnerBlocks {
    /// `G_Lf = s L_f + R_f + j omega_1 L_f` \[Ohm\], eq. (GLf).
    pub g_lf: Matrix2<Complex64>,
    /// `G_del = exp(-(s + j omega_1) tau_d + j omega_1 tau_c)`, eq. (Gdel);
    /// `tau_c = 1.5 T_s` with the firmware's output-angle delay
    /// compensation, else 0.
    pub g_del: Matrix2<Complex64>,
    /// `G_ireg = k_p + k_i/s` \[Ohm\], eq. (Gireg).
    pub g_ireg: Matrix2<Complex64>,
    /// `G_dec = -j omega_g L_f` \[Ohm\], eq. (Gdec) (the firmware adds
    /// `-G_dec i = +j omega_g L_f i`).
    pub g_dec: Matrix2<Complex64>,
    /// `G_ff`, eq. (Gff), from `Feedforward::eval`.
    pub g_ff: Matrix2<Complex64>,
    /// `G_va` \[S\] of the design, from `VaContinuous::eval` (eq. Gvreg_conv
    /// or Gvreg_prop).
    pub g_va: Matrix2<Complex64>,
}

impl InnerBlocks {
    /// `G = G_Lf + G_del (G_dec + G_ireg)` \[Ohm\].
    pub fn g(&self) -> Matrix2<Complex64> {
        self.g_lf + self.g_del * (self.g_dec + self.g_ireg)
    }

    /// `N = I + G_del G_ireg G_va - G_del G_ff`, the right factor of eq. (y).
    pub fn n(&self) -> Matrix2<Complex64> {
        Matrix2::identity() + self.g_del * self.g_ireg * self.g_va - self.g_del * self.g_ff
    }

    /// `Y_o = G^-1 (I - G_del G_ff)` \[S\], eq. (yo).
    pub fn y_o(&self) -> Matrix2<Complex64> {
        mat2::inverse(&self.g()).map_or_else(nan_matrix, |gi| {
            gi * (Matrix2::identity() - self.g_del * self.g_ff)
        })
    }

    /// `H_iref = G^-1 G_del G_ireg`, eq. (hiref).
    pub fn h_iref(&self) -> Matrix2<Complex64> {
        mat2::inverse(&self.g()).map_or_else(nan_matrix, |gi| gi * self.g_del * self.g_ireg)
    }
}

/// The inner loops of Fig. 1(b): VA, PI current control with decoupling,
/// voltage feedforward, delay and the filter inductor, without the power
/// loops (`theta_hat = 0`, `v_r_hat = 0`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InnerLoops {
    design: Design<f64>,
    va: VaContinuous<f64>,
    tau_d_s: f64,
    tau_c_s: f64,
    omega_1_rad_s: f64,
}

impl InnerLoops {
    /// The inner loops of `design` (its VA design and feedforward) with the
    /// delay `tau_d_s` \[s\] (`0`: `G_del = I`; the firmware's is
    /// `1.5 T_s`), in a frame at `design.omega_g_rad_s`.
    pub fn new(design: &Design<f64>, tau_d_s: f64) -> Result<Self, AnalyticError> {
        Ok(Self::at_frame_frequency(
            design,
            check_delay(tau_d_s)?,
            design.omega_g_rad_s,
        ))
    }

    /// As [`InnerLoops::new`], the plant and the delay's rotation at the
    /// frame frequency `omega_1_rad_s` (the grid's) instead of the
    /// controller's nominal `omega_g` (the decoupling and `G_va` keep
    /// `omega_g`, as in the firmware). No validation.
    fn at_frame_frequency(design: &Design<f64>, tau_d_s: f64, omega_1_rad_s: f64) -> Self {
        Self {
            design: *design,
            va: VaContinuous::new(design),
            tau_d_s,
            tau_c_s: if design.delay_compensation {
                1.5 * design.ts_s
            } else {
                0.0
            },
            omega_1_rad_s,
        }
    }

    /// The design the model was built from.
    pub fn design(&self) -> &Design<f64> {
        &self.design
    }

    /// The delay `tau_d` \[s\].
    pub fn tau_d_s(&self) -> f64 {
        self.tau_d_s
    }

    /// Every block at `s` (complex-vector transfer functions mapped to dq
    /// matrices).
    pub fn blocks(&self, s: Complex64) -> InnerBlocks {
        let d = &self.design;
        let w1 = self.omega_1_rad_s;
        let (tau, tau_c) = (self.tau_d_s, self.tau_c_s);
        InnerBlocks {
            g_lf: dq(|s| s * d.l_f_h + Complex64::new(d.r_f_ohm, w1 * d.l_f_h), s),
            g_del: dq(|s| (-(s + J * w1) * tau + J * (w1 * tau_c)).exp(), s),
            g_ireg: dq(|s| d.k_i / s + d.k_p, s),
            g_dec: dq(|_| Complex64::new(0.0, -d.omega_g_rad_s * d.l_f_h), s),
            g_ff: dq(|s| d.feedforward.eval(s), s),
            g_va: dq(|s| self.va.eval(s), s),
        }
    }

    /// `Y_inner(s)` of eq. (y) \[S\]:
    /// `(G_Lf + G_del (G_dec + G_ireg))^-1 (I + G_del G_ireg G_va - G_del G_ff)`.
    /// Non-finite at a pole (`s = 0` is one: the PI integrator).
    pub fn y(&self, s: Complex64) -> Matrix2<Complex64> {
        let b = self.blocks(s);
        mat2::inverse(&b.g()).map_or_else(nan_matrix, |gi| gi * b.n())
    }
}

impl Admittance for InnerLoops {
    fn y(&self, s: Complex64) -> Matrix2<Complex64> {
        InnerLoops::y(self, s)
    }
}

/// `Y_inner(s)` of eq. (y) \[S\] for `design` with delay `tau_d_s` \[s\]
/// (`0` gives `G_del = I`). A negative or non-finite delay gives NaN.
///
/// ```
/// use gfm_firmware::{y_v, TABLE_I};
/// use num_complex::Complex64;
/// use plant_sim::admittance::{s_of_hz, y_inner};
/// // Table I uses the IMC design: without delay Y_inner is the target Y_v.
/// let d = TABLE_I.design().unwrap();
/// let s = s_of_hz(300.0);
/// let y = y_inner(&d, 0.0, s);
/// let target = y_v(&d, s); // complex-vector form: Y_dd = (Y_v(s) + conj Y_v(conj s))/2
/// let y_dd = (target + y_v(&d, s.conj()).conj()) * 0.5;
/// assert!((y[(0, 0)] - y_dd).norm() < 1e-12 * y_dd.norm());
/// ```
pub fn y_inner(design: &Design<f64>, tau_d_s: f64, s: Complex64) -> Matrix2<Complex64> {
    match check_delay(tau_d_s) {
        Ok(tau) => InnerLoops::at_frame_frequency(design, tau, design.omega_g_rad_s).y(s),
        Err(_) => nan_matrix(),
    }
}

/// Grid admittance seen from the PCC \[S\] of the L filter, `i_g = Y_g v`
/// (current into the grid: the shunt `C_g` plus the `R_g`-`L_g` branch to
/// the source, source voltage held), in the dq frame at the grid frequency
/// `omega_1 = 2 pi f_hz`:
///
/// ```text
/// Y_g(s) = (s + j omega_1) C_g + 1 / ((s + j omega_1) L_g + R_g)
/// ```
///
/// [`y_grid_dq`] for any topology (seen from the node the controller
/// measures).
pub fn y_grid(grid: &GridParams, s: Complex64) -> Matrix2<Complex64> {
    y_grid_dq(&Topology::L, grid, s)
}

impl Admittance for GridParams {
    fn y(&self, s: Complex64) -> Matrix2<Complex64> {
        y_grid(self, s)
    }
}

/// A steady state of converter, virtual admittance and grid, about which
/// [`OuterLoops`] is linearised. SI units; complex values are dq vectors
/// `d + j q` in the controller frame, whose d axis carries `v_r = E + j0`
/// (at the operating point the controller frame is the grid dq frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OperatingPoint {
    /// Frame (grid) frequency `omega_1` \[rad/s\]: the controller's steady `omega`.
    pub omega_1_rad_s: f64,
    /// PCC voltage `v0` \[V, peak phase\].
    pub v_v: Complex64,
    /// Converter current `i0` \[A, peak\].
    pub i_a: Complex64,
    /// Converter (switched-node, averaged) voltage `e0 = v0 + (R_f + j omega_1 L_f) i0` \[V\].
    pub e_v: Complex64,
    /// Back-EMF `E` \[pu\] (`v_r = E V_base + j0`).
    pub e_pu: f64,
    /// Active power `P = v_d i_d + v_q i_q` \[pu\].
    pub p_pu: f64,
    /// Reactive power `Q = v_q i_d - v_d i_q` \[pu\].
    pub q_pu: f64,
    /// Grid source voltage in the controller frame \[V\], when solved from a grid.
    pub v_source_v: Option<Complex64>,
}

impl OperatingPoint {
    /// The operating point with PCC voltage `v_v` and converter current
    /// `i_a` given in **any** dq frame at the frame frequency `omega_1_rad_s`;
    /// rotated into the controller frame, where the VA's steady state
    /// `i0 = G_va(0) (E V_base - v0)` puts `E` on the d axis.
    ///
    /// Checks that the firmware holds this point without clamping: `E` in
    /// `(E_min, E_max)`, `|omega_1 - omega_0|` below the frequency clamp
    /// (the integrator then holds `omega_1 - omega_0`), `|i0|` below the
    /// current-reference limit. (The modulator limit needs `V_dc` and is not
    /// checked.)
    pub fn from_pcc(
        design: &Design<f64>,
        v_v: Complex64,
        i_a: Complex64,
        omega_1_rad_s: f64,
    ) -> Result<Self, AnalyticError> {
        for (name, x) in [
            ("v_v.re", v_v.re),
            ("v_v.im", v_v.im),
            ("i_a.re", i_a.re),
            ("i_a.im", i_a.im),
        ] {
            if !x.is_finite() {
                return Err(AnalyticError::InvalidInput {
                    name,
                    value: x,
                    need: "finite",
                });
            }
        }
        if !(omega_1_rad_s.is_finite() && omega_1_rad_s > 0.0) {
            return Err(AnalyticError::InvalidInput {
                name: "omega_1_rad_s",
                value: omega_1_rad_s,
                need: "finite and > 0",
            });
        }
        let y_va0 = VaContinuous::new(design).eval(Complex64::new(0.0, 0.0));
        let emf = v_v + i_a / y_va0;
        if emf.norm() == 0.0 {
            return Err(AnalyticError::InvalidInput {
                name: "|v_r|",
                value: 0.0,
                need: "non-zero (the back-EMF sets the dq frame)",
            });
        }
        let rot = emf.conj() / emf.norm();
        let (v, i) = (v_v * rot, i_a * rot);
        let b = &design.bases;
        let e_pu = emf.norm() / b.v_peak_v;
        let s_pu = v * i.conj() / (b.v_peak_v * b.i_peak_a);
        let g = &design.power;
        let sat = |signal, value: f64, lo: f64, hi: f64| {
            if value > lo && value < hi {
                Ok(())
            } else {
                let limit = if value <= lo { lo } else { hi };
                Err(AnalyticError::Saturated {
                    signal,
                    value,
                    limit,
                })
            }
        };
        sat("E", e_pu, g.e_min_pu, g.e_max_pu)?;
        let dw = omega_1_rad_s - g.omega0_rad_s;
        sat(
            "omega - omega_0",
            dw,
            -g.d_omega_max_rad_s,
            g.d_omega_max_rad_s,
        )?;
        sat("|i_r|", i.norm(), f64::NEG_INFINITY, design.limits.i_ref_a)?;
        Ok(Self {
            omega_1_rad_s,
            v_v: v,
            i_a: i,
            e_v: v + i * Complex64::new(design.r_f_ohm, omega_1_rad_s * design.l_f_h),
            e_pu,
            p_pu: s_pu.re,
            q_pu: s_pu.im,
            v_source_v: None,
        })
    }

    /// Solves the steady state of converter and grid for the power
    /// references `p_r_pu`, `q_r_pu` (the integral actions of both power
    /// loops make `P = P_r`, `Q = Q_r`; the PI current loop makes `i = i_r`).
    ///
    /// Unknowns `E` and the source angle `phi` (`v_s = V_s e^{j phi}` in the
    /// controller frame); for given `(E, phi)` the network is linear:
    ///
    /// ```text
    /// i0 = Y_va (E V_base - v0),   Y_va = G_va(0) = Y_v(0) = 1/(R_v + j omega_g L_v)
    /// i0 = (v0 - v_s)/Z_g + j omega_1 C_g v0,   Z_g = R_g + j omega_1 L_g
    /// => v0 = (Y_va E V_base + v_s/Z_g) / (Y_va + 1/Z_g + j omega_1 C_g)
    /// ```
    ///
    /// for the L filter (`v0` the PCC voltage); with another topology `Z_g`
    /// and `j omega_1 C_g` are its series branch and shunt seen from the
    /// node the controller measures ([`solve_network`](Self::solve_network),
    /// [`Topology::closure`]); and Newton's method on `S(E, phi) = v0 conj(i0) = P_r + j Q_r` (analytic
    /// Jacobian, steps limited) from `E = E_0`, `phi = 0` finds the
    /// high-voltage (stable) solution. The frame frequency is the grid's
    /// (`omega_1 = 2 pi grid.f_hz`).
    ///
    /// ```
    /// use gfm_firmware::TABLE_I;
    /// use plant_sim::admittance::OperatingPoint;
    /// use plant_sim::plant::GridParams;
    /// let d = TABLE_I.design().unwrap();
    /// let grid = GridParams { l_g_h: 0.282, r_g_ohm: 4.44, c_g_f: 3.5e-6, v_ll_rms_v: 400e3, f_hz: 50.0, phase_rad: 0.0 };
    /// let op = OperatingPoint::solve(&d, &grid, 0.5, 0.3).unwrap();
    /// assert!((op.p_pu - 0.5).abs() < 1e-9 && (op.q_pu - 0.3).abs() < 1e-9);
    /// ```
    pub fn solve(
        design: &Design<f64>,
        grid: &GridParams,
        p_r_pu: f64,
        q_r_pu: f64,
    ) -> Result<Self, AnalyticError> {
        Self::solve_network(design, &Topology::L, grid, p_r_pu, q_r_pu)
    }

    /// [`solve`](Self::solve) with `topology` after the converter-side
    /// inductor; `v_v` is then the voltage the controller measures.
    pub fn solve_network(
        design: &Design<f64>,
        topology: &Topology,
        grid: &GridParams,
        p_r_pu: f64,
        q_r_pu: f64,
    ) -> Result<Self, AnalyticError> {
        let (positive, non_negative, finite) = ("finite and > 0", "finite and >= 0", "finite");
        let checks = [
            ("l_g_h", grid.l_g_h, grid.l_g_h > 0.0, positive),
            ("r_g_ohm", grid.r_g_ohm, grid.r_g_ohm >= 0.0, non_negative),
            ("c_g_f", grid.c_g_f, grid.c_g_f >= 0.0, non_negative),
            (
                "v_ll_rms_v",
                grid.v_ll_rms_v,
                grid.v_ll_rms_v > 0.0,
                positive,
            ),
            ("f_hz", grid.f_hz, grid.f_hz > 0.0, positive),
            ("p_r_pu", p_r_pu, true, finite),
            ("q_r_pu", q_r_pu, true, finite),
        ];
        for (name, value, ok, need) in checks {
            if !(ok && value.is_finite()) {
                return Err(AnalyticError::InvalidInput { name, value, need });
            }
        }
        let b = &design.bases;
        let w1 = 2.0 * std::f64::consts::PI * grid.f_hz;
        let y_va = VaContinuous::new(design).eval(Complex64::new(0.0, 0.0));
        let (y_g, y_sh, y_src) = topology.closure(grid, w1);
        let den = y_va + y_g + y_sh;
        let v_s_mag = grid.v_ll_rms_v * PEAK_PER_LL_RMS;
        let s_base = b.v_peak_v * b.i_peak_a;
        let target = Complex64::new(p_r_pu, q_r_pu);
        // v0, i0 and their derivatives with respect to E and phi.
        let network = |e_pu: f64, phi: f64| {
            let v_s = Complex64::from_polar(v_s_mag, phi);
            let v0 = (y_va * (e_pu * b.v_peak_v) + v_s * y_src) / den;
            let i0 = y_va * (e_pu * b.v_peak_v - v0);
            let dv_de = y_va * b.v_peak_v / den;
            let dv_dphi = J * v_s * y_src / den;
            let di_de = y_va * (b.v_peak_v - dv_de);
            let di_dphi = -y_va * dv_dphi;
            let s = v0 * i0.conj() / s_base;
            let ds_de = (dv_de * i0.conj() + v0 * di_de.conj()) / s_base;
            let ds_dphi = (dv_dphi * i0.conj() + v0 * di_dphi.conj()) / s_base;
            (v0, i0, s, ds_de, ds_dphi)
        };
        let (mut e_pu, mut phi) = (design.power.e0_pu, 0.0_f64);
        let mut residual = f64::INFINITY;
        for _ in 0..100 {
            let (v0, i0, s, ds_de, ds_dphi) = network(e_pu, phi);
            let r = s - target;
            residual = r.norm();
            if residual < 1e-13 {
                let mut op = Self::from_pcc(design, v0, i0, w1)?;
                // from_pcc's rotation onto the v_r axis (the identity up to
                // rounding, as v_r = E V_base is real here).
                let rot = op.v_v / v0;
                op.v_source_v = Some(Complex64::from_polar(v_s_mag, phi) * rot);
                return Ok(op);
            }
            // [Re ds/dE  Re ds/dphi; Im ds/dE  Im ds/dphi] [dE; dphi] = -[Re r; Im r]
            let det = ds_de.re * ds_dphi.im - ds_dphi.re * ds_de.im;
            if det == 0.0 || !det.is_finite() {
                break;
            }
            let d_e = (-r.re * ds_dphi.im + r.im * ds_dphi.re) / det;
            let d_phi = (-ds_de.re * r.im + ds_de.im * r.re) / det;
            let k = (0.2 / d_e.abs()).min(0.3 / d_phi.abs()).min(1.0);
            e_pu += k * d_e;
            phi += k * d_phi;
        }
        Err(AnalyticError::NoSteadyState {
            residual_pu: residual,
        })
    }
}

/// Inner and outer loops linearised at an operating point: `Y_outer` (see
/// the module docs for the equations).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OuterLoops {
    inner: InnerLoops,
    op: OperatingPoint,
    /// Continuous pre-image of the optional P/Q low-pass.
    h_pq: Option<FirstOrder<f64>>,
}

/// The continuous section whose plain-Tustin image (at `ts_s`) is `sec`:
/// `p = c (a - 1)/(a + 1)`, `r = g (c - p)`, `c = 2/T_s`.
fn tustin_pre_image(sec: &Section<f64>, ts_s: f64) -> FirstOrder<f64> {
    let c = Complex64::new(2.0 / ts_s, 0.0);
    let p = c * (sec.a - ONE) / (sec.a + ONE);
    FirstOrder {
        p,
        r: sec.g * (c - p),
    }
}

impl OuterLoops {
    /// The loops of `design` (its `power` gains and optional P/Q filter)
    /// at `op`, with the delay `tau_d_s` \[s\].
    pub fn new(
        design: &Design<f64>,
        op: &OperatingPoint,
        tau_d_s: f64,
    ) -> Result<Self, AnalyticError> {
        let tau = check_delay(tau_d_s)?;
        Ok(Self {
            inner: InnerLoops::at_frame_frequency(design, tau, op.omega_1_rad_s),
            op: *op,
            h_pq: design
                .power
                .filter
                .map(|f| tustin_pre_image(&f.complex(), design.power.ts_s)),
        })
    }

    /// The operating point.
    pub fn operating_point(&self) -> &OperatingPoint {
        &self.op
    }

    /// The inner loops (plant at the operating point's frame frequency).
    pub fn inner(&self) -> &InnerLoops {
        &self.inner
    }

    /// `Y_outer(s)` \[S\]: `A^-1 B` of the module docs. Non-finite at a pole.
    pub fn y(&self, s: Complex64) -> Matrix2<Complex64> {
        let d = &self.inner.design;
        let g = &d.power;
        let b = self.inner.blocks(s);
        let op = &self.op;
        let (v_base, s_base) = (d.bases.v_peak_v, d.bases.v_peak_v * d.bases.i_peak_a);
        let w1 = op.omega_1_rad_s;
        // Controller output at the operating point, before the delay:
        // e0 = exp(-j omega_1 (tau_d - tau_c)) e_r0.
        let e_r0 = op.e_v * (J * (w1 * (self.inner.tau_d_s - self.inner.tau_c_s))).exp();
        let jv0 = col(J * op.v_v);
        let ji0 = col(J * op.i_a);
        // Frame effects: v_c = v + G_thv theta, i_c = i + G_thi theta, and
        // the inverse Park output rotates by G_the theta.
        let g_thv = -jv0;
        let g_thi = -ji0;
        let g_the = col(J * e_r0) * (ONE + s * self.inner.tau_c_s);
        let m_th =
            g_the + b.g_ff * g_thv - (b.g_ireg + b.g_dec) * g_thi - b.g_ireg * b.g_va * g_thv;
        let m_e = b.g_ireg * b.g_va * col(Complex64::new(v_base, 0.0));
        // Power measurement rows [pu per V, pu per A].
        let per_s_base = Complex64::new(1.0 / s_base, 0.0);
        let g_vp = col(op.i_a).transpose() * per_s_base;
        let g_ip = col(op.v_v).transpose() * per_s_base;
        let g_vq = ji0.transpose() * per_s_base;
        let g_iq = -jv0.transpose() * per_s_base;
        // theta = -G_p P,  E = -G_q Q.
        let h = self.h_pq.map_or(ONE, |f| f.eval(s));
        let g_p = h * (g.k_ip / s + g.k_pp + g.r_a_p) / s;
        let g_q = h * g.k_iq / s;
        let a = b.g() + b.g_del * (m_th * g_ip * g_p + m_e * g_iq * g_q);
        let bb = b.n() + b.g_del * (m_th * g_vp * g_p + m_e * g_vq * g_q);
        mat2::inverse(&a).map_or_else(nan_matrix, |ai| ai * bb)
    }
}

impl Admittance for OuterLoops {
    fn y(&self, s: Complex64) -> Matrix2<Complex64> {
        OuterLoops::y(self, s)
    }
}

/// `Y_outer(s)` \[S\] for `design` at `op` with the delay `tau_d_s` \[s\]
/// ([`OuterLoops::y`]). A negative or non-finite delay gives NaN.
pub fn y_outer(
    design: &Design<f64>,
    op: &OperatingPoint,
    tau_d_s: f64,
    s: Complex64,
) -> Matrix2<Complex64> {
    OuterLoops::new(design, op, tau_d_s).map_or_else(|_| nan_matrix(), |m| m.y(s))
}

/// The sweep over the delay: `Y_inner` (or `Y_outer`, given an operating
/// point) per unit at `f_hz`, one sweep per `tau_d` in `taus_s`.
pub fn delay_sweep(
    design: &Design<f64>,
    outer: Option<&OperatingPoint>,
    taus_s: &[f64],
    f_hz: &[f64],
) -> Result<Vec<(f64, Vec<SweepRow>)>, AnalyticError> {
    let z_base = design.bases.z_ohm;
    taus_s
        .iter()
        .map(|&tau| {
            let rows = match outer {
                Some(op) => sweep_at(&OuterLoops::new(design, op, tau)?, z_base, f_hz),
                None => sweep_at(&InnerLoops::new(design, tau)?, z_base, f_hz),
            };
            Ok((tau, rows))
        })
        .collect()
}

#[cfg(test)]
mod tests;
