//! Timed events: what a scenario's `[[events]]` entries resolve to, and
//! their validation against the converter and the grid in force.

use super::spec::{EventSpec, ImpedanceSpec};
use super::{check_references, plausible, resolve_impedance, ScenarioError};
use crate::plant::{FilterParams, GridParams, Network, Topology};
use gfm_firmware::{Design, Feedforward, Measurements, Params};
use std::fmt;
use std::path::Path;

/// One thing that happens at an event.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Action {
    /// New voltage feedforward (`set_feedforward`; the IMC VA is retuned
    /// online, bumpless).
    Feedforward(Feedforward<f64>),
    /// New power references \[pu\]; `None` keeps the present one.
    PowerReferences {
        /// `P_r` \[pu\].
        p_r_pu: Option<f64>,
        /// `Q_r` \[pu\].
        q_r_pu: Option<f64>,
    },
    /// Grid source amplitude, line-line rms \[V\].
    GridVoltage {
        /// New amplitude \[V rms line-line\].
        v_ll_rms_v: f64,
    },
    /// Grid source phase voltages one by one (an asymmetrical fault):
    /// `v_x = v_peak_v[x] cos(theta + angle_rad[x])`, `x = a, b, c`.
    GridPhases {
        /// Peak phase voltages \[V\].
        v_peak_v: [f64; 3],
        /// Phase angles \[rad\] (balanced: `0, -2 pi/3, 2 pi/3`).
        angle_rad: [f64; 3],
    },
    /// Grid source phase jump \[rad\] (positive: the source leaps ahead).
    PhaseJump {
        /// Jump \[rad\].
        delta_rad: f64,
    },
    /// Grid source frequency step \[Hz\] (phase continuous).
    GridFrequency {
        /// New frequency \[Hz\].
        f_hz: f64,
    },
    /// Linear frequency ramp (RoCoF) from the present frequency.
    FrequencyRamp {
        /// Rate of change \[Hz/s\].
        rocof_hz_s: f64,
        /// Duration \[s\].
        duration_s: f64,
    },
    /// New grid impedance, SI (resolved from SCR or per unit at load).
    GridImpedance {
        /// `L_g` \[H\].
        l_g_h: f64,
        /// `R_g` \[Ohm\].
        r_g_ohm: f64,
        /// `C_g` \[F\], 0 = none.
        c_g_f: f64,
    },
    /// Dc-link voltage step \[V\]: the ideal source the converter switches
    /// from, and what the controller measures (a dip, a surge, or leaving
    /// the controller's window, which it trips on).
    DcLinkVoltage {
        /// New dc-link voltage \[V\].
        v_dc_v: f64,
    },
    /// The controller's next sample of `channel` reads NaN: a sensor or ADC
    /// glitch of one period (the plant and the trace keep the true value).
    SensorNan {
        /// The corrupted channel.
        channel: Channel,
    },
    /// `Controller::reset`, then the power references in force again,
    /// `set_angle` to the angle of the PCC voltage at this sample (what a
    /// PLL would hand over) and `enable`: an operator's restart after a
    /// latched fault.
    ResetEnable,
}

/// One sampled channel of the controller's `Measurements`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channel {
    /// Converter current, phase a.
    CurrentA,
    /// Converter current, phase b.
    CurrentB,
    /// Converter current, phase c.
    CurrentC,
    /// PCC voltage, phase a.
    VoltageA,
    /// PCC voltage, phase b.
    VoltageB,
    /// PCC voltage, phase c.
    VoltageC,
    /// Dc-link voltage.
    DcLink,
}

impl Channel {
    /// Every channel, in the order of [`Channel::name`]'s names.
    pub const ALL: [Channel; 7] = [
        Channel::CurrentA,
        Channel::CurrentB,
        Channel::CurrentC,
        Channel::VoltageA,
        Channel::VoltageB,
        Channel::VoltageC,
        Channel::DcLink,
    ];

