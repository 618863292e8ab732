//! The passive network between the converter and the grid source, one
//! place for everything that depends on its topology: the state names, the
//! continuous model, the phasor steady state, the voltage at zero converter
//! current, the grid admittance `Y_g(s)` seen by the controller, and what a
//! reconfiguration keeps continuous.
//!
//! # Topologies
//!
//! All are carried in the same five alpha-beta state pairs
//! `x = [i_f; v; i_g; v_pcc; i_fg]` ([`IDX_I_F`], [`IDX_V`], [`IDX_I_G`],
//! [`IDX_V_PCC`], [`IDX_I_FG`]), so the plant's hot path is one fixed-size
//! product for any; a topology leaves the slots it does not use at zero.
//! The controller always measures the converter-side current `i_f` and the
//! voltage of the node it is connected to, `v_m` (the PCC for the L filter,
//! the filter-capacitor node for the LCL filter). The outputs `y` (same
//! indices) are the physical `i_f`, `v_m`, the grid current `i_g` into the
//! source, the PCC voltage `v_pcc` (between the filter and the grid's
//! `R_g`-`L_g`; for the L filter the same node as `v_m`) and the grid-side
//! filter current `i_fg` (zero for the L filter).
//!
//! **L filter** ([`Topology::L`]): `R_f`-`L_f`, the PCC with the optional
//! shunt `C_g`, then the grid `R_g`-`L_g` (module docs of
//! [`crate::plant`], (P1)-(P5)). `v` is the PCC (capacitor) voltage.
//!
//! **LCL filter** ([`Topology::Lcl`]): `R_f`-`L_f`, the filter capacitor
//! `C_f` in series with the damping resistor `R_d` to the star point, the
//! grid-side `R_fg`-`L_fg`, then the grid as for the L filter: the PCC with
//! the optional shunt `C_g`, then `R_g`-`L_g`. `v` is the capacitor voltage
//! `v_c`. Without `C_g`, `i_g` flows through `L_fg` and `L_g` in series
//! (`L_2 = L_fg + L_g`, `R_2 = R_fg + R_g`) and the PCC voltage is the
//! inductive divider (N5):
//!
//! ```text
//! (N1)  v_m = v_c + R_d (i_f - i_g)                      (the measured node)
//! (N2)  L_f di_f/dt = e - R_f i_f - v_m
//! (N3)  C_f dv_c/dt = i_f - i_g
//! (N4)  L_2 di_g/dt = v_m - R_2 i_g - v_s
//! (N5)  v_pcc = (L_g v_m + L_fg v_s)/L_2 + (L_fg R_g - L_g R_fg)/L_2 i_g
//! ```
//!
//! With `C_g` (the paper's grid LC anti-resonance behind the LCL), the
//! grid-side filter current `i_fg` and the PCC voltage `v_pcc` are states
//! of their own:
//!
//! ```text
//! (N6)  v_m = v_c + R_d (i_f - i_fg)                     (the measured node)
//!       L_f  di_f/dt   = e - R_f i_f - v_m                (N2)
//! (N7)  C_f  dv_c/dt   = i_f - i_fg
//! (N8)  L_fg di_fg/dt  = v_m - R_fg i_fg - v_pcc
//! (N9)  C_g  dv_pcc/dt = i_fg - i_g
//! (N10) L_g  di_g/dt   = v_pcc - R_g i_g - v_s
//! ```
//!
//! Seen from the measured node, each is a shunt `Y_sh` and a series
//! branch `Z` to the source: `Y_sh = s C_g`, `Z = Z_g = R_g + s L_g` (L);
//! `Y_sh = s C_f / (1 + s R_d C_f)`, `Z = R_fg + s L_fg + Z_g / (1 + s C_g
//! Z_g)` (LCL; `R_2 + s L_2` without `C_g`). The paper's virtual admittance
//! applies unchanged with `v = v_m`.

use core::f64::consts::TAU;

use nalgebra::{Matrix2, SMatrix, SVector};
use num_complex::Complex64;
use serde::{Deserialize, Serialize};

use super::params::{
    check_capacitance, check_impedance, check_inductance, check_resistance, FilterParams,
    GridParams, PlantError,
};

