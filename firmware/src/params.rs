//! Parameter sets (the paper's Table I and Table II) and their validation
//! into SI design values.
//!
//! A [`Params`] is what a user writes down, in per unit where the paper
//! does. [`Params::design`] checks every field and returns either a
//! [`Design`] in SI units or a [`ParamError`] naming the offending field.
//! Nothing here panics.
//!
//! Per-unit bases (amplitude-invariant dq, peak values):
//! `V_base = sqrt(2/3) V_ll,rms`, `I_base = (2/3) S_base / V_base`,
//! `Z_base = V_ll,rms^2 / S_base`, `L_base = Z_base / omega_base`.

use crate::feedforward::Feedforward;
use crate::power_loops::{PowerLoopDesign, PowerLoopGains};
use crate::real::{min2, Real};
use crate::virtual_admittance::VaDesign;
use core::fmt;

mod builder;
#[macro_use]
mod schema;
pub use builder::ParamsBuilder;

crate::params_schema!(define_params);

const PI: f64 = core::f64::consts::PI;

/// Limits and outer-loop settings shared by every built-in set; the
/// defaults of [`ParamsBuilder`].
const DEFAULTS: Params<f64> = Params {
    s_base_va: 1.0,
    v_base_ll_rms_v: 1.0,
    f_base_hz: 50.0,
    l_f_pu: 0.15,
    r_f_pu: 0.015,
    f_s_hz: 4000.0,
    l_v_pu: 0.3,
    r_v_pu: 0.15,
    f_ireg_hz: 200.0,
    feedforward: Feedforward::LowPass { f_ff_hz: 50.0 },
    f_pqreg_hz: 5.0,
    f_pq_filter_hz: 0.0,
    va: VaDesign::Imc,
    i_ref_limit_pu: 1.2,
    i_trip_pu: 2.0,
    e0_pu: 1.0,
    e_min_pu: 0.5,
    e_max_pu: 1.5,
    f_dev_max_hz: 5.0,
    v_meas_max_pu: 3.0,
    v_dc_min_pu: 0.5,
    v_dc_max_pu: 10.0,
    delay_compensation: false,
    ramp_pu_per_s: 2.0,
    f_pll_hz: 20.0,
    t_restart_s: 0.2,
    restart_max: 3,
    restart_window_s: 60.0,
    x_g_est_pu: 0.25,
};

/// The paper's Table I (100 MW, 400 kV, 4 kHz), `f_ff = 50 Hz`, IMC VA.
pub const TABLE_I: Params<f64> = Params {
    s_base_va: 100e6,
    v_base_ll_rms_v: 400e3,
    ..DEFAULTS
};

/// Table II's filter, in SI: `L_f = 950 uH`, `R_f = 115 mOhm`.
const TABLE_II_L_F_H: f64 = 950e-6;
const TABLE_II_R_F_OHM: f64 = 0.115;

const fn table_ii(s_base_va: f64) -> Params<f64> {
    let z_base = 100.0 * 100.0 / s_base_va;
    Params {
        s_base_va,
        v_base_ll_rms_v: 100.0,
        l_f_pu: TABLE_II_L_F_H * 2.0 * PI * 50.0 / z_base,
        r_f_pu: TABLE_II_R_F_OHM / z_base,
        f_s_hz: 50_000.0,
        l_v_pu: 0.3,
        r_v_pu: 0.03,
        f_ireg_hz: 2500.0,
        feedforward: Feedforward::LowPass { f_ff_hz: 150.0 },
        f_pqreg_hz: 1.0,
        ..DEFAULTS
    }
}

/// The paper's Table II at `S_base = 1 kW` (admittance measurements).
pub const TABLE_II_1KW: Params<f64> = table_ii(1000.0);
/// The paper's Table II at `S_base = 5 kW` (stability tests), `f_ff = 150 Hz`.
pub const TABLE_II_5KW: Params<f64> = table_ii(5000.0);

