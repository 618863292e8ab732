//! The coefficients of the exact discretisation (P7): what the discrete
//! plant *is*, apart from its state; the source map and the source
//! perturbation (P8).

use nalgebra::{SMatrix, Vector2};
use num_complex::Complex64;

use super::network::{
    ContinuousModel, InputMatrix, NetworkMatrix, NetworkState, IDX_I_F, IDX_I_G, IDX_V, N_STATES,
};
use super::numerics::{clarke, expm, rotation};
use super::params::{check_finite, PlantError};
use super::{IDX_E, IDX_U, N_W, N_Z};

/// Zero-order-hold discretisation of the converter input (P7):
/// `expm([A B_e; 0 0] T_s) = [Phi Gamma; 0 I]`.
pub(super) fn discretise_converter_input(
    model: &ContinuousModel,
    ts_s: f64,
) -> Result<(NetworkMatrix, InputMatrix), PlantError> {
    let mut f = SMatrix::<f64, N_Z, N_Z>::zeros();
    f.fixed_view_mut::<N_STATES, N_STATES>(0, 0)
        .copy_from(&(model.a * ts_s));
    f.fixed_view_mut::<N_STATES, 2>(0, N_STATES)
        .copy_from(&(model.b_e * ts_s));
    let ex = expm(&f).ok_or(PlantError::Discretisation)?;
    Ok((
        ex.fixed_view::<N_STATES, N_STATES>(0, 0).into_owned(),
        ex.fixed_view::<N_STATES, 2>(0, N_STATES).into_owned(),
    ))
}

/// Response of the network over one period to the rotating source (P6), (P7):
/// `expm([A B_s; 0 omega J] T_s) = [Phi Psi; 0 R]`; returns `Psi` (per volt of
/// `V_hat`).
pub(super) fn discretise_source(
    model: &ContinuousModel,
    omega_rad_s: f64,
    ts_s: f64,
) -> Result<InputMatrix, PlantError> {
    let mut f = SMatrix::<f64, N_Z, N_Z>::zeros();
    f.fixed_view_mut::<N_STATES, N_STATES>(0, 0)
        .copy_from(&(model.a * ts_s));
    f.fixed_view_mut::<N_STATES, 2>(0, N_STATES)
        .copy_from(&(model.b_s * ts_s));
    let w = omega_rad_s * ts_s;
    f[(IDX_U, IDX_U + 1)] = -w;
    f[(IDX_U + 1, IDX_U)] = w;
    let ex = expm(&f).ok_or(PlantError::Discretisation)?;
    Ok(ex.fixed_view::<N_STATES, 2>(0, N_STATES).into_owned())
}

/// The source as a linear map of the unit oscillator `u` of (P6),
/// `v_s = S u` (V, alpha-beta).
///
/// A balanced source is `S = V_hat I`. Any other three-wire source (per-phase
/// amplitudes and angles, zero sequence dropped) is a general real 2x2 `S`,
/// split into the part that commutes with `J` (`pos = a I + b J`: the
/// positive sequence, rotating with `u`) and the part that anticommutes
/// with it (`neg`: the negative sequence, `neg R(omega t) = R(-omega t) neg`,
/// rotating against `u`). Each part has its own exact response over a
/// period, `Psi(omega)` and `Psi(-omega)` of (P7), so the step stays one
/// matrix-vector product.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum SourceMap {
    /// `S = V_hat I`, V peak.
    Balanced { v_peak_v: f64 },
    /// `S = pos + neg`, V.
    Unbalanced {
        pos: SMatrix<f64, 2, 2>,
        neg: SMatrix<f64, 2, 2>,
    },
}

impl SourceMap {
    /// From per-phase peak voltages (V) and angles (rad):
    /// `v_x(t) = amplitude_x cos(theta(t) + angle_x)`, with the zero
    /// sequence dropped.
    pub(super) fn from_phases(v_peak_abc_v: [f64; 3], angle_abc_rad: [f64; 3]) -> Self {
        // v_x = amplitude_x (cos angle_x cos theta - sin angle_x sin theta):
        // the columns of the 3x2 map from u, each taken to alpha-beta.
        let col = |f: fn(f64) -> f64, sign: f64| {
            clarke(core::array::from_fn(|x| {
                sign * v_peak_abc_v[x] * f(angle_abc_rad[x])
            }))
        };
        let s = SMatrix::<f64, 2, 2>::from_columns(&[col(f64::cos, 1.0), col(f64::sin, -1.0)]);
        let (a, b) = (0.5 * (s[(0, 0)] + s[(1, 1)]), 0.5 * (s[(1, 0)] - s[(0, 1)]));
        let pos = SMatrix::<f64, 2, 2>::new(a, -b, b, a);
        SourceMap::Unbalanced { pos, neg: s - pos }
    }