/// Number of network states: the alpha-beta pairs `[i_f, v, i_g, v_pcc, i_fg]`.
pub const N_STATES: usize = 10;
/// Index of `i_f_alpha` in the network state (`i_f_beta` follows), A.
pub const IDX_I_F: usize = 0;
/// Index of `v_alpha`, the capacitor voltage (`C_g` or `C_f`; `v_beta` follows), V.
pub const IDX_V: usize = 2;
/// Index of `i_g_alpha`, the current into the grid source (`i_g_beta` follows), A.
pub const IDX_I_G: usize = 4;
/// Index of `v_pcc_alpha`, the PCC capacitor voltage of an LCL filter with
/// `C_g` (`v_pcc_beta` follows; zero in the other topologies), V. As an
/// output: the PCC voltage in every topology.
pub const IDX_V_PCC: usize = 6;
/// Index of `i_fg_alpha`, the grid-side filter current of an LCL filter
/// with `C_g` (`i_fg_beta` follows; zero in the other topologies), A. As an
/// output: the grid-side filter current of any LCL filter.
pub const IDX_I_FG: usize = 8;
/// Number of state pairs.
pub const N_PAIRS: usize = N_STATES / 2;
/// Which state pairs are voltages (the others are currents), in the order
/// of [`NetworkState`].
pub const VOLTAGE_PAIRS: [bool; N_PAIRS] = [false, true, false, true, false];

/// Network state matrix (10x10).
pub type NetworkMatrix = SMatrix<f64, N_STATES, N_STATES>;
/// Input matrix of one alpha-beta input (10x2).
pub type InputMatrix = SMatrix<f64, N_STATES, 2>;
/// Network state vector.
pub type NetworkState = SVector<f64, N_STATES>;

const J: Complex64 = Complex64 { re: 0.0, im: 1.0 };

/// The capacitor and grid-side inductor of an LCL filter, per phase (star).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LclParams {
    /// Filter capacitance `C_f`, F (> 0).
    pub c_f_f: f64,
    /// Damping resistance `R_d` in series with `C_f`, ohm (>= 0; 0 = undamped).
    pub r_d_ohm: f64,
    /// Grid-side filter inductance `L_fg`, H (> 0).
    pub l_fg_h: f64,
    /// Grid-side filter resistance `R_fg`, ohm (>= 0).
    pub r_fg_ohm: f64,
}

impl LclParams {
    /// Checks `c_f_f > 0`, `l_fg_h > 0`, `r_d_ohm >= 0`, `r_fg_ohm >= 0`, all finite.
    pub fn validate(&self) -> Result<(), PlantError> {
        check_capacitance("c_f_f", self.c_f_f)?;
        if self.c_f_f == 0.0 {
            return Err(PlantError::NotInTopology {
                name: "c_f_f",
                value: 0.0,
                topology: "lcl",
            });
        }
        check_resistance("r_d_ohm", self.r_d_ohm)?;
        check_inductance("l_fg_h", self.l_fg_h)?;
        check_resistance("r_fg_ohm", self.r_fg_ohm)
    }
}

/// What sits between the converter-side filter inductor `L_f` and the
/// grid's Thevenin branch (see the [module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "topology", rename_all = "snake_case")]
pub enum Topology {
    /// Nothing: the L filter, with the grid's optional PCC capacitor `C_g`.
    #[default]
    L,
    /// The LCL filter's capacitor and grid-side inductor.
    Lcl(LclParams),
}