    /// The name in scenario files: `i_a`, `i_b`, `i_c`, `v_a`, `v_b`,
    /// `v_c`, `v_dc`.
    pub fn name(self) -> &'static str {
        match self {
            Channel::CurrentA => "i_a",
            Channel::CurrentB => "i_b",
            Channel::CurrentC => "i_c",
            Channel::VoltageA => "v_a",
            Channel::VoltageB => "v_b",
            Channel::VoltageC => "v_c",
            Channel::DcLink => "v_dc",
        }
    }

    /// The channel of a name (see [`Channel::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }

    /// This channel's value in `m`.
    pub fn of<T>(self, m: &mut Measurements<T>) -> &mut T {
        match self {
            Channel::CurrentA => &mut m.i_abc_a[0],
            Channel::CurrentB => &mut m.i_abc_a[1],
            Channel::CurrentC => &mut m.i_abc_a[2],
            Channel::VoltageA => &mut m.v_abc_v[0],
            Channel::VoltageB => &mut m.v_abc_v[1],
            Channel::VoltageC => &mut m.v_abc_v[2],
            Channel::DcLink => &mut m.v_dc_v,
        }
    }
}

impl fmt::Display for Action {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Action::Feedforward(ff) => match ff {
                Feedforward::Off => write!(f, "f_ff = 0 (off)"),
                Feedforward::LowPass { f_ff_hz } => write!(f, "f_ff = {f_ff_hz} Hz"),
                Feedforward::Unfiltered => write!(f, "f_ff = inf"),
            },
            Action::PowerReferences { p_r_pu, q_r_pu } => {
                let mut parts = Vec::new();
                if let Some(p) = p_r_pu {
                    parts.push(format!("P_r = {p} pu"));
                }
                if let Some(q) = q_r_pu {
                    parts.push(format!("Q_r = {q} pu"));
                }
                write!(f, "{}", parts.join(", "))
            }
            Action::GridVoltage { v_ll_rms_v } => write!(f, "V_grid = {v_ll_rms_v} V"),
            Action::GridPhases {
                v_peak_v,
                angle_rad,
            } => {
                write!(
                    f,
                    "V_grid,abc = [{}, {}, {}] V peak at [{}, {}, {}] deg",
                    v_peak_v[0],
                    v_peak_v[1],
                    v_peak_v[2],
                    angle_rad[0].to_degrees(),
                    angle_rad[1].to_degrees(),
                    angle_rad[2].to_degrees()
                )
            }
            Action::PhaseJump { delta_rad } => {
                write!(f, "phase jump {:.3} deg", delta_rad.to_degrees())
            }
            Action::GridFrequency { f_hz } => write!(f, "f_grid = {f_hz} Hz"),
            Action::FrequencyRamp {
                rocof_hz_s,
                duration_s,
            } => {
                write!(f, "RoCoF {rocof_hz_s} Hz/s for {duration_s} s")
            }
            Action::GridImpedance {
                l_g_h,
                r_g_ohm,
                c_g_f,
            } => {
                write!(
                    f,
                    "Z_g: L_g = {l_g_h} H, R_g = {r_g_ohm} ohm, C_g = {c_g_f} F"
                )
            }
            Action::DcLinkVoltage { v_dc_v } => write!(f, "V_dc = {v_dc_v} V"),
            Action::SensorNan { channel } => write!(f, "NaN sample of {}", channel.name()),
            Action::ResetEnable => write!(f, "reset + enable"),
        }
    }
}

/// A timed event: one or more actions at `t_s`, applied before the sample
/// at the first control instant `t_k >= t_s`.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    /// Time \[s\], `0 < t_s < duration`.
    pub t_s: f64,
    /// A short description (from the file, or made from the actions).
    pub label: String,
    /// What happens, in file order.
    pub actions: Vec<Action>,
}

pub(super) struct EventContext<'a> {
    pub(super) file: &'a Path,
    pub(super) index: usize,
    pub(super) converter: &'a Params<f64>,
    pub(super) design: &'a Design<f64>,
    pub(super) grid: &'a GridParams,
    pub(super) filter: FilterParams,
    pub(super) topology: Topology,
}

