//! [`ParamsBuilder`]: a [`Params`] from the ratings and the few values a
//! converter design starts from, without a TOML file.

use super::{ParamError, Params, DEFAULTS};
use crate::feedforward::Feedforward;
use crate::real::Real;
use crate::virtual_admittance::VaDesign;

/// The filter, as given: per unit, or SI (converted in [`ParamsBuilder::build`]
/// with the final bases, so the order of the builder calls does not matter).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Filter<T> {
    Pu { l_f_pu: T, r_f_pu: T },
    Si { l_f_h: T, r_f_ohm: T },
}

/// Builds a [`Params`] from the ratings and sampling rate, every other field
/// starting from a documented default.
///
/// The defaults are the paper's per-unit design of Table I: grid 50 Hz,
/// `L_f = 0.15` pu, `R_f = 0.015` pu, IMC VA with `L_v = 0.3` pu,
/// `R_v = 0.15` pu, `f_ireg = 200` Hz, `f_ff = 50` Hz low-pass, `f_pqreg =
/// 5` Hz, no P/Q filter, `|i_r| <= 1.2` pu, trip at 2 pu, `E` in `[0.5,
/// 1.5]` pu around `E_0 = 1`, `|f - f_0| <= 5` Hz, phase voltages above 3 pu
/// absurd, dc link in `[0.5, 10]` `V_base`, no delay compensation. Set what
/// your converter differs in; [`build`](Self::build) validates the whole set
/// as [`Params::design`] does and returns the first refused field.
///
/// Table II (5 kW) written out with the builder gives the built-in set
/// exactly:
///
/// ```
/// use gfm_firmware::{Controller, Feedforward, ParamsBuilder, TABLE_II_5KW};
/// let p = ParamsBuilder::<f64>::new(5000.0, 100.0, 50_000.0)
///     .filter_si(950e-6, 0.115)
///     .virtual_admittance_pu(0.3, 0.03)
///     .current_loop_hz(2500.0)
///     .feedforward(Feedforward::LowPass { f_ff_hz: 150.0 })
///     .power_loop_hz(1.0)
///     .build()
///     .unwrap();
/// assert_eq!(p, TABLE_II_5KW);
/// let controller = Controller::<f64>::new(&p).unwrap();
/// assert_eq!(controller.design().ts_s, 20e-6);
/// ```
///
/// A refused value names its field:
///
/// ```
/// use gfm_firmware::{Param, ParamsBuilder};
/// let e = ParamsBuilder::<f32>::new(10e3, 400.0, 20e3)
///     .current_loop_hz(3000.0) // above f_s / 9
///     .build()
///     .unwrap_err();
/// assert_eq!(e.param, Param::FIreg);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParamsBuilder<T> {
    params: Params<T>,
    filter: Filter<T>,
}

impl<T: Real> ParamsBuilder<T> {
    /// Starts from the defaults with the base power `S_base` \[VA\], the
    /// line-line rms base voltage \[V\] and the sampling frequency `f_s` \[Hz\].
    pub fn new(s_base_va: T, v_base_ll_rms_v: T, f_s_hz: T) -> Self {
        let mut params = Params::from_f64(&DEFAULTS);
        params.s_base_va = s_base_va;
        params.v_base_ll_rms_v = v_base_ll_rms_v;
        params.f_s_hz = f_s_hz;
        Self {
            params,
            filter: Filter::Pu {
                l_f_pu: params.l_f_pu,
                r_f_pu: params.r_f_pu,
            },
        }
    }

    /// Grid (base) frequency `f_base` \[Hz\] (default 50).
    pub fn grid_frequency_hz(mut self, f_base_hz: T) -> Self {
        self.params.f_base_hz = f_base_hz;
        self
    }

    /// Filter inductance and resistance in per unit.
    pub fn filter_pu(mut self, l_f_pu: T, r_f_pu: T) -> Self {
        self.filter = Filter::Pu { l_f_pu, r_f_pu };
        self
    }

    /// Filter inductance \[H\] and resistance \[Ohm\], converted to per unit
    /// with the bases at [`build`](Self::build).
    pub fn filter_si(mut self, l_f_h: T, r_f_ohm: T) -> Self {
        self.filter = Filter::Si { l_f_h, r_f_ohm };
        self
    }

    /// The VA design (default IMC).
    pub fn va_design(mut self, va: VaDesign) -> Self {
        self.params.va = va;
        self
    }

    /// Virtual inductance and resistance `L_v`, `R_v` \[pu\].
    pub fn virtual_admittance_pu(mut self, l_v_pu: T, r_v_pu: T) -> Self {
        self.params.l_v_pu = l_v_pu;
        self.params.r_v_pu = r_v_pu;
        self
    }

    /// Current-loop bandwidth `f_ireg` \[Hz\] (at most `f_s / 9`).
    pub fn current_loop_hz(mut self, f_ireg_hz: T) -> Self {
        self.params.f_ireg_hz = f_ireg_hz;
        self
    }

    /// Voltage feedforward `G_ff`.
    pub fn feedforward(mut self, feedforward: Feedforward<T>) -> Self {
        self.params.feedforward = feedforward;
        self
    }

