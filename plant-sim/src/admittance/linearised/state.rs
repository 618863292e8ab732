//! The controller's part of the linearisation's state: its names,
//! quantities and the reading and writing of a [`ControllerState`], all
//! through the firmware's [`StateVector`] visit.

use super::{wrap, ENGINE_NAMES, N_ENGINE, N_FULL};
use crate::plant::Topology;
use gfm_firmware::state_vector::{Quantity, StateVector, Visitor};
use gfm_firmware::{Complex, ControllerState, Real};
use std::sync::OnceLock;

/// Names and quantities of the states of the full map.
pub(super) struct Layout {
    pub(super) names: Vec<String>,
    /// The controller's quantity of each state (`None`: the engine's).
    pub(super) quantities: Vec<Option<Quantity>>,
    /// The power loop's angle, `theta - vartheta_k`.
    pub(super) theta: usize,
}

impl Layout {
    pub(super) fn get() -> &'static Layout {
        static LAYOUT: OnceLock<Layout> = OnceLock::new();
        LAYOUT.get_or_init(|| {
            let mut d = Describe::default();
            ControllerState::<f64>::default().visit(&mut d);
            // The network's slots by their generic (L filter) names.
            let mut names: Vec<String> = Topology::L
                .dq_state_names()
                .iter()
                .chain(&ENGINE_NAMES)
                .map(|&n| n.to_owned())
                .collect();
            names.extend(d.names);
            let mut quantities = vec![None; N_ENGINE];
            quantities.extend(d.quantities.into_iter().map(Some));
            assert_eq!(
                names.len(),
                N_FULL,
                "ControllerState's LEN and visit disagree"
            );
            let theta = names
                .iter()
                .position(|n| n == "power.theta_minus_frame")
                .expect("the power loop's angle is a controller state");
            Layout {
                names,
                quantities,
                theta,
            }
        })
    }

    /// An angle: differences and residuals are taken modulo `2 pi`.
    pub(super) fn is_angle(&self, i: usize) -> bool {
        self.quantities[i] == Some(Quantity::Angle)
    }
}

/// Names of the states of the full map, in order. Pairs are `d`, `q` in the
/// grid frame (alpha-beta quantities rotated by `-vartheta_k`) or the real
/// and imaginary parts of a controller signal in its own frame (`_p`, `_q`
/// for a power); an angle is its deviation from the frame (`_minus_frame`).
pub fn full_state_names() -> &'static [String] {
    &Layout::get().names
}

/// Records the controller's state names (`power.filter.u_p`) and quantities.
#[derive(Default)]
pub(super) struct Describe {
    pub(super) path: Vec<&'static str>,
    pub(super) names: Vec<String>,
    pub(super) quantities: Vec<Quantity>,
}

impl Describe {
    pub(super) fn push(&mut self, name: &str, suffix: &str, q: Quantity) {
        let mut s = String::new();
        for p in &self.path {
            s.push_str(p);
            s.push('.');
        }
        s.push_str(name);
        s.push_str(suffix);
        self.names.push(s);
        self.quantities.push(q);
    }
}

impl<T> Visitor<T> for Describe {
    fn enter(&mut self, name: &'static str) {
        self.path.push(name);
    }
    fn leave(&mut self) {
        self.path.pop();
    }
    fn real(&mut self, name: &'static str, q: Quantity, _: &mut T) {
        let suffix = if q == Quantity::Angle {
            "_minus_frame"
        } else {
            ""
        };
        self.push(name, suffix, q);
    }
    fn complex(&mut self, name: &'static str, q: Quantity, _: &mut Complex<T>) {
        let (re, im) = if q == Quantity::PowerPu {
            ("_p", "_q")
        } else {
            ("_d", "_q")
        };
        self.push(name, re, q);
        self.push(name, im, q);
    }
    fn flag(&mut self, _: &'static str, _: &mut bool) {}
}

/// Copies a controller state's numbers to or from `slots`; an angle as
/// its deviation from `frame_rad`. Flags keep their value.
pub(super) struct Slots<'a> {
    pub(super) slots: &'a mut [f64],
    pub(super) at: usize,
    pub(super) frame_rad: f64,
    /// `true`: `slots` into the state; `false`: the state into `slots`.
    pub(super) write: bool,
}

impl<T: Real> Visitor<T> for Slots<'_> {
    fn enter(&mut self, _: &'static str) {}
    fn leave(&mut self) {}
    fn real(&mut self, _: &'static str, q: Quantity, x: &mut T) {
        let angle = q == Quantity::Angle;
        let slot = &mut self.slots[self.at];
        if self.write {
            *x = T::lit(if angle {
                wrap(self.frame_rad + *slot)
            } else {
                *slot
            });
        } else {
            let v = x.to_f64_lossless();
            *slot = if angle { wrap(v - self.frame_rad) } else { v };
        }
        self.at += 1;
    }
    fn complex(&mut self, name: &'static str, _: Quantity, z: &mut Complex<T>) {
        // A pair is never an angle.
        self.real(name, Quantity::PerUnit, &mut z.re);
        self.real(name, Quantity::PerUnit, &mut z.im);
    }
    fn flag(&mut self, _: &'static str, _: &mut bool) {}
}

/// `state`'s numbers, an angle relative to `frame_rad`, into `out`.
pub(super) fn read_state<T: Real, S: StateVector<T> + Clone>(
    state: &S,
    frame_rad: f64,
    out: &mut [f64],
) {
    let mut r = Slots {
        slots: out,
        at: 0,
        frame_rad,
        write: false,
    };
    state.clone().visit(&mut r);
    debug_assert_eq!(r.at, S::LEN);
}

/// Writes `src` (as [`read_state`] gives it) into `state`.
pub(super) fn write_state<T: Real, S: StateVector<T>>(state: &mut S, frame_rad: f64, src: &[f64]) {
    let mut src = src.to_vec();
    let mut w = Slots {
        slots: &mut src,
        at: 0,
        frame_rad,
        write: true,
    };
    state.visit(&mut w);
    debug_assert_eq!(w.at, S::LEN);
}