impl Topology {
    /// The topology's name as in a scenario file (`l`, `lcl`).
    pub fn name(&self) -> &'static str {
        match self {
            Topology::L => "l",
            Topology::Lcl(_) => "lcl",
        }
    }

    /// Names of the state pairs (alpha-beta, or d-q in the linearisation),
    /// in the order of [`NetworkState`].
    pub fn state_names(&self) -> [&'static str; N_PAIRS] {
        match self {
            Topology::L => ["i_f", "v", "i_g", "v_pcc", "i_fg"],
            Topology::Lcl(_) => ["i_f", "v_c", "i_g", "v_pcc", "i_fg"],
        }
    }

    /// [`Topology::state_names`] as the `d`, `q` pairs of the linearisation.
    pub fn dq_state_names(&self) -> [&'static str; N_STATES] {
        match self {
            Topology::L => [
                "i_f_d", "i_f_q", "v_d", "v_q", "i_g_d", "i_g_q", "v_pcc_d", "v_pcc_q", "i_fg_d",
                "i_fg_q",
            ],
            Topology::Lcl(_) => [
                "i_f_d", "i_f_q", "v_c_d", "v_c_q", "i_g_d", "i_g_q", "v_pcc_d", "v_pcc_q",
                "i_fg_d", "i_fg_q",
            ],
        }
    }

    /// Checks the topology's own parameters (any grid, with or without
    /// its `C_g`, fits either topology).
    pub fn validate(&self) -> Result<(), PlantError> {
        match self {
            Topology::L => Ok(()),
            Topology::Lcl(p) => p.validate(),
        }
    }

    /// The shunt admittance `Y_sh` and the series impedance `Z` seen from
    /// the measured node, and the gain `k` from the source to the series
    /// branch's Thevenin voltage (`None`: 1; `1/(1 + s C_g Z_g)` for the
    /// LCL filter with `C_g`), at the stationary-frame complex frequency
    /// `s` (rad/s): the complex-vector transfer functions of the module docs.
    fn shunt_and_series(
        &self,
        grid: &GridParams,
        s: Complex64,
    ) -> (Complex64, Complex64, Option<Complex64>) {
        let z_g = s * grid.l_g_h + grid.r_g_ohm;
        match self {
            Topology::L => (s * grid.c_g_f, z_g, None),
            Topology::Lcl(p) => {
                let y_sh = s * p.c_f_f / (s * (p.r_d_ohm * p.c_f_f) + 1.0);
                if grid.c_g_f > 0.0 {
                    let k = (s * grid.c_g_f * z_g + 1.0).inv();
                    (y_sh, s * p.l_fg_h + p.r_fg_ohm + z_g * k, Some(k))
                } else {
                    let z = s * (p.l_fg_h + grid.l_g_h) + (p.r_fg_ohm + grid.r_g_ohm);
                    (y_sh, z, None)
                }
            }
        }
    }

    /// The grid admittance seen by the controller, `i_g,m = Y_g v_m`
    /// (current from the measured node into the network, source held), as a
    /// complex-vector transfer function of the stationary-frame `s`:
    /// `Y_g(s) = Y_sh(s) + 1/Z(s)`. In the dq frame at `omega_1` it is
    /// evaluated at `s + j omega_1`.
    pub fn grid_admittance(&self, grid: &GridParams, s: Complex64) -> Complex64 {
        let (y_sh, z, _) = self.shunt_and_series(grid, s);
        y_sh + z.inv()
    }

    /// The steady-state closure at the measured node at `omega_rad_s`:
    /// `(1/Z, Y_sh, k/Z)`, so that `i_f = (1/Z + Y_sh) v_m - (k/Z) v_s`
    /// (`k/Z = 1/Z` but for the LCL filter with `C_g`).
    pub fn closure(
        &self,
        grid: &GridParams,
        omega_rad_s: f64,
    ) -> (Complex64, Complex64, Complex64) {
        let (y_sh, z, k) = self.shunt_and_series(grid, J * omega_rad_s);
        let y = z.inv();
        (y, y_sh, k.map_or(y, |k| k * y))
    }

    /// The converter voltage phasor that draws no converter current from a
    /// source phasor `v_s` at `omega_rad_s`: the measured node's open-circuit
    /// voltage, `k v_s / (1 + Z Y_sh)`.
    pub fn open_circuit_voltage(
        &self,
        grid: &GridParams,
        v_s: Complex64,
        omega_rad_s: f64,
    ) -> Complex64 {
        let (y_sh, z, k) = self.shunt_and_series(grid, J * omega_rad_s);
        let v = v_s / (Complex64::new(1.0, 0.0) + z * y_sh);
        k.map_or(v, |k| k * v)
    }

    /// The state pairs (complex, in a frame rotating at `omega_rad_s`) in the
    /// steady state with measured-node voltage `v_m` and converter current
    /// `i_f`, in the order of [`NetworkState`]. Slots a topology does not
    /// use are zero (the L filter without `C_g` also its `v` slot).
    pub fn steady_state_pairs(
        &self,
        grid: &GridParams,
        v_m: Complex64,
        i_f: Complex64,
        omega_rad_s: f64,
    ) -> [Complex64; N_PAIRS] {
        let zero = Complex64::new(0.0, 0.0);
        let jwc = |c: f64| J * (omega_rad_s * c);
        match self {
            Topology::L if grid.c_g_f > 0.0 => [i_f, v_m, i_f - jwc(grid.c_g_f) * v_m, zero, zero],
            Topology::L => [i_f, zero, i_f, zero, zero],
            Topology::Lcl(p) => {
                let v_c = v_m / (jwc(p.r_d_ohm * p.c_f_f) + 1.0);
                let i_fg = i_f - jwc(p.c_f_f) * v_c;
                if grid.c_g_f > 0.0 {
                    let v_pcc = v_m - (J * (omega_rad_s * p.l_fg_h) + p.r_fg_ohm) * i_fg;
                    [i_f, v_c, i_fg - jwc(grid.c_g_f) * v_pcc, v_pcc, i_fg]
                } else {
                    [i_f, v_c, i_fg, zero, zero]
                }
            }
        }
    }
}

