//! The parameter schema: every field of [`Params`](crate::Params), written
//! once, in [`params_schema!`](crate::params_schema).
//!
//! The firmware generates [`Params`](crate::Params), its
//! [`Param`](crate::Param) names and plausible ranges and
//! [`Params::from_f64`](crate::Params::from_f64) from it; `plant-sim`
//! generates its TOML layer (`ConverterSpec`, the layer overlay and the
//! resolution into a `Params`), `gfm-firmware-c` the conversions of its
//! `GfmParams` and the PIL protocol its parameter words. Adding a field is
//! one entry here (its doc comment, kind and bound) plus its validation in
//! [`Params::design`](crate::Params::design).

/// Calls the macro `$callback` with the parameter schema: one entry per
/// field of [`Params`](crate::Params), in declaration order.
///
/// An entry as written here reads
///
/// ```text
/// /// doc comment
/// field: kind = Param (min, max);    // a field with a `Param` and a plausible range
/// field: kind;                       // a field no `ParamError` names
/// field as toml_name: kind = ...;    // a field named otherwise in files and errors
/// ```
///
/// and `$callback` receives `($($args)*)` then, for every field,
///
/// ```text
/// { #[doc = "..."]* field toml_name kind [Param (min, max)] }   // or `[]`
/// ```
///
/// The kinds, with the type of the field in `Params<T>`:
///
/// | kind | type | |
/// |---|---|---|
/// | `real` | `T` | a number in the set's precision |
/// | `count` | `u32` | |
/// | `flag` | `bool` | |
/// | `feedforward` | `Feedforward<T>` | one number `f_ff_hz` in files: `0` off, `inf` unfiltered |
/// | `va` | `VaDesign` | |
///
/// ```
/// macro_rules! names {
///     (() $({ $(#[$doc:meta])* $field:ident $toml:ident $kind:ident $param:tt })*) => {
///         [$(stringify!($toml)),*]
///     };
/// }
/// let names = gfm_firmware::params_schema!(names);
/// assert_eq!(names, gfm_firmware::Params::<f32>::FIELD_NAMES);
/// assert!(names.contains(&"f_ff_hz"));
/// ```
#[macro_export]
macro_rules! params_schema {
    ($callback:ident $(($($args:tt)*))?) => {
        $crate::params_schema! { @entries $callback ($($($args)*)?) []
            /// Base power `S_base` \[VA\].
            s_base_va: real = SBase (100.0, 1e10);
            /// Base voltage, line-line rms \[V\].
            v_base_ll_rms_v: real = VBase (10.0, 1e6);
            /// Base (grid) frequency `f_base` \[Hz\]; also the `omega_g` of the VA and
            /// the decoupling.
            f_base_hz: real = FBase (10.0, 1000.0);
            /// Filter inductance `L_f` \[pu\].
            l_f_pu: real = LF (0.005, 1.0);
            /// Filter resistance `R_f` \[pu\] (positive: it sets `k_i = omega_ireg R_f`).
            r_f_pu: real = RF (1e-4, 0.5);
            /// Sampling (control) frequency `f_s` \[Hz\].
            f_s_hz: real = FS (500.0, 1e6);
            /// Virtual inductance `L_v` \[pu\].
            l_v_pu: real = LV (0.01, 2.0);
            /// Virtual resistance `R_v` \[pu\].
            r_v_pu: real = RV (1e-3, 2.0);
            /// Current-loop bandwidth `f_ireg` \[Hz\].
            f_ireg_hz: real = FIreg (10.0, 1e5);
            /// Voltage feedforward `G_ff` (eq. Gff).
            feedforward as f_ff_hz: feedforward = FFf (0.1, 5e5);
            /// Outer (PQ) loop bandwidth `f_pqreg` \[Hz\].
            f_pqreg_hz: real = FPqreg (0.01, 1e4);
            /// Cut-off of an optional low-pass on the measured P and Q \[Hz\]; `0` = none,
            /// otherwise at least `10 f_pqreg` and below Nyquist.
            f_pq_filter_hz: real = FPqFilter (0.0, 5e5);
            /// Virtual-admittance design.
            va: va;
            /// Limit of the current reference magnitude `|i_r|` \[pu\].
            i_ref_limit_pu: real = IRefLimit (0.1, 5.0);
            /// Overcurrent trip on any measured phase current [pu peak].
            i_trip_pu: real = ITrip (0.2, 10.0);
            /// Back-EMF set point `E_0` \[pu\].
            e0_pu: real = E0 (0.1, 3.0);
            /// Lower clamp of the back-EMF `E` \[pu\].
            e_min_pu: real = EMin (0.1, 1.5);
            /// Upper clamp of the back-EMF `E` \[pu\].
            e_max_pu: real = EMax (0.1, 3.0);
            /// Clamp of the frequency deviation `|omega - omega_0| / 2 pi` \[Hz\].
            f_dev_max_hz: real = FDevMax (0.01, 500.0);
            /// A measured phase voltage above this is absurd: fault [pu peak].
            v_meas_max_pu: real = VMeasMax (1.1, 10.0);
            /// Lowest usable dc-link voltage, in units of `V_base` (peak phase) \[pu\].
            v_dc_min_pu: real = VDcMin (0.1, 10.0);
            /// Highest plausible dc-link voltage [pu of `V_base`].
            v_dc_max_pu: real = VDcMax (0.1, 100.0);
            /// Rotate the output by `1.5 omega T_s` to compensate the control delay
            /// (off in the paper's model).
            delay_compensation: flag;
            /// Rate limit of the power references `P_r`, `Q_r` \[pu/s\] (each axis;
            /// also the ramp from zero after enable and restart).
            ramp_pu_per_s: real = RampRate (0.0, 1e4);
            /// Bandwidth `f_pll` of the synchronising SRF-PLL \[Hz\] (start-up and
            /// restart), at most `min(f_base, f_s/20)`.
            f_pll_hz: real = FPll (0.0, 1000.0);
            /// Delay from a restartable trip (overcurrent, voltage, dc link) to the
            /// re-synchronisation \[s\].
            t_restart_s: real = TRestart (0.0, 3600.0);
            /// Automatic restarts allowed within `restart_window_s`; then the
            /// fault latches (`0`: every trip latches).
            restart_max: count = RestartMax (0.0, 100.0);
            /// The window of `restart_max`, from the first restart of a series \[s\].
            restart_window_s: real = RestartWindow (0.0, 86_400.0);
            /// The grid reactance `X_g,est` \[pu\] the synchronisation assumes while
            /// current-limited or in a sag: it synchronises on `v - j X_g,est i`,
            /// the PCC voltage without the converter's own drop across the grid.
            x_g_est_pu: real = XGEst (0.0, 2.0);
        }
    };
    // Every entry brought to one form, then the callback.
    (@entries $callback:ident $args:tt [$($done:tt)*]) => {
        $callback! { $args $($done)* }
    };
    (@entries $callback:ident $args:tt [$($done:tt)*]
        $(#[$doc:meta])* $field:ident as $toml:ident : $kind:ident
        $(= $param:ident ($min:expr, $max:expr))?; $($rest:tt)*) => {
        $crate::params_schema! { @entries $callback $args
            [$($done)* { $(#[$doc])* $field $toml $kind [$($param ($min, $max))?] }]
            $($rest)*
        }
    };
    (@entries $callback:ident $args:tt [$($done:tt)*]
        $(#[$doc:meta])* $field:ident : $kind:ident
        $(= $param:ident ($min:expr, $max:expr))?; $($rest:tt)*) => {
        $crate::params_schema! { @entries $callback $args
            [$($done)* { $(#[$doc])* $field $field $kind [$($param ($min, $max))?] }]
            $($rest)*
        }
    };
}

/// `Params<T>`: each entry's type from its kind (see [`params_schema!`]),
/// one entry at a time.
macro_rules! params_struct {
    ([$($fields:tt)*]) => {
        /// A converter-and-control parameter set.
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub struct Params<T> {
            $($fields)*
        }
    };
    ([$($fields:tt)*] { $(#[$doc:meta])* $field:ident $toml:ident real $param:tt } $($rest:tt)*) => {
        params_struct! { [$($fields)* $(#[$doc])* pub $field: T,] $($rest)* }
    };
    ([$($fields:tt)*] { $(#[$doc:meta])* $field:ident $toml:ident count $param:tt } $($rest:tt)*) => {
        params_struct! { [$($fields)* $(#[$doc])* pub $field: u32,] $($rest)* }
    };
    ([$($fields:tt)*] { $(#[$doc:meta])* $field:ident $toml:ident flag $param:tt } $($rest:tt)*) => {
        params_struct! { [$($fields)* $(#[$doc])* pub $field: bool,] $($rest)* }
    };
    ([$($fields:tt)*] { $(#[$doc:meta])* $field:ident $toml:ident feedforward $param:tt } $($rest:tt)*) => {
        params_struct! { [$($fields)* $(#[$doc])* pub $field: Feedforward<T>,] $($rest)* }
    };
    ([$($fields:tt)*] { $(#[$doc:meta])* $field:ident $toml:ident va $param:tt } $($rest:tt)*) => {
        params_struct! { [$($fields)* $(#[$doc])* pub $field: VaDesign,] $($rest)* }
    };
}

/// A field of `Params<f64>` converted to `Params<T>`.
macro_rules! field_from_f64 {
    (real, $x:expr) => {
        T::lit($x)
    };
    (feedforward, $x:expr) => {
        $x.cast()
    };
    ($kind:ident, $x:expr) => {
        $x
    };
}

/// `Params`, `Param` and their generated functions, from the schema.
macro_rules! define_params {
    (() $({ $(#[$doc:meta])* $field:ident $toml:ident $kind:ident
        [$($param:ident ($min:expr, $max:expr))?] })*) => {
        params_struct! { [] $({ $(#[$doc])* $field $toml $kind [$($param ($min, $max))?] })* }

        impl<T: Real> Params<T> {
            /// Every field's name in the scenario files (and in
            /// [`Param::name`]), in declaration order.
            pub const FIELD_NAMES: &'static [&'static str] = &[$(stringify!($toml)),*];

            /// Converts a set given in `f64` (such as [`TABLE_I`]) to `T`.
            pub fn from_f64(p: &Params<f64>) -> Self {
                Params {
                    $($field: field_from_f64!($kind, p.$field),)*
                }
            }
        }

        /// Which field of [`Params`] an error is about (named as in the TOML files).
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        #[allow(missing_docs)]
        pub enum Param {
            $($($param,)?)*
            /// The active-power reference `P_r`.
            PRef,
            /// The reactive-power reference `Q_r`.
            QRef,
        }

        impl Param {
            /// Every `Param`: those of the fields in declaration order, then
            /// the references.
            pub const ALL: &'static [Param] = &[$($(Param::$param,)?)* Param::PRef, Param::QRef];

            /// The range `[min, max]` a real converter's value of this field lies
            /// in; [`Params::design`] refuses a value outside it with
            /// [`Reason::OutOfRange`] (zero and negative values with
            /// [`Reason::NotPositive`]). Fields bounded by others as well (`f_ireg
            /// <= f_s/9`, `E_0` in `[E_min, E_max]`, ...) are checked against those
            /// too. The reasons for each range are in `docs/parameters.md`.
            pub const fn plausible_range(self) -> (f64, f64) {
                match self {
                    $($(Param::$param => ($min, $max),)?)*
                    Param::PRef | Param::QRef => (-2.0, 2.0),
                }
            }

            /// The field's name in [`Params`] and in the scenario files.
            pub const fn name(self) -> &'static str {
                match self {
                    $($(Param::$param => stringify!($toml),)?)*
                    Param::PRef => "p_r_pu",
                    Param::QRef => "q_r_pu",
                }
            }
        }
    };
}