/// The base current `I_base = (2/3) S_base / V_base` a parameter set may
/// imply \[A peak\]: from a 1 kVA, 690 V converter (1.2 A) with a decade to
/// spare, to an aggregated 500 MVA wind park modelled at 690 V (0.6 MA).
/// See `docs/parameters.md`.
pub const I_BASE_RANGE_A: (f64, f64) = (0.1, 1e6);

/// The slowest continuous pole the design accepts, in units of `f_s`
/// \[rad/s per Hz\]: `|p| T_s >= 1e-5`. A Tustin pole `(1 + p T_s/2) / (1 -
/// p T_s/2)` then differs from 1 by at least 1e-5, about 170 f32 ulps.
pub const MIN_POLE_TS: f64 = 1e-5;

/// Why a value was refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reason {
    /// NaN or infinite.
    NotFinite,
    /// Zero or negative where only positive values make sense.
    NotPositive,
    /// A frequency at or above the Nyquist frequency `f_s/2`.
    AtOrAboveNyquist {
        /// `f_s / 2` \[Hz\].
        nyquist_hz: f64,
    },
    /// A current-loop bandwidth the sampling rate cannot hold: with the
    /// 1.5 `T_s` control delay, `f_ireg > f_s/9` leaves less than 30 deg of
    /// phase margin.
    TooFastForSampling {
        /// Highest accepted value \[Hz\].
        max_hz: f64,
    },
    /// Outside `[min, max]`.
    OutOfRange {
        /// Lowest accepted value.
        min: f64,
        /// Highest accepted value.
        max: f64,
    },
}

/// A refused parameter: which one, its value and why.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParamError {
    /// The field.
    pub param: Param,
    /// Its value (as `f64`).
    pub value: f64,
    /// Why it was refused.
    pub reason: Reason,
}

/// `x` as written in a message: plainly, or in scientific notation when
/// plain digits would be many (`1e300`, not 301 digits).
struct Num(f64);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let a = self.0.abs();
        if a.is_finite() && a != 0.0 && !(1e-4..1e7).contains(&a) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "parameter `{}` = {}: ",
            self.param.name(),
            Num(self.value)
        )?;
        match self.reason {
            Reason::NotFinite => write!(f, "must be a finite number"),
            Reason::NotPositive => write!(f, "must be positive"),
            Reason::AtOrAboveNyquist { nyquist_hz } => {
                write!(
                    f,
                    "must be below the Nyquist frequency f_s/2 = {nyquist_hz} Hz"
                )
            }
            Reason::TooFastForSampling { max_hz } => write!(
                f,
                "too fast for the sampling rate: at most f_s/9 = {max_hz} Hz keeps 30 deg of \
                 phase margin with the 1.5 T_s control delay"
            ),
            Reason::OutOfRange { min, max } => {
                write!(f, "must lie in [{}, {}]", Num(min), Num(max))
            }
        }
    }
}

impl core::error::Error for ParamError {}

fn err<T: Real>(param: Param, value: T, reason: Reason) -> ParamError {
    ParamError {
        param,
        value: value.to_f64_lossless(),
        reason,
    }
}

fn finite<T: Real>(param: Param, v: T) -> Result<T, ParamError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(err(param, v, Reason::NotFinite))
    }
}

fn positive<T: Real>(param: Param, v: T) -> Result<T, ParamError> {
    if finite(param, v)? > T::zero() {
        Ok(v)
    } else {
        Err(err(param, v, Reason::NotPositive))
    }
}

fn within<T: Real>(param: Param, v: T, min: T, max: T) -> Result<T, ParamError> {
    if finite(param, v)? >= min && v <= max {
        Ok(v)
    } else {
        Err(err(
            param,
            v,
            Reason::OutOfRange {
                min: min.to_f64_lossless(),
                max: max.to_f64_lossless(),
            },
        ))
    }
}

/// A positive value inside the field's [`Param::plausible_range`].
///
/// Inlined: `param` is a constant at every call, so its range is two
/// constants, not a table lookup, and a built-in table's checks fold away.
#[inline(always)]
fn plausible<T: Real>(param: Param, v: T) -> Result<T, ParamError> {
    let (min, max) = param.plausible_range();
    within(param, positive(param, v)?, T::lit(min), T::lit(max))
}