/// The network a plant simulates: the converter-side filter, the topology
/// and the grid impedance (the source is the plant's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Network {
    /// Converter-side filter `L_f`, `R_f`.
    pub filter: FilterParams,
    /// What follows `L_f`.
    pub topology: Topology,
    /// Grid inductance `L_g`, H.
    pub l_g_h: f64,
    /// Grid resistance `R_g`, ohm.
    pub r_g_ohm: f64,
    /// PCC capacitance `C_g`, F (0 = none).
    pub c_g_f: f64,
}

/// The linear continuous-time network in alpha-beta,
///
/// ```text
/// dx/dt = A x + B_e e + B_s v_s
///     y = C x + D_e e + D_s v_s,     x = [i_f; v; i_g; v_pcc; i_fg],  y = [i_f; v_m; i_g; v_pcc; i_fg]
/// ```
///
/// (alpha-beta pairs) with the converter voltage `e` and the source voltage
/// `v_s` (V, alpha-beta) as inputs and `y` the physical converter current,
/// measured-node voltage, grid current, PCC voltage and grid-side filter
/// current. With a capacitor (L filter) this is (P1)-(P3), `C` the identity
/// on the states used and `y_v_pcc = y_v`; the LCL filter is (N1)-(N5)
/// without `C_g` and (N2), (N6)-(N10) with it, `C` carrying the damping
/// resistor's drop (and without `C_g` the divider (N5), with its `D_s`).
/// A slot a topology does not use has zero rows and columns in `A` and
/// stays at zero.
///
/// The L filter without capacitor keeps the same layout as an embedding of
/// (P4) (`lumped`): the `i_f` rows are (P4), the `i_g` rows copy them (so
/// `i_g` stays equal to `i_f` when started equal), the `v` rows are zero,
/// and the output maps `y_i_f = y_i_g = x_i_f` and `y_v = y_v_pcc` = (P5).
/// The extra states are uncontrollable or unobservable modes at `s = 0`
/// and do not appear in any transfer function `C (sI - A)^-1 B + D`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContinuousModel {
    /// State matrix, 1/s.
    pub a: NetworkMatrix,
    /// Converter-voltage input matrix.
    pub b_e: InputMatrix,
    /// Source-voltage input matrix.
    pub b_s: InputMatrix,
    /// Output matrix.
    pub c: NetworkMatrix,
    /// Converter-voltage feedthrough (non-zero only when `lumped`).
    pub d_e: InputMatrix,
    /// Source-voltage feedthrough (non-zero only for an algebraic PCC
    /// voltage: `lumped`, or the LCL filter without `C_g`).
    pub d_s: InputMatrix,
    /// The L filter without `C_g`: one current through both inductors, the
    /// `i_g` slot a copy of `i_f`, the `v` slot zero.
    pub lumped: bool,
}

