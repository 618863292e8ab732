//! The passive network between the converter and the grid source, one
//! place for everything that depends on its topology: the state names, the
//! continuous model, the phasor steady state, the voltage at zero converter
//! current, the grid admittance `Y_g(s)` seen by the controller, and what a
//! reconfiguration keeps continuous.
//!
//! # Topologies
//!
//! Both are carried in the same three alpha-beta state pairs
//! `x = [i_f; v; i_g]` ([`IDX_I_F`], [`IDX_V`], [`IDX_I_G`]), so the plant's
//! hot path is one fixed-size product for either. The controller always
//! measures the converter-side current `i_f` and the voltage of the node it
//! is connected to, `v_m` (the PCC for the L filter, the filter-capacitor
//! node for the LCL filter).
//!
//! **L filter** ([`Topology::L`]): `R_f`-`L_f`, the PCC with the optional
//! shunt `C_g`, then the grid `R_g`-`L_g` (module docs of
//! [`crate::plant`], (P1)-(P5)). `v` is the PCC (capacitor) voltage.
//!
//! **LCL filter** ([`Topology::Lcl`]): `R_f`-`L_f`, the filter capacitor
//! `C_f` in series with the damping resistor `R_d` to the star point, the
//! grid-side `R_fg`-`L_fg`, then the grid `R_g`-`L_g` (the grid's `C_g`
//! must be zero). `v` is the capacitor voltage `v_c`; `i_g` flows through
//! `L_fg` and `L_g` in series (`L_2 = L_fg + L_g`, `R_2 = R_fg + R_g`):
//!
//! ```text
//! (N1)  v_m = v_c + R_d (i_f - i_g)                      (the measured node)
//! (N2)  L_f di_f/dt = e - R_f i_f - v_m
//! (N3)  C_f dv_c/dt = i_f - i_g
//! (N4)  L_2 di_g/dt = v_m - R_2 i_g - v_s
//! ```
//!
//! Seen from the measured node, both are a shunt `Y_sh` and a series
//! branch `Z` to the source: `Y_sh = s C_g`, `Z = R_g + s L_g` (L);
//! `Y_sh = s C_f / (1 + s R_d C_f)`, `Z = R_2 + s L_2` (LCL). The paper's
//! virtual admittance applies unchanged with `v = v_m`.

use core::f64::consts::TAU;

use nalgebra::{Matrix2, SMatrix, SVector};
use num_complex::Complex64;
use serde::{Deserialize, Serialize};

use super::params::{
    check_capacitance, check_impedance, check_inductance, check_resistance, FilterParams,
    GridParams, PlantError,
};

/// Number of network states `[i_f_alpha, i_f_beta, v_alpha, v_beta, i_g_alpha, i_g_beta]`.
pub const N_STATES: usize = 6;
/// Index of `i_f_alpha` in the network state (`i_f_beta` follows), A.
pub const IDX_I_F: usize = 0;
/// Index of `v_alpha`, the capacitor voltage (`C_g` or `C_f`; `v_beta` follows), V.
pub const IDX_V: usize = 2;
/// Index of `i_g_alpha` (`i_g_beta` follows), A.
pub const IDX_I_G: usize = 4;