/// A validated frequency below Nyquist.
fn below_nyquist<T: Real>(param: Param, v: T, f_s_hz: T) -> Result<T, ParamError> {
    let nyquist = f_s_hz / T::lit(2.0);
    if positive(param, v)? < nyquist {
        Ok(v)
    } else {
        Err(err(
            param,
            v,
            Reason::AtOrAboveNyquist {
                nyquist_hz: nyquist.to_f64_lossless(),
            },
        ))
    }
}

/// Checks power references `P_r`, `Q_r` \[pu\] as
/// [`Controller::set_power_references`](crate::Controller::set_power_references)
/// does: finite, within [`Param::plausible_range`] of [`Param::PRef`] and
/// [`Param::QRef`].
///
/// ```
/// use gfm_firmware::{check_power_references, Param};
/// assert_eq!(check_power_references(0.5_f32, -0.3), Ok((0.5, -0.3)));
/// assert_eq!(check_power_references(0.5_f64, 3.0).unwrap_err().param, Param::QRef);
/// ```
pub fn check_power_references<T: Real>(p_r_pu: T, q_r_pu: T) -> Result<(T, T), ParamError> {
    let check = |param: Param, v: T| {
        let (min, max) = param.plausible_range();
        within(param, v, T::lit(min), T::lit(max))
    };
    Ok((check(Param::PRef, p_r_pu)?, check(Param::QRef, q_r_pu)?))
}

/// Per-unit bases, SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bases<T> {
    /// `S_base` \[VA\].
    pub s_va: T,
    /// Peak phase voltage `sqrt(2/3) V_ll,rms` \[V\].
    pub v_peak_v: T,
    /// Peak phase current `(2/3) S / V_peak` \[A\].
    pub i_peak_a: T,
    /// `Z_base = V_ll^2 / S` \[Ohm\].
    pub z_ohm: T,
    /// `omega_base = 2 pi f_base` [rad/s].
    pub omega_rad_s: T,
}

/// Limits in SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits<T> {
    /// `|i_r|` limit \[A\].
    pub i_ref_a: T,
    /// Overcurrent trip, any phase [A peak].
    pub i_trip_a: T,
    /// Absurd phase voltage [V peak].
    pub v_meas_max_v: T,
    /// Dc-link window \[V\].
    pub v_dc_min_v: T,
    /// Dc-link window \[V\].
    pub v_dc_max_v: T,
}

/// A validated parameter set in SI units: what the blocks are built from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Design<T> {
    /// Per-unit bases.
    pub bases: Bases<T>,
    /// Sample period `T_s` \[s\].
    pub ts_s: T,
    /// `omega_g` used by the VA and the decoupling (= `omega_base`) [rad/s].
    pub omega_g_rad_s: T,
    /// `L_f` \[H\].
    pub l_f_h: T,
    /// `R_f` \[Ohm\].
    pub r_f_ohm: T,
    /// `L_v` \[H\].
    pub l_v_h: T,
    /// `R_v` \[Ohm\].
    pub r_v_ohm: T,
    /// Current controller `k_p = omega_ireg L_f` \[Ohm\].
    pub k_p: T,
    /// Current controller `k_i = omega_ireg R_f` [Ohm/s].
    pub k_i: T,
    /// Voltage feedforward.
    pub feedforward: Feedforward<T>,
    /// VA design.
    pub va: VaDesign,
    /// Outer loops.
    pub power: PowerLoopGains<T>,
    /// Limits.
    pub limits: Limits<T>,
    /// Output-angle delay compensation.
    pub delay_compensation: bool,
    /// Start-up, reference ramp and automatic restart.
    pub supervisor: SupervisorDesign<T>,
}