impl Network {
    /// The network of `filter`, `topology` and the impedance part of `grid`
    /// (the source fields are not used). Errors name the offending parameter.
    pub fn new(
        filter: FilterParams,
        topology: Topology,
        grid: &GridParams,
    ) -> Result<Self, PlantError> {
        filter.validate()?;
        Self::with_impedance(filter, topology, grid.l_g_h, grid.r_g_ohm, grid.c_g_f)
    }

    /// The same filter and topology with another grid impedance.
    pub fn with_impedance(
        filter: FilterParams,
        topology: Topology,
        l_g_h: f64,
        r_g_ohm: f64,
        c_g_f: f64,
    ) -> Result<Self, PlantError> {
        check_impedance(l_g_h, r_g_ohm, c_g_f)?;
        topology.validate()?;
        Ok(Self {
            filter,
            topology,
            l_g_h,
            r_g_ohm,
            c_g_f,
        })
    }

    /// The continuous-time model: (P1)-(P5), (N1)-(N5) or (N2), (N6)-(N10).
    pub fn model(&self) -> ContinuousModel {
        let (l_f, r_f) = (self.filter.l_f_h, self.filter.r_f_ohm);
        let (l_g, r_g, c_g_f) = (self.l_g_h, self.r_g_ohm, self.c_g_f);
        let mut m = ContinuousModel {
            a: NetworkMatrix::zeros(),
            b_e: InputMatrix::zeros(),
            b_s: InputMatrix::zeros(),
            c: NetworkMatrix::zeros(),
            d_e: InputMatrix::zeros(),
            d_s: InputMatrix::zeros(),
            lumped: self.topology == Topology::L && c_g_f == 0.0,
        };
        for ax in 0..2 {
            let (f, v, g) = (IDX_I_F + ax, IDX_V + ax, IDX_I_G + ax);
            let (p, q) = (IDX_V_PCC + ax, IDX_I_FG + ax);
            match self.topology {
                Topology::L if !m.lumped => {
                    // (P1)
                    m.a[(f, f)] = -r_f / l_f;
                    m.a[(f, v)] = -1.0 / l_f;
                    m.b_e[(f, ax)] = 1.0 / l_f;
                    // (P2)
                    m.a[(v, f)] = 1.0 / c_g_f;
                    m.a[(v, g)] = -1.0 / c_g_f;
                    // (P3)
                    m.a[(g, v)] = 1.0 / l_g;
                    m.a[(g, g)] = -r_g / l_g;
                    m.b_s[(g, ax)] = -1.0 / l_g;
                    m.c[(f, f)] = 1.0;
                    m.c[(v, v)] = 1.0;
                    m.c[(g, g)] = 1.0;
                    m.c[(p, v)] = 1.0;
                }
                Topology::L => {
                    let l = l_f + l_g;
                    // (P4), in the i_f rows and copied to the i_g rows.
                    for row in [f, g] {
                        m.a[(row, f)] = -(r_f + r_g) / l;
                        m.b_e[(row, ax)] = 1.0 / l;
                        m.b_s[(row, ax)] = -1.0 / l;
                    }
                    m.c[(f, f)] = 1.0;
                    m.c[(g, f)] = 1.0;
                    // (P5), the measured node and the PCC alike.
                    for row in [v, p] {
                        m.c[(row, f)] = (l_f * r_g - l_g * r_f) / l;
                        m.d_e[(row, ax)] = l_g / l;
                        m.d_s[(row, ax)] = l_f / l;
                    }
                }
                Topology::Lcl(lcl) if c_g_f == 0.0 => {
                    let (r_d, c_f) = (lcl.r_d_ohm, lcl.c_f_f);
                    let (l_2, r_2) = (lcl.l_fg_h + l_g, lcl.r_fg_ohm + r_g);
                    // (N2) with (N1)
                    m.a[(f, f)] = -(r_f + r_d) / l_f;
                    m.a[(f, v)] = -1.0 / l_f;
                    m.a[(f, g)] = r_d / l_f;
                    m.b_e[(f, ax)] = 1.0 / l_f;
                    // (N3)
                    m.a[(v, f)] = 1.0 / c_f;
                    m.a[(v, g)] = -1.0 / c_f;
                    // (N4) with (N1)
                    m.a[(g, f)] = r_d / l_2;
                    m.a[(g, v)] = 1.0 / l_2;
                    m.a[(g, g)] = -(r_d + r_2) / l_2;
                    m.b_s[(g, ax)] = -1.0 / l_2;
                    m.c[(f, f)] = 1.0;
                    // (N1)
                    m.c[(v, f)] = r_d;
                    m.c[(v, v)] = 1.0;
                    m.c[(v, g)] = -r_d;
                    m.c[(g, g)] = 1.0;
                    m.c[(q, g)] = 1.0;
                    // (N5) with (N1)
                    let k = l_g / l_2;
                    m.c[(p, f)] = k * r_d;
                    m.c[(p, v)] = k;
                    m.c[(p, g)] = (lcl.l_fg_h * r_g - l_g * lcl.r_fg_ohm) / l_2 - k * r_d;
                    m.d_s[(p, ax)] = lcl.l_fg_h / l_2;
                }
                Topology::Lcl(lcl) => {
                    let (r_d, c_f) = (lcl.r_d_ohm, lcl.c_f_f);
                    let (l_fg, r_fg) = (lcl.l_fg_h, lcl.r_fg_ohm);
                    // (N2) with (N6)
                    m.a[(f, f)] = -(r_f + r_d) / l_f;
                    m.a[(f, v)] = -1.0 / l_f;
                    m.a[(f, q)] = r_d / l_f;
                    m.b_e[(f, ax)] = 1.0 / l_f;
                    // (N7)
                    m.a[(v, f)] = 1.0 / c_f;
                    m.a[(v, q)] = -1.0 / c_f;
                    // (N8) with (N6)
                    m.a[(q, f)] = r_d / l_fg;
                    m.a[(q, v)] = 1.0 / l_fg;
                    m.a[(q, q)] = -(r_d + r_fg) / l_fg;
                    m.a[(q, p)] = -1.0 / l_fg;
                    // (N9)
                    m.a[(p, q)] = 1.0 / c_g_f;
                    m.a[(p, g)] = -1.0 / c_g_f;
                    // (N10)
                    m.a[(g, p)] = 1.0 / l_g;
                    m.a[(g, g)] = -r_g / l_g;
                    m.b_s[(g, ax)] = -1.0 / l_g;
                    m.c[(f, f)] = 1.0;
                    // (N6)
                    m.c[(v, f)] = r_d;
                    m.c[(v, v)] = 1.0;
                    m.c[(v, q)] = -r_d;
                    m.c[(g, g)] = 1.0;
                    m.c[(p, p)] = 1.0;
                    m.c[(q, q)] = 1.0;
                }
            }
        }
        m
    }