pub(super) fn resolve_event(
    ev: &EventSpec,
    cx: &EventContext<'_>,
    z_g: &mut (f64, f64, f64),
    f_grid: &mut f64,
) -> Result<Event, ScenarioError> {
    let field = |f: &str| format!("events[{}].{f}", cx.index);
    let err = |f: &str, r: String| ScenarioError::invalid(cx.file, field(f), r);
    if !ev.t_s.is_finite() {
        return Err(err("t_s", format!("{}: must be a finite time", ev.t_s)));
    }
    let mut actions = Vec::new();

    if let Some(f) = ev.f_ff_hz {
        let ff = f.feedforward().map_err(|r| err("f_ff_hz", r.to_string()))?;
        Params::check_feedforward(ff, cx.converter.f_s_hz)
            .map_err(|e| err("f_ff_hz", e.to_string()))?;
        actions.push(Action::Feedforward(ff));
    }
    if ev.p_r_pu.is_some() || ev.q_r_pu.is_some() {
        check_references(
            cx.file,
            &format!("events[{}]", cx.index),
            ev.p_r_pu,
            ev.q_r_pu,
        )?;
        actions.push(Action::PowerReferences {
            p_r_pu: ev.p_r_pu,
            q_r_pu: ev.q_r_pu,
        });
    }
    let v = match (ev.v_grid_pu, ev.v_grid_ll_rms_v) {
        (Some(_), Some(_)) => {
            return Err(err(
                "v_grid_ll_rms_v",
                "give `v_grid_pu` or `v_grid_ll_rms_v`, not both".into(),
            ))
        }
        (Some(pu), None) => Some(("v_grid_pu", pu * cx.grid.v_ll_rms_v)),
        (None, Some(v)) => Some(("v_grid_ll_rms_v", v)),
        (None, None) => None,
    };
    if let Some((name, v_ll_rms_v)) = v {
        if !(v_ll_rms_v.is_finite() && v_ll_rms_v >= 0.0) {
            return Err(err(
                name,
                format!("gives {v_ll_rms_v} V: must be finite and not negative"),
            ));
        }
        actions.push(Action::GridVoltage { v_ll_rms_v });
    }
    match (ev.v_grid_abc_pu, ev.v_grid_abc_deg) {
        (None, None) => {}
        (None, Some(_)) => {
            return Err(err(
                "v_grid_abc_deg",
                "needs `v_grid_abc_pu`: the angles come with the amplitudes".into(),
            ))
        }
        (Some(_), _) if v.is_some() => {
            return Err(err(
                "v_grid_abc_pu",
                "give `v_grid_abc_pu` or `v_grid_pu`/`v_grid_ll_rms_v`, not both".into(),
            ))
        }
        (Some(pu), deg) => {
            for (x, a) in pu.iter().enumerate() {
                if !(a.is_finite() && *a >= 0.0) {
                    return Err(err(
                        &format!("v_grid_abc_pu[{x}]"),
                        format!("{a} pu: must be finite and not negative"),
                    ));
                }
            }
            let deg = deg.unwrap_or([0.0, -120.0, 120.0]);
            for (x, a) in deg.iter().enumerate() {
                if !a.is_finite() {
                    return Err(err(
                        &format!("v_grid_abc_deg[{x}]"),
                        format!("{a} deg: must be finite"),
                    ));
                }
            }
            let v_peak_nominal = crate::plant::PEAK_PER_LL_RMS * cx.grid.v_ll_rms_v;
            actions.push(Action::GridPhases {
                v_peak_v: pu.map(|a| a * v_peak_nominal),
                angle_rad: deg.map(f64::to_radians),
            });
        }
    }
    if let Some(deg) = ev.phase_jump_deg {
        if !deg.is_finite() {
            return Err(err("phase_jump_deg", format!("{deg}: must be finite")));
        }
        actions.push(Action::PhaseJump {
            delta_rad: deg.to_radians(),
        });
    }
    if let Some(f_hz) = ev.f_grid_hz {
        if !(f_hz.is_finite() && f_hz > 0.0) {
            return Err(err(
                "f_grid_hz",
                format!("{f_hz} Hz: must be positive and finite"),
            ));
        }
        *f_grid = f_hz;
        actions.push(Action::GridFrequency { f_hz });
    }
    match (ev.rocof_hz_s, ev.ramp_duration_s) {
        (None, None) => {}
        (Some(rocof_hz_s), Some(duration_s)) => {
            if !rocof_hz_s.is_finite() {
                return Err(err("rocof_hz_s", format!("{rocof_hz_s}: must be finite")));
            }
            if !(duration_s.is_finite() && duration_s >= 0.0) {
                return Err(err(
                    "ramp_duration_s",
                    format!("{duration_s} s: must be finite and >= 0"),
                ));
            }
            let f_end = *f_grid + rocof_hz_s * duration_s;
            if f_end <= 0.0 {
                return Err(err(
                    "rocof_hz_s",
                    format!("the ramp would end at {f_end} Hz"),
                ));
            }
            *f_grid = f_end;
            actions.push(Action::FrequencyRamp {
                rocof_hz_s,
                duration_s,
            });
        }
        (Some(_), None) => {
            return Err(err(
                "ramp_duration_s",
                "missing: a ramp needs `rocof_hz_s` and `ramp_duration_s`".into(),
            ))
        }
        (None, Some(_)) => {
            return Err(err(
                "rocof_hz_s",
                "missing: a ramp needs `rocof_hz_s` and `ramp_duration_s`".into(),
            ))
        }
    }
    let zs = ev.impedance();
    if zs != ImpedanceSpec::default() {
        let (l, r, c) = resolve_impedance(&zs, Some(*z_g), cx.design, &err)?;
        let grid = GridParams {
            l_g_h: l,
            r_g_ohm: r,
            c_g_f: c,
            ..*cx.grid
        };
        if let Err(e) = Network::new(cx.filter, cx.topology, &grid) {
            let name = [
                ("l_g_h", "scr"),
                ("r_g_ohm", "r_over_x"),
                ("c_g_f", "c_g_pu"),
            ]
            .into_iter()
            .find(|(si, _)| e.field() == Some(*si))
            .map_or("l_g_h", |(si, alt)| {
                let given = match si {
                    "l_g_h" => zs.l_g_h.is_some() || zs.scr.is_none(),
                    "r_g_ohm" => zs.r_g_ohm.is_some() || zs.r_over_x.is_none(),
                    _ => zs.c_g_f.is_some() || zs.c_g_pu.is_none(),
                };
                if given {
                    si
                } else {
                    alt
                }
            });
            return Err(err(name, e.to_string()));
        }
        *z_g = (l, r, c);
        actions.push(Action::GridImpedance {
            l_g_h: l,
            r_g_ohm: r,
            c_g_f: c,
        });
    }
    let v_dc = match (ev.v_dc_pu, ev.v_dc_v) {
        (Some(_), Some(_)) => {
            return Err(err("v_dc_v", "give `v_dc_pu` or `v_dc_v`, not both".into()))
        }
        (Some(pu), None) => Some(("v_dc_pu", pu * cx.design.bases.v_peak_v)),
        (None, Some(v)) => Some(("v_dc_v", v)),
        (None, None) => None,
    };
    if let Some((name, v_dc_v)) = v_dc {
        if !(v_dc_v.is_finite() && v_dc_v > 0.0) {
            return Err(err(
                name,
                format!("gives {v_dc_v} V: must be positive and finite"),
            ));
        }
        actions.push(Action::DcLinkVoltage { v_dc_v });
    }
    if let Some(name) = &ev.sensor_nan {
        let channel = Channel::from_name(name).ok_or_else(|| {
            let names: Vec<&str> = Channel::ALL.iter().map(|c| c.name()).collect();
            err(
                "sensor_nan",
                format!("`{name}` is no channel: one of {}", names.join(", ")),
            )
        })?;
        actions.push(Action::SensorNan { channel });
    }
    if ev.reset_enable {
        actions.push(Action::ResetEnable);
    }
    let v_now = v.map_or(cx.grid.v_ll_rms_v, |(_, v)| v);
    plausible::grid_magnitudes(z_g.0, z_g.1, z_g.2, v_now, *f_grid, cx.design).map_err(|e| {
        let field = match e.field() {
            "l_g_h" if zs.l_g_h.is_none() && zs.scr.is_some() => "scr",
            "r_g_ohm" if zs.r_g_ohm.is_none() && zs.r_over_x.is_some() => "r_over_x",
            "c_g_f" if zs.c_g_f.is_none() && zs.c_g_pu.is_some() => "c_g_pu",
            "v_ll_rms_v" => v.map_or("v_grid_pu", |(name, _)| name),
            "f_hz" if ev.f_grid_hz.is_none() => "rocof_hz_s",
            "f_hz" => "f_grid_hz",
            other => other,
        };
        err(field, e.to_string())
    })?;
    if actions.is_empty() {
        return Err(err(
            "t_s",
            "the event does nothing: give at least one of f_ff_hz, p_r_pu, q_r_pu, v_grid_pu, \
             v_grid_ll_rms_v, v_grid_abc_pu, phase_jump_deg, f_grid_hz, rocof_hz_s + ramp_duration_s, \
             l_g_h/scr, r_g_ohm/r_over_x, c_g_f/c_g_pu, v_dc_pu/v_dc_v, sensor_nan, \
             reset_enable = true"
                .into(),
        ));
    }
    let label = ev.label.clone().unwrap_or_else(|| {
        actions
            .iter()
            .map(ToString::to_string)
            .collect::<Vec<_>>()
            .join("; ")
    });
    Ok(Event {
        t_s: ev.t_s,
        label,
        actions,
    })
}