/// The supervisor's settings, validated (see [`Params`] for each).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SupervisorDesign<T> {
    /// \[pu/s\]
    pub ramp_pu_per_s: T,
    /// \[Hz\]
    pub f_pll_hz: T,
    /// \[s\]
    pub t_restart_s: T,
    /// Restarts per window.
    pub restart_max: u32,
    /// \[s\]
    pub restart_window_s: T,
}

impl<T: Real> Params<T> {
    /// Checks the feedforward against the sampling rate.
    pub fn check_feedforward(ff: Feedforward<T>, f_s_hz: T) -> Result<Feedforward<T>, ParamError> {
        if let Feedforward::LowPass { f_ff_hz } = ff {
            below_nyquist(Param::FFf, f_ff_hz, f_s_hz)?;
            plausible(Param::FFf, f_ff_hz)?;
        }
        Ok(ff)
    }

    /// Validates every field and derives the SI design values.
    ///
    /// Every field must lie in its plausible range ([`Param::plausible_range`],
    /// reasoned in `docs/parameters.md`), and the fields must fit each
    /// other: the grid frequency well below Nyquist, `f_ireg <= f_s/9`,
    /// `f_pqreg <= f_ireg/10`, `I_trip > |i_r|` limit, `E_min <= E_0 <=
    /// E_max`, and a base current `I_base` in [`I_BASE_RANGE_A`].
    ///
    /// ```
    /// use gfm_firmware::{Params, Param, TABLE_I};
    /// let mut p = Params::<f32>::from_f64(&TABLE_I);
    /// assert!(p.design().is_ok());
    /// p.l_f_pu = -0.1;
    /// assert_eq!(p.design().unwrap_err().param, Param::LF);
    /// p.l_f_pu = 1e4;
    /// assert_eq!(p.design().unwrap_err().param, Param::LF);
    /// ```
    pub fn design(&self) -> Result<Design<T>, ParamError> {
        self.validate()?;
        Ok(self.derive())
    }