    /// The grid part as [`GridParams`] fields `(l_g_h, r_g_ohm, c_g_f)` on
    /// top of `grid`'s source.
    pub fn grid(&self, source: &GridParams) -> GridParams {
        GridParams {
            l_g_h: self.l_g_h,
            r_g_ohm: self.r_g_ohm,
            c_g_f: self.c_g_f,
            ..*source
        }
    }

    /// Whether the grid's `C_g` separates two inductor currents (the L
    /// filter's `i_f`, `i_g`; the LCL filter's `i_fg`, `i_g`): the slots of
    /// the current entering the PCC and of its voltage.
    fn pcc_slots(&self) -> Option<(usize, usize)> {
        match self.topology {
            _ if self.c_g_f == 0.0 => None,
            Topology::L => Some((IDX_I_F, IDX_V)),
            Topology::Lcl(_) => Some((IDX_I_FG, IDX_V_PCC)),
        }
    }

    /// The inductance in series with `L_g` when there is no `C_g` (`L_f`,
    /// or the LCL filter's `L_fg`), H.
    fn inductance_before_pcc(&self) -> f64 {
        match self.topology {
            Topology::L => self.filter.l_f_h,
            Topology::Lcl(p) => p.l_fg_h,
        }
    }

    /// Carries the state `x` (of `self`) into the network `next` (same
    /// filter and topology, another grid impedance) across the event, given
    /// the PCC voltage `v_pcc_ab` just before it.
    ///
    /// Inductor currents are kept. Removing `C_g` forces the currents on
    /// either side of the PCC to be equal (`i_f = i_g` for the L filter,
    /// `i_fg = i_g` for the LCL); the impulsive PCC voltage this takes
    /// conserves the flux linkage, `i = (L_1 i_1 + L_g i_g)/(L_1 + L_g)`
    /// (`L_1` = `L_f` or `L_fg`, new `L_g`). Adding it connects it
    /// precharged to the PCC voltage just before the event, so the PCC
    /// voltage is continuous; an uncharged connection would be an inrush
    /// impulse the averaged model does not represent. A capacitor voltage
    /// stays as it is when the capacitor remains (always for the LCL's
    /// `C_f`).
    pub fn carry_state(&self, next: &Network, x: &mut NetworkState, v_pcc_ab: [f64; 2]) {
        let l_1 = self.inductance_before_pcc();
        let (before, after) = (self.pcc_slots(), next.pcc_slots());
        for (ax, v_pcc) in v_pcc_ab.into_iter().enumerate() {
            let g = IDX_I_G + ax;
            match (before, after) {
                (Some((i_1, v)), None) => {
                    let (i_1, v) = (i_1 + ax, v + ax);
                    let i = (l_1 * x[i_1] + next.l_g_h * x[g]) / (l_1 + next.l_g_h);
                    // The lumped L filter carries its one current in both
                    // slots; the LCL without `C_g` in `i_g` only.
                    x[i_1] = if self.topology == Topology::L { i } else { 0.0 };
                    x[g] = i;
                    x[v] = 0.0;
                }
                (None, Some((i_1, v))) => {
                    x[i_1 + ax] = x[g];
                    x[v + ax] = v_pcc;
                }
                _ => {}
            }
        }
    }
}

