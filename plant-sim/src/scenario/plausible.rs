//! Plausibility of the grid a scenario connects the converter to, in per
//! unit of the converter's own base: a value beyond these is a unit
//! mistake or a typo, not a grid (docs/scenarios.md, "Plausible grids").

use gfm_firmware::Design;
use std::fmt;

/// Largest grid inductance \[pu of `L_base`\]: SCR 0.01.
pub const L_G_MAX_PU: f64 = 100.0;
/// Largest grid resistance \[pu of `Z_base`\].
pub const R_G_MAX_PU: f64 = 100.0;
/// Largest PCC capacitance \[pu of `1/(omega_base Z_base)`\].
pub const C_G_MAX_PU: f64 = 10.0;
/// Largest grid voltage \[pu of the converter's `V_base`\]: a kV-for-V
/// mistake. A grid more than 10 % off the converter's base but within this
/// runs, with a `grid_converter_mismatch` warning.
pub const V_G_MAX_PU: f64 = 1000.0;
/// Grid frequency range \[multiples of `f_base`\] (and below `f_s/8`).
pub const F_G_RANGE: (f64, f64) = (0.1, 10.0);

/// A grid quantity beyond what the converter's base makes plausible.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Implausible {
    /// Above its largest plausible value.
    AboveMax {
        /// The SI field (`l_g_h`, `r_g_ohm`, `c_g_f`, `v_ll_rms_v`).
        name: &'static str,
        /// Its value \[SI unit\].
        value: f64,
        /// The unit (`H`, `ohm`, `F`, `V`).
        unit: &'static str,
        /// Its value in per unit of the converter's base.
        pu: f64,
        /// The bound \[pu\].
        max_pu: f64,
        /// The bound \[SI unit\].
        max: f64,
    },
    /// A grid frequency outside `[lo_hz, hi_hz]`.
    Frequency {
        /// The value \[Hz\].
        f_hz: f64,
        /// Lowest accepted \[Hz\]: `f_base/10`.
        lo_hz: f64,
        /// Highest accepted \[Hz\]: `10 f_base`, and below `f_s/8`.
        hi_hz: f64,
    },
}

impl Implausible {
    /// The SI field refused (`l_g_h`, `r_g_ohm`, `c_g_f`, `v_ll_rms_v`,
    /// `f_hz`).
    pub fn field(&self) -> &'static str {
        match *self {
            Self::AboveMax { name, .. } => name,
            Self::Frequency { .. } => "f_hz",
        }
    }
}

impl fmt::Display for Implausible {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::AboveMax {
                value,
                unit,
                pu,
                max_pu,
                max,
                ..
            } => write!(
                f,
                "{value:e} {unit} is {pu:.3e} pu of the converter's base: must be at most \
                 {max_pu} pu = {max:.4e} {unit}"
            ),
            Self::Frequency { f_hz, lo_hz, hi_hz } => write!(
                f,
                "{f_hz} Hz: must lie in [{lo_hz}, {hi_hz}] Hz (f_base/10 to 10 f_base, and below f_s/8)"
            ),
        }
    }
}

impl std::error::Error for Implausible {}

/// Checks a grid state against the converter's base; on refusal, the SI
/// field ([`Implausible::field`]) and the bound.
pub(crate) fn grid_magnitudes(
    l_g_h: f64,
    r_g_ohm: f64,
    c_g_f: f64,
    v_ll_rms_v: f64,
    f_hz: f64,
    d: &Design<f64>,
) -> Result<(), Implausible> {
    let z = d.bases.z_ohm;
    let w = d.bases.omega_rad_s;
    let v_base_ll = d.bases.v_peak_v / crate::plant::PEAK_PER_LL_RMS;
    let at_most =
        |name: &'static str, value: f64, unit: &'static str, pu: f64, max_pu: f64, base: f64| {
            if pu <= max_pu {
                Ok(())
            } else {
                Err(Implausible::AboveMax {
                    name,
                    value,
                    unit,
                    pu,
                    max_pu,
                    max: max_pu * base,
                })
            }
        };
    at_most("l_g_h", l_g_h, "H", l_g_h * w / z, L_G_MAX_PU, z / w)?;
    at_most("r_g_ohm", r_g_ohm, "ohm", r_g_ohm / z, R_G_MAX_PU, z)?;
    at_most(
        "c_g_f",
        c_g_f,
        "F",
        c_g_f * w * z,
        C_G_MAX_PU,
        1.0 / (w * z),
    )?;
    at_most(
        "v_ll_rms_v",
        v_ll_rms_v,
        "V",
        v_ll_rms_v / v_base_ll,
        V_G_MAX_PU,
        v_base_ll,
    )?;
    let f_base = w / (2.0 * std::f64::consts::PI);
    let lo = F_G_RANGE.0 * f_base;
    let hi = (F_G_RANGE.1 * f_base).min(0.125 / d.ts_s);
    if !(f_hz >= lo && f_hz <= hi) {
        return Err(Implausible::Frequency {
            f_hz,
            lo_hz: lo,
            hi_hz: hi,
        });
    }
    Ok(())
}