    /// The checks of [`Self::design`], without deriving the design: `Ok`
    /// exactly when [`Self::design`] is.
    pub fn validate(&self) -> Result<(), ParamError> {
        let two = T::lit(2.0);
        let two_pi = two * T::PI();
        let s = plausible(Param::SBase, self.s_base_va)?;
        let v_ll = plausible(Param::VBase, self.v_base_ll_rms_v)?;
        let f_base = plausible(Param::FBase, self.f_base_hz)?;
        let f_s = plausible(Param::FS, self.f_s_hz)?;
        let nyquist = f_s / two;
        // The grid frequency itself must be well inside the sampled band.
        if f_base >= nyquist / T::lit(4.0) {
            return Err(err(
                Param::FBase,
                f_base,
                Reason::OutOfRange {
                    min: 0.0,
                    max: (nyquist / T::lit(4.0)).to_f64_lossless(),
                },
            ));
        }
        // The base current `(2/3) S / V_peak = sqrt(2/3) S / V_ll` must be
        // one a converter can carry: refuse the power for this voltage.
        let sqrt_2_3 = T::lit(crate::transforms::PEAK_PER_LL_RMS);
        let (i_min, i_max) = I_BASE_RANGE_A;
        let s_min = T::lit(i_min) * v_ll / sqrt_2_3;
        let s_max = T::lit(i_max) * v_ll / sqrt_2_3;
        within(Param::SBase, s, s_min, s_max)?;
        let l_f_pu = plausible(Param::LF, self.l_f_pu)?;
        let r_f_pu = plausible(Param::RF, self.r_f_pu)?;
        // The current controller's integral zero `k_i/k_p = R_f/L_f` is a
        // pole of the conventional VA and a section of the IMC one; below
        // `MIN_POLE_TS f_s` its Tustin pole rounds to 1 in f32 (and the
        // section's steady state to 0/0).
        let r_f_min = T::lit(MIN_POLE_TS) * f_s * l_f_pu / (two_pi * f_base);
        within(
            Param::RF,
            r_f_pu,
            r_f_min,
            T::lit(Param::RF.plausible_range().1),
        )?;
        plausible(Param::LV, self.l_v_pu)?;
        plausible(Param::RV, self.r_v_pu)?;
        let f_ireg = below_nyquist(Param::FIreg, self.f_ireg_hz, f_s)?;
        let f_ireg_max = f_s / T::lit(9.0);
        if f_ireg > f_ireg_max {
            return Err(err(
                Param::FIreg,
                f_ireg,
                Reason::TooFastForSampling {
                    max_hz: f_ireg_max.to_f64_lossless(),
                },
            ));
        }
        plausible(Param::FIreg, f_ireg)?;
        Self::check_feedforward(self.feedforward, f_s)?;
        let f_pq_max = f_ireg / T::lit(10.0);
        let f_pq = within(
            Param::FPqreg,
            positive(Param::FPqreg, self.f_pqreg_hz)?,
            T::lit(Param::FPqreg.plausible_range().0),
            f_pq_max,
        )?;
        let f_pq_filter = finite(Param::FPqFilter, self.f_pq_filter_hz)?;
        if f_pq_filter != T::zero() {
            within(Param::FPqFilter, f_pq_filter, T::lit(10.0) * f_pq, nyquist)?;
        }
        let i_ref = plausible(Param::IRefLimit, self.i_ref_limit_pu)?;
        let i_trip = positive(Param::ITrip, self.i_trip_pu)?;
        if i_trip <= i_ref {
            return Err(err(
                Param::ITrip,
                i_trip,
                Reason::OutOfRange {
                    min: i_ref.to_f64_lossless(),
                    max: Param::ITrip.plausible_range().1,
                },
            ));
        }
        plausible(Param::ITrip, i_trip)?;
        let e_min = plausible(Param::EMin, self.e_min_pu)?;
        let e_max = within(
            Param::EMax,
            self.e_max_pu,
            e_min,
            T::lit(Param::EMax.plausible_range().1),
        )?;
        within(Param::E0, self.e0_pu, e_min, e_max)?;
        let f_dev = within(Param::FDevMax, self.f_dev_max_hz, T::zero(), f_base / two)?;
        positive(Param::FDevMax, f_dev)?;
        plausible(Param::VMeasMax, self.v_meas_max_pu)?;
        let v_dc_min = plausible(Param::VDcMin, self.v_dc_min_pu)?;
        within(
            Param::VDcMax,
            self.v_dc_max_pu,
            v_dc_min,
            T::lit(Param::VDcMax.plausible_range().1),
        )?;
        within(
            Param::RampRate,
            positive(Param::RampRate, self.ramp_pu_per_s)?,
            T::zero(),
            T::lit(1e4),
        )?;
        within(
            Param::FPll,
            positive(Param::FPll, self.f_pll_hz)?,
            T::zero(),
            min2(f_base, f_s / T::lit(20.0)),
        )?;
        within(Param::TRestart, self.t_restart_s, T::zero(), T::lit(3600.0))?;
        if self.restart_max > 100 {
            return Err(ParamError {
                param: Param::RestartMax,
                value: f64::from(self.restart_max),
                reason: Reason::OutOfRange {
                    min: 0.0,
                    max: 100.0,
                },
            });
        }
        within(
            Param::RestartWindow,
            positive(Param::RestartWindow, self.restart_window_s)?,
            T::zero(),
            T::lit(86_400.0),
        )?;
        within(Param::XGEst, self.x_g_est_pu, T::zero(), T::lit(2.0))?;
        Ok(())
    }