/// Phasor (sinusoidal steady-state) gains of the network for rotating
/// alpha-beta inputs at `omega_rad_s`: the solution `X` of the Sylvester
/// equation `A X - X (omega J) = -B`, returned as the complex vector
/// `z = X_col1 + j X_col2 = -(A + j omega I)^-1 (b_1 + j b_2)` for `B = B_e`
/// (column 0) and `B = B_s` (column 1). For an input `w(t)` rotating at
/// `omega` the steady state is `x(t) = Re(z) w_alpha(t) + Im(z) w_beta(t)`.
pub fn phasor_gains(
    model: &ContinuousModel,
    omega_rad_s: f64,
) -> Option<SMatrix<Complex64, N_STATES, 2>> {
    let jw = Complex64::new(0.0, omega_rad_s);
    let m = model.a.map(|x| Complex64::new(x, 0.0))
        + SMatrix::<Complex64, N_STATES, N_STATES>::identity() * jw;
    let mut rhs = SMatrix::<Complex64, N_STATES, 2>::zeros();
    for r in 0..N_STATES {
        rhs[(r, 0)] = -Complex64::new(model.b_e[(r, 0)], model.b_e[(r, 1)]);
        rhs[(r, 1)] = -Complex64::new(model.b_s[(r, 0)], model.b_s[(r, 1)]);
    }
    let z = m.lu().solve(&rhs)?;
    z.iter().all(|c| c.is_finite()).then_some(z)
}

/// The grid admittance seen by the controller in the dq frame at the grid
/// frequency `omega_1 = 2 pi grid.f_hz`, `Y_g(s + j omega_1)` as a 2x2 dq
/// matrix (see [`Topology::grid_admittance`]).
pub fn y_grid_dq(topology: &Topology, grid: &GridParams, s: Complex64) -> Matrix2<Complex64> {
    let w1 = TAU * grid.f_hz;
    let g = |s: Complex64| topology.grid_admittance(grid, s + J * w1);
    crate::analysis::mat2::complex_vector_to_dq(g(s), g(s.conj()))
}