    /// Outer (PQ) loop bandwidth `f_pqreg` \[Hz\] (at most `f_ireg / 10`).
    pub fn power_loop_hz(mut self, f_pqreg_hz: T) -> Self {
        self.params.f_pqreg_hz = f_pqreg_hz;
        self
    }

    /// Low-pass on the measured P and Q \[Hz\] (`0` = none).
    pub fn pq_filter_hz(mut self, f_pq_filter_hz: T) -> Self {
        self.params.f_pq_filter_hz = f_pq_filter_hz;
        self
    }

    /// The current-reference limit and the overcurrent trip \[pu peak\].
    pub fn current_limits_pu(mut self, i_ref_limit_pu: T, i_trip_pu: T) -> Self {
        self.params.i_ref_limit_pu = i_ref_limit_pu;
        self.params.i_trip_pu = i_trip_pu;
        self
    }

    /// Back-EMF set point and clamp `E_0`, `E_min`, `E_max` \[pu\].
    pub fn back_emf_pu(mut self, e0_pu: T, e_min_pu: T, e_max_pu: T) -> Self {
        self.params.e0_pu = e0_pu;
        self.params.e_min_pu = e_min_pu;
        self.params.e_max_pu = e_max_pu;
        self
    }

    /// Clamp of the frequency deviation \[Hz\].
    pub fn frequency_deviation_max_hz(mut self, f_dev_max_hz: T) -> Self {
        self.params.f_dev_max_hz = f_dev_max_hz;
        self
    }

    /// Measurement plausibility: phase voltage above `v_meas_max_pu` \[pu
    /// peak\], dc link outside `[v_dc_min_pu, v_dc_max_pu]` \[pu of `V_base`\].
    pub fn measurement_limits_pu(
        mut self,
        v_meas_max_pu: T,
        v_dc_min_pu: T,
        v_dc_max_pu: T,
    ) -> Self {
        self.params.v_meas_max_pu = v_meas_max_pu;
        self.params.v_dc_min_pu = v_dc_min_pu;
        self.params.v_dc_max_pu = v_dc_max_pu;
        self
    }

    /// Output-angle delay compensation `1.5 omega T_s` (default off).
    pub fn delay_compensation(mut self, on: bool) -> Self {
        self.params.delay_compensation = on;
        self
    }

    /// The parameter set, validated by [`Params::design`].
    pub fn build(self) -> Result<Params<T>, ParamError> {
        let mut p = self.params;
        match self.filter {
            Filter::Pu { l_f_pu, r_f_pu } => {
                p.l_f_pu = l_f_pu;
                p.r_f_pu = r_f_pu;
            }
            Filter::Si { l_f_h, r_f_ohm } => {
                // Z_base = V_ll^2 / S, L_base = Z_base / omega_base; a zero or
                // non-finite base gives a non-finite value that `design`
                // refuses on the base itself (checked first).
                let z_base = p.v_base_ll_rms_v * p.v_base_ll_rms_v / p.s_base_va;
                p.l_f_pu = l_f_h * T::lit(2.0) * T::PI() * p.f_base_hz / z_base;
                p.r_f_pu = r_f_ohm / z_base;
            }
        }
        p.design()?;
        Ok(p)
    }
}

impl<T: Real> Params<T> {
    /// A [`ParamsBuilder`] (see there for the defaults).
    pub fn builder(s_base_va: T, v_base_ll_rms_v: T, f_s_hz: T) -> ParamsBuilder<T> {
        ParamsBuilder::new(s_base_va, v_base_ll_rms_v, f_s_hz)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::{Param, TABLE_I, TABLE_II_1KW};

    #[test]
    fn builder_defaults_are_table_i_at_its_ratings() {
        let p = Params::builder(100e6, 400e3, 4000.0).build().unwrap();
        assert_eq!(p, TABLE_I);
    }

    #[test]
    fn si_filter_gives_the_table_ii_per_unit_values_in_any_call_order() {
        let a = ParamsBuilder::<f64>::new(1000.0, 100.0, 50_000.0)
            .filter_si(950e-6, 0.115)
            .virtual_admittance_pu(0.3, 0.03)
            .current_loop_hz(2500.0)
            .feedforward(Feedforward::LowPass { f_ff_hz: 150.0 })
            .power_loop_hz(1.0)
            .build()
            .unwrap();
        assert_eq!(a, TABLE_II_1KW);
        // The SI filter is converted with the grid frequency set after it.
        let b = ParamsBuilder::<f64>::new(1000.0, 100.0, 50_000.0)
            .filter_si(950e-6, 0.115)
            .grid_frequency_hz(60.0)
            .build()
            .unwrap();
        let d = b.design().unwrap();
        assert!((d.l_f_h - 950e-6).abs() < 1e-15 && (d.r_f_ohm - 0.115).abs() < 1e-15);
    }

    #[test]
    fn builder_refuses_a_bad_field_with_its_name() {
        let e = ParamsBuilder::<f64>::new(10e3, 400.0, 20e3)
            .filter_si(-2e-3, 0.05)
            .build()
            .unwrap_err();
        assert_eq!(e.param, Param::LF);
        let e = ParamsBuilder::<f64>::new(0.0, 400.0, 20e3)
            .build()
            .unwrap_err();
        assert_eq!(e.param, Param::SBase);
    }
}