    /// The SI design values of fields that passed [`Self::validate`]
    /// (infallible, so that the caller builds it in place).
    pub(crate) fn derive(&self) -> Design<T> {
        let two = T::lit(2.0);
        let two_pi = two * T::PI();
        let (s, v_ll) = (self.s_base_va, self.v_base_ll_rms_v);
        let omega_base = two_pi * self.f_base_hz;
        let v_peak = v_ll * T::lit(0.816_496_580_927_726);
        let i_peak = two * s / (T::lit(3.0) * v_peak);
        let z_base = v_ll * v_ll / s;
        let l_base = z_base / omega_base;
        let l_f = self.l_f_pu * l_base;
        let r_f = self.r_f_pu * z_base;
        let omega_ireg = two_pi * self.f_ireg_hz;
        let ts = T::one() / self.f_s_hz;
        let power = PowerLoopGains::design(&PowerLoopDesign {
            alpha_rad_s: two_pi * self.f_pqreg_hz,
            l_v_pu: self.l_v_pu,
            r_v_pu: self.r_v_pu,
            e0_pu: self.e0_pu,
            e_min_pu: self.e_min_pu,
            e_max_pu: self.e_max_pu,
            d_omega_max_rad_s: two_pi * self.f_dev_max_hz,
            omega0_rad_s: omega_base,
            f_filter_hz: self.f_pq_filter_hz,
            ts_s: ts,
            x_g_est_pu: self.x_g_est_pu,
        });
        Design {
            bases: Bases {
                s_va: s,
                v_peak_v: v_peak,
                i_peak_a: i_peak,
                z_ohm: z_base,
                omega_rad_s: omega_base,
            },
            ts_s: ts,
            omega_g_rad_s: omega_base,
            l_f_h: l_f,
            r_f_ohm: r_f,
            l_v_h: self.l_v_pu * l_base,
            r_v_ohm: self.r_v_pu * z_base,
            k_p: omega_ireg * l_f,
            k_i: omega_ireg * r_f,
            feedforward: self.feedforward,
            va: self.va,
            power,
            limits: Limits {
                i_ref_a: self.i_ref_limit_pu * i_peak,
                i_trip_a: self.i_trip_pu * i_peak,
                v_meas_max_v: self.v_meas_max_pu * v_peak,
                v_dc_min_v: self.v_dc_min_pu * v_peak,
                v_dc_max_v: self.v_dc_max_pu * v_peak,
            },
            delay_compensation: self.delay_compensation,
            supervisor: SupervisorDesign {
                ramp_pu_per_s: self.ramp_pu_per_s,
                f_pll_hz: self.f_pll_hz,
                t_restart_s: self.t_restart_s,
                restart_max: self.restart_max,
                restart_window_s: self.restart_window_s,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_in_tables_validate_to_the_papers_si_values() {
        let d = TABLE_I.design().unwrap();
        assert!((d.bases.z_ohm - 1600.0).abs() < 1e-9);
        assert!((d.l_f_h - 0.15 * 1600.0 / (100.0 * core::f64::consts::PI)).abs() < 1e-12);
        assert!((d.ts_s - 250e-6).abs() < 1e-15);
        let d = TABLE_II_5KW.design().unwrap();
        assert!((d.l_f_h - 950e-6).abs() < 1e-15 && (d.r_f_ohm - 0.115).abs() < 1e-15);
        let d1 = TABLE_II_1KW.design().unwrap();
        assert!((d1.l_f_h - 950e-6).abs() < 1e-15 && (d1.bases.z_ohm - 10.0).abs() < 1e-12);
        assert!(Params::<f32>::from_f64(&TABLE_II_5KW).design().is_ok());
    }

    type Case = (&'static str, fn(&mut Params<f64>), Param);

    #[test]
    fn every_invalid_field_returns_its_typed_error() {
        let cases: &[Case] = &[
            ("negative base power", |p| p.s_base_va = -1.0, Param::SBase),
            (
                "NaN base voltage",
                |p| p.v_base_ll_rms_v = f64::NAN,
                Param::VBase,
            ),
            ("zero base frequency", |p| p.f_base_hz = 0.0, Param::FBase),
            (
                "grid frequency near Nyquist",
                |p| p.f_base_hz = 1000.0,
                Param::FBase,
            ),
            ("negative L_f", |p| p.l_f_pu = -0.15, Param::LF),
            ("infinite L_f", |p| p.l_f_pu = f64::INFINITY, Param::LF),
            ("zero R_f", |p| p.r_f_pu = 0.0, Param::RF),
            ("zero f_s", |p| p.f_s_hz = 0.0, Param::FS),
            ("zero L_v", |p| p.l_v_pu = 0.0, Param::LV),
            ("negative R_v", |p| p.r_v_pu = -0.1, Param::RV),
            ("f_ireg at Nyquist", |p| p.f_ireg_hz = 2000.0, Param::FIreg),
            (
                "f_ireg too fast for f_s",
                |p| p.f_ireg_hz = 600.0,
                Param::FIreg,
            ),
            (
                "f_ff at Nyquist",
                |p| p.feedforward = Feedforward::LowPass { f_ff_hz: 2000.0 },
                Param::FFf,
            ),
            (
                "negative f_ff",
                |p| p.feedforward = Feedforward::LowPass { f_ff_hz: -5.0 },
                Param::FFf,
            ),
            (
                "NaN f_ff",
                |p| p.feedforward = Feedforward::LowPass { f_ff_hz: f64::NAN },
                Param::FFf,
            ),
            ("zero f_pqreg", |p| p.f_pqreg_hz = 0.0, Param::FPqreg),
            (
                "f_pqreg too close to f_ireg",
                |p| p.f_pqreg_hz = 50.0,
                Param::FPqreg,
            ),
            (
                "P/Q filter too slow",
                |p| p.f_pq_filter_hz = 20.0,
                Param::FPqFilter,
            ),
            (
                "zero current limit",
                |p| p.i_ref_limit_pu = 0.0,
                Param::IRefLimit,
            ),
            (
                "trip below the current limit",
                |p| p.i_trip_pu = 1.0,
                Param::ITrip,
            ),
            ("E_0 outside its clamp", |p| p.e0_pu = 2.0, Param::E0),
            ("E_min negative", |p| p.e_min_pu = -0.5, Param::EMin),
            ("E_max below E_min", |p| p.e_max_pu = 0.4, Param::EMax),
            (
                "zero frequency clamp",
                |p| p.f_dev_max_hz = 0.0,
                Param::FDevMax,
            ),
            (
                "voltage plausibility below nominal",
                |p| p.v_meas_max_pu = 0.9,
                Param::VMeasMax,
            ),
            (
                "zero dc-link minimum",
                |p| p.v_dc_min_pu = 0.0,
                Param::VDcMin,
            ),
            (
                "dc-link maximum below minimum",
                |p| p.v_dc_max_pu = 0.1,
                Param::VDcMax,
            ),
            ("zero ramp rate", |p| p.ramp_pu_per_s = 0.0, Param::RampRate),
            (
                "infinite ramp rate",
                |p| p.ramp_pu_per_s = f64::INFINITY,
                Param::RampRate,
            ),
            ("PLL above f_s/20", |p| p.f_pll_hz = 250.0, Param::FPll),
            ("negative PLL bandwidth", |p| p.f_pll_hz = -1.0, Param::FPll),
            (
                "negative restart delay",
                |p| p.t_restart_s = -0.1,
                Param::TRestart,
            ),
            (
                "NaN restart delay",
                |p| p.t_restart_s = f64::NAN,
                Param::TRestart,
            ),
            (
                "absurd restart count",
                |p| p.restart_max = 1000,
                Param::RestartMax,
            ),
            (
                "zero restart window",
                |p| p.restart_window_s = 0.0,
                Param::RestartWindow,
            ),
            (
                "negative grid reactance estimate",
                |p| p.x_g_est_pu = -0.1,
                Param::XGEst,
            ),
            (
                "grid reactance estimate above 2 pu",
                |p| p.x_g_est_pu = 2.5,
                Param::XGEst,
            ),
        ];
        for (what, mutate, param) in cases {
            let mut p = TABLE_I;
            mutate(&mut p);
            match p.design() {
                Err(e) => {
                    assert_eq!(e.param, *param, "{what}: {e}");
                    let msg = std::format!("{e}");
                    assert!(msg.contains(param.name()), "{what}: message {msg:?}");
                }
                Ok(_) => panic!("{what}: accepted"),
            }
        }
    }

    /// Ordinary converters from 1 kW to 1 GW, each with the paper's per-unit
    /// control design and its own base and sampling rate.
    #[test]
    fn ordinary_converters_from_1_kw_to_1_gw_are_plausible() {
        let converters = [
            // (S [VA], V_ll [V], f_base [Hz], f_s [Hz], L_f [pu])
            (1e3, 230.0, 50.0, 20e3, 0.05),
            (1e3, 690.0, 60.0, 10e3, 0.1),
            (2e6, 690.0, 50.0, 8e3, 0.1),
            (10e6, 3.3e3, 60.0, 5e3, 0.15),
            (100e6, 33e3, 50.0, 4e3, 0.2),
            (1e9, 400e3, 50.0, 2e3, 0.3),
            (1e9, 525e3, 60.0, 10e3, 0.25),
        ];
        for (s, v, f, f_s, l_f) in converters {
            let p = Params {
                s_base_va: s,
                v_base_ll_rms_v: v,
                f_base_hz: f,
                f_s_hz: f_s,
                l_f_pu: l_f,
                f_ireg_hz: f_s / 20.0,
                f_pqreg_hz: 1.0,
                ..TABLE_I
            };
            assert!(p.design().is_ok(), "{s} VA, {v} V: {:?}", p.design());
            assert!(Params::<f32>::from_f64(&p).design().is_ok());
        }
    }

    #[test]
    fn absurd_magnitudes_are_refused_with_the_bound() {
        let cases: &[Case] = &[
            ("S_base 1e300", |p| p.s_base_va = 1e300, Param::SBase),
            ("V_base 1e300", |p| p.v_base_ll_rms_v = 1e300, Param::VBase),
            ("f_s 1e300", |p| p.f_s_hz = 1e300, Param::FS),
            ("L_f 1e4 pu", |p| p.l_f_pu = 1e4, Param::LF),
            ("R_v 1e-9 pu", |p| p.r_v_pu = 1e-9, Param::RV),
            ("1 GVA at 10 V", |p| p.v_base_ll_rms_v = 10.0, Param::SBase),
        ];
        for (what, mutate, param) in cases {
            let mut p = TABLE_I;
            mutate(&mut p);
            let e = p.design().unwrap_err();
            assert_eq!(e.param, *param, "{what}: {e}");
            assert!(matches!(e.reason, Reason::OutOfRange { .. }), "{what}: {e}");
            // f32 sees the same bounds (1e300 is inf there: not finite).
            let e32 = Params::<f32>::from_f64(&p).design().unwrap_err();
            assert_eq!(e32.param, *param, "{what} (f32): {e32}");
        }
    }

    #[test]
    fn the_schemas_names_cover_every_field_once() {
        let names = Params::<f64>::FIELD_NAMES;
        for (i, a) in names.iter().enumerate() {
            assert!(!names[..i].contains(a), "{a} twice");
        }
        for p in Param::ALL {
            let fields = names.contains(&p.name());
            let reference = matches!(p, Param::PRef | Param::QRef);
            assert!(fields != reference, "{p:?} = {}", p.name());
            let (lo, hi) = p.plausible_range();
            assert!(lo <= hi, "{p:?}");
        }
        // Every field has a `Param` but the two that cannot be out of range.
        let without: std::vec::Vec<_> = names
            .iter()
            .filter(|n| Param::ALL.iter().all(|p| p.name() != **n))
            .collect();
        assert_eq!(without, [&"va", &"delay_compensation"]);
    }

    #[test]
    fn error_message_names_the_field_and_the_reason() {
        let mut p = TABLE_I;
        p.feedforward = Feedforward::LowPass { f_ff_hz: 2500.0 };
        let msg = std::format!("{}", p.design().unwrap_err());
        assert_eq!(
            msg,
            "parameter `f_ff_hz` = 2500: must be below the Nyquist frequency f_s/2 = 2000 Hz"
        );
    }
}