    /// `S` itself.
    pub(super) fn matrix(&self) -> SMatrix<f64, 2, 2> {
        match *self {
            SourceMap::Balanced { v_peak_v } => SMatrix::<f64, 2, 2>::identity() * v_peak_v,
            SourceMap::Unbalanced { pos, neg } => pos + neg,
        }
    }

    /// The positive-sequence gain `a + j b` (`pos = a I + b J`), V.
    pub(super) fn positive_sequence(&self) -> Complex64 {
        match *self {
            SourceMap::Balanced { v_peak_v } => Complex64::new(v_peak_v, 0.0),
            SourceMap::Unbalanced { pos, .. } => Complex64::new(pos[(0, 0)], pos[(1, 0)]),
        }
    }

    pub(super) fn is_balanced(&self) -> bool {
        matches!(self, SourceMap::Balanced { .. })
    }
}

/// Coefficients of (P7): what the discrete plant *is*, apart from its state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Discretisation {
    /// `[Phi S_Psi Gamma; 0 R 0]`: `[x; u]_{k+1} = m [x; u; e]_k`, with
    /// `S_Psi = V_hat Psi(omega)` (balanced) or `Psi(omega) pos + Psi(-omega) neg`.
    pub(super) m: SMatrix<f64, N_Z, N_W>,
    /// `Psi(omega)` per volt of source amplitude, kept for amplitude changes.
    pub(super) psi_s: InputMatrix,
    /// `Psi(-omega)` per volt (only kept up to date while unbalanced).
    pub(super) psi_neg: InputMatrix,
    pub(super) source: SourceMap,
    pub(super) lumped: bool,
}

impl Discretisation {
    /// Full discretisation: the matrix exponentials of (P7) (one more for
    /// an unbalanced source).
    pub(super) fn new(
        model: &ContinuousModel,
        omega_rad_s: f64,
        ts_s: f64,
        source: SourceMap,
    ) -> Result<Self, PlantError> {
        let (phi, gamma) = discretise_converter_input(model, ts_s)?;
        let psi_s = discretise_source(model, omega_rad_s, ts_s)?;
        let psi_neg = if source.is_balanced() {
            InputMatrix::zeros()
        } else {
            discretise_source(model, -omega_rad_s, ts_s)?
        };
        let mut m = SMatrix::<f64, N_Z, N_W>::zeros();
        m.fixed_view_mut::<N_STATES, N_STATES>(0, 0).copy_from(&phi);
        m.fixed_view_mut::<N_STATES, 2>(0, IDX_E).copy_from(&gamma);
        let mut d = Self {
            m,
            psi_s,
            psi_neg,
            source,
            lumped: model.lumped,
        };
        d.set_source(psi_s, psi_neg, omega_rad_s * ts_s);
        Ok(d)
    }

    /// Installs the source columns for a new frequency (`Psi(+-omega)`, `R`).
    pub(super) fn set_source(
        &mut self,
        psi_s: InputMatrix,
        psi_neg: InputMatrix,
        angle_per_step_rad: f64,
    ) {
        self.psi_s = psi_s;
        self.psi_neg = psi_neg;
        self.m
            .fixed_view_mut::<2, 2>(IDX_U, IDX_U)
            .copy_from(&rotation(angle_per_step_rad));
        self.install_source();
    }

    /// A balanced source of a new peak amplitude, V.
    pub(super) fn set_amplitude(&mut self, v_peak_v: f64) {
        self.source = SourceMap::Balanced { v_peak_v };
        self.install_source();
    }

    /// Writes the source columns of `m` from `source` and `Psi(+-omega)`.
    fn install_source(&mut self) {
        let block = match self.source {
            SourceMap::Balanced { v_peak_v } => self.psi_s * v_peak_v,
            SourceMap::Unbalanced { pos, neg } => self.psi_s * pos + self.psi_neg * neg,
        };
        self.m
            .fixed_view_mut::<N_STATES, 2>(0, IDX_U)
            .copy_from(&block);
        if self.lumped {
            // Bit-exact embedding: the i_g slot is computed by the same row as
            // i_f, the v slot stays zero.
            for ax in 0..2 {
                let row_f = self.m.row(IDX_I_F + ax).into_owned();
                self.m.set_row(IDX_I_G + ax, &row_f);
                self.m.row_mut(IDX_V + ax).fill(0.0);
            }
        }
    }
}