/// Network state matrix (6x6).
pub type NetworkMatrix = SMatrix<f64, N_STATES, N_STATES>;
/// Input matrix of one alpha-beta input (6x2).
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

    /// Names of the three state pairs (alpha-beta, or d-q in the
    /// linearisation), in the order of [`NetworkState`].
    pub fn state_names(&self) -> [&'static str; 3] {
        match self {
            Topology::L => ["i_f", "v", "i_g"],
            Topology::Lcl(_) => ["i_f", "v_c", "i_g"],
        }
    }

    /// [`Topology::state_names`] as the `d`, `q` pairs of the linearisation.
    pub fn dq_state_names(&self) -> [&'static str; N_STATES] {
        match self {
            Topology::L => ["i_f_d", "i_f_q", "v_d", "v_q", "i_g_d", "i_g_q"],
            Topology::Lcl(_) => ["i_f_d", "i_f_q", "v_c_d", "v_c_q", "i_g_d", "i_g_q"],
        }
    }

    /// Checks the topology's own parameters and that the grid's PCC
    /// capacitance `c_g_f` fits it (the LCL needs `c_g_f == 0`).
    pub fn validate(&self, c_g_f: f64) -> Result<(), PlantError> {
        match self {
            Topology::L => Ok(()),
            Topology::Lcl(p) => {
                p.validate()?;
                if c_g_f != 0.0 {
                    return Err(PlantError::NotInTopology {
                        name: "c_g_f",
                        value: c_g_f,
                        topology: "lcl",
                    });
                }
                Ok(())
            }
        }
    }

    /// The shunt admittance `Y_sh` and the series impedance `Z` seen from
    /// the measured node, at the stationary-frame complex frequency `s`
    /// (rad/s): the complex-vector transfer functions of the module docs.
    fn shunt_and_series(&self, grid: &GridParams, s: Complex64) -> (Complex64, Complex64) {
        match self {
            Topology::L => (s * grid.c_g_f, s * grid.l_g_h + grid.r_g_ohm),
            Topology::Lcl(p) => (
                s * p.c_f_f / (s * (p.r_d_ohm * p.c_f_f) + 1.0),
                s * (p.l_fg_h + grid.l_g_h) + (p.r_fg_ohm + grid.r_g_ohm),
            ),
        }
    }

    /// The grid admittance seen by the controller, `i_g,m = Y_g v_m`
    /// (current from the measured node into the network, source held), as a
    /// complex-vector transfer function of the stationary-frame `s`:
    /// `Y_g(s) = Y_sh(s) + 1/Z(s)`. In the dq frame at `omega_1` it is
    /// evaluated at `s + j omega_1`.
    pub fn grid_admittance(&self, grid: &GridParams, s: Complex64) -> Complex64 {
        let (y_sh, z) = self.shunt_and_series(grid, s);
        y_sh + z.inv()
    }

    /// The steady-state closure at the measured node at `omega_rad_s`:
    /// `(1/Z, Y_sh)`, so that `i_f = (1/Z + Y_sh) v_m - v_s / Z`.
    pub fn closure(&self, grid: &GridParams, omega_rad_s: f64) -> (Complex64, Complex64) {
        let (y_sh, z) = self.shunt_and_series(grid, J * omega_rad_s);
        (z.inv(), y_sh)
    }

    /// The converter voltage phasor that draws no converter current from a
    /// source phasor `v_s` at `omega_rad_s`: the measured node's open-circuit
    /// voltage, `v_s / (1 + Z Y_sh)`.
    pub fn open_circuit_voltage(
        &self,
        grid: &GridParams,
        v_s: Complex64,
        omega_rad_s: f64,
    ) -> Complex64 {
        let (y_sh, z) = self.shunt_and_series(grid, J * omega_rad_s);
        v_s / (Complex64::new(1.0, 0.0) + z * y_sh)
    }

    /// The state pairs (complex, in a frame rotating at `omega_rad_s`) in the
    /// steady state with measured-node voltage `v_m` and converter current
    /// `i_f`. The L filter without `C_g` keeps its `v` slot at zero.
    pub fn steady_state_pairs(
        &self,
        grid: &GridParams,
        v_m: Complex64,
        i_f: Complex64,
        omega_rad_s: f64,
    ) -> [Complex64; 3] {
        match self {
            Topology::L if grid.c_g_f > 0.0 => {
                [i_f, v_m, i_f - J * (omega_rad_s * grid.c_g_f) * v_m]
            }
            Topology::L => [i_f, Complex64::new(0.0, 0.0), i_f],
            Topology::Lcl(p) => {
                let v_c = v_m / (J * (omega_rad_s * p.r_d_ohm * p.c_f_f) + 1.0);
                [i_f, v_c, i_f - J * (omega_rad_s * p.c_f_f) * v_c]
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
    /// PCC capacitance `C_g`, F (0 = none; must be 0 with the LCL).
    pub c_g_f: f64,
}

/// The linear continuous-time network in alpha-beta,
///
/// ```text
/// dx/dt = A x + B_e e + B_s v_s
///     y = C x + D_e e + D_s v_s,     x = [i_f; v; i_g],  y = [i_f; v_m; i_g]   (alpha-beta pairs)
/// ```
///
/// with the converter voltage `e` and the source voltage `v_s` (V, alpha-beta)
/// as inputs and `y` the physical converter current, measured-node voltage
/// and grid current. With a capacitor (L filter) this is (P1)-(P3),
/// `C = I`, `D = 0`; the LCL filter is (N1)-(N4), `C` carrying the damping
/// resistor's drop.
///
/// The L filter without capacitor keeps the same layout as an embedding of
/// (P4) (`lumped`): the `i_f` rows are (P4), the `i_g` rows copy them (so
/// `i_g` stays equal to `i_f` when started equal), the `v` rows are zero,
/// and the output maps `y_i_f = y_i_g = x_i_f` and `y_v` = (P5). The extra
/// states are uncontrollable or unobservable modes at `s = 0` and do not
/// appear in any transfer function `C (sI - A)^-1 B + D`.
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
    /// Source-voltage feedthrough (non-zero only when `lumped`).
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
        topology.validate(c_g_f)?;
        Ok(Self {
            filter,
            topology,
            l_g_h,
            r_g_ohm,
            c_g_f,
        })
    }

    /// The continuous-time model: (P1)-(P5) or (N1)-(N4).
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
                    // (P5)
                    m.c[(v, f)] = (l_f * r_g - l_g * r_f) / l;
                    m.d_e[(v, ax)] = l_g / l;
                    m.d_s[(v, ax)] = l_f / l;
                }
                Topology::Lcl(p) => {
                    let (r_d, c_f) = (p.r_d_ohm, p.c_f_f);
                    let (l_2, r_2) = (p.l_fg_h + l_g, p.r_fg_ohm + r_g);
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

    /// Carries the state `x` (of `self`) into the network `next` (same
    /// filter and topology, another grid impedance) across the event, given
    /// the measured-node voltage `v_m_ab` just before it.
    ///
    /// Inductor currents are kept. Removing the L filter's `C_g` forces
    /// `i_f = i_g`; the impulsive PCC voltage this takes conserves the flux
    /// linkage, `i = (L_f i_f + L_g i_g)/(L_f + L_g)` (new `L_g`). Adding it
    /// connects it precharged to the PCC voltage just before the event, so
    /// the PCC voltage is continuous; an uncharged connection would be an
    /// inrush impulse the averaged model does not represent. A capacitor
    /// voltage stays as it is when the capacitor remains (always for the
    /// LCL's `C_f`).
    pub fn carry_state(&self, next: &Network, x: &mut NetworkState, v_m_ab: [f64; 2]) {
        let (before, after) = (self.model().lumped, next.model().lumped);
        let l_f = self.filter.l_f_h;
        for (ax, v_m) in v_m_ab.into_iter().enumerate() {
            let (f, v, g) = (IDX_I_F + ax, IDX_V + ax, IDX_I_G + ax);
            match (before, after) {
                (false, true) => {
                    let i = (l_f * x[f] + next.l_g_h * x[g]) / (l_f + next.l_g_h);
                    x[f] = i;
                    x[g] = i;
                    x[v] = 0.0;
                }
                (true, false) => x[v] = v_m,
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