/// A linear frequency ramp in progress, counted in control periods.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct FrequencyRamp {
    pub(super) f_start_hz: f64,
    pub(super) rocof_hz_s: f64,
    pub(super) n_steps: u64,
    /// Ramp steps completed.
    pub(super) k: u64,
}

// ---------------------------------------------------------------------------
// Source perturbation (P8)
// ---------------------------------------------------------------------------

/// One rotating component of a source perturbation (P8): the alpha-beta
/// voltage `phasor_ab_v * exp(j omega_rad_s (t - t_0))` (complex form
/// `alpha + j beta`, V peak), `omega_rad_s` of either sign (negative: a
/// negative-sequence component).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotatingComponent {
    /// Angular frequency in the stationary frame, rad/s (any sign).
    pub omega_rad_s: f64,
    /// Value at `t_0` (when it is set), complex alpha-beta, V.
    pub phasor_ab_v: Complex64,
}

/// The response over one period of the network to a unit rotating input
/// on the source terminals, (P7): `expm([A B_s; 0 omega J] T_s) = [Phi Psi;
/// 0 R]`, returns `Psi` (10x2, per volt of the input's alpha-beta value at
/// the start of the period). Exact for the continuous sinusoid. Errors name
/// a non-finite frequency or period.
pub fn rotating_input_response(
    model: &ContinuousModel,
    omega_rad_s: f64,
    ts_s: f64,
) -> Result<InputMatrix, PlantError> {
    check_finite("omega_rad_s", omega_rad_s)?;
    if check_finite("ts_s", ts_s)? <= 0.0 {
        return Err(PlantError::NonPositiveSamplePeriod { ts_s });
    }
    discretise_source(model, omega_rad_s, ts_s)
}

/// The perturbation's oscillators and their exact responses.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct SourcePerturbation {
    pub(super) omega_rad_s: Vec<f64>,
    /// `Psi(omega_k)` per volt (10x2); without capacitor in the embedding of
    /// [`ContinuousModel`] (`i_g` rows copied from `i_f`, `v` rows zero).
    pub(super) psi: Vec<InputMatrix>,
    /// `R(omega_k T_s)`.
    pub(super) rot: Vec<SMatrix<f64, 2, 2>>,
    /// The components' alpha-beta values now, V.
    pub(super) u: Vec<Vector2<f64>>,
}

impl SourcePerturbation {
    pub(super) fn new(
        model: &ContinuousModel,
        ts_s: f64,
        components: &[RotatingComponent],
    ) -> Result<Self, PlantError> {
        let mut p = Self {
            omega_rad_s: components.iter().map(|c| c.omega_rad_s).collect(),
            psi: Vec::with_capacity(components.len()),
            rot: components
                .iter()
                .map(|c| rotation(c.omega_rad_s * ts_s))
                .collect(),
            u: components
                .iter()
                .map(|c| Vector2::new(c.phasor_ab_v.re, c.phasor_ab_v.im))
                .collect(),
        };
        p.discretise(model, ts_s)?;
        Ok(p)
    }

    /// The same oscillators (values kept) for a new network.
    pub(super) fn rediscretise(
        &self,
        model: &ContinuousModel,
        ts_s: f64,
    ) -> Result<Self, PlantError> {
        let mut p = self.clone();
        p.discretise(model, ts_s)?;
        Ok(p)
    }

    fn discretise(&mut self, model: &ContinuousModel, ts_s: f64) -> Result<(), PlantError> {
        self.psi.clear();
        for &w in &self.omega_rad_s {
            let mut psi = discretise_source(model, w, ts_s)?;
            if model.lumped {
                for ax in 0..2 {
                    let row_f = psi.row(IDX_I_F + ax).into_owned();
                    psi.set_row(IDX_I_G + ax, &row_f);
                    psi.row_mut(IDX_V + ax).fill(0.0);
                }
            }
            self.psi.push(psi);
        }
        Ok(())
    }

    /// Sum of the components now, alpha-beta, V.
    pub(super) fn value(&self) -> Vector2<f64> {
        self.u.iter().sum()
    }

    /// The network response over the coming period; advances the oscillators.
    pub(super) fn advance(&mut self) -> NetworkState {
        let mut dx = NetworkState::zeros();
        for ((psi, rot), u) in self.psi.iter().zip(&self.rot).zip(self.u.iter_mut()) {
            dx += psi * *u;
            *u = rot * *u;
        }
        dx
    }
}

// ---------------------------------------------------------------------------
// Plant
// ---------------------------------------------------------------------------
