//! The controller's state as a flat list of named real numbers, for host
//! tools that linearise the closed loop numerically (plant-sim's
//! `admittance::linearised`). Behind the `state-vector` feature: nothing
//! that runs on the MCU needs it.
//!
//! Each state type implements [`StateVector`] beside its definition, by
//! destructuring itself without `..`: a field added to a state is a compile
//! error there until it is visited (or, for a discrete flag, passed to
//! [`Visitor::flag`]). A tool that reads or writes the state through a
//! [`Visitor`] therefore sees every stored number, in one fixed order, with
//! its physical [`Quantity`].
//!
//! ```
//! use gfm_firmware::state_vector::{Quantity, StateVector, Visitor};
//! use gfm_firmware::ControllerState;
//!
//! struct Count(usize);
//! impl Visitor<f32> for Count {
//!     fn enter(&mut self, _: &'static str) {}
//!     fn leave(&mut self) {}
//!     fn real(&mut self, _: &'static str, _: Quantity, _: &mut f32) {
//!         self.0 += 1;
//!     }
//!     fn complex(&mut self, _: &'static str, _: Quantity, _: &mut gfm_firmware::Complex<f32>) {
//!         self.0 += 2;
//!     }
//!     fn flag(&mut self, _: &'static str, _: &mut bool) {}
//! }
//! let mut n = Count(0);
//! ControllerState::<f32>::default().visit(&mut n);
//! assert_eq!(n.0, <ControllerState<f32> as StateVector<f32>>::LEN);
//! ```

use num_complex::Complex;

/// What a stored number is, so that a tool can scale, difference and
/// rotate it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quantity {
    /// An angle in the stationary frame \[rad\] (kept in `[-pi, pi)`): it
    /// advances with the grid, so a tool compares it modulo `2 pi`.
    Angle,
    /// An angular frequency \[rad/s\].
    AngularFrequency,
    /// A per-unit magnitude.
    PerUnit,
    /// Active and reactive power \[pu\] as `P + jQ`.
    PowerPu,
    /// A voltage \[V\] (a dq pair in the controller's frame).
    Voltage,
    /// A current \[A\] (a dq pair in the controller's frame).
    Current,
    /// A current times the IMC VA's real pole `a = k_i / k_p` \[A/s\].
    CurrentRate,
}

/// Receives the numbers of a state, in order.
pub trait Visitor<T> {
    /// The numbers that follow, up to the matching [`Visitor::leave`],
    /// belong to the sub-state `name`.
    fn enter(&mut self, name: &'static str);
    /// Ends the innermost [`Visitor::enter`].
    fn leave(&mut self);
    /// One real number.
    fn real(&mut self, name: &'static str, quantity: Quantity, x: &mut T);
    /// One complex number (two reals: `re`, then `im`).
    fn complex(&mut self, name: &'static str, quantity: Quantity, z: &mut Complex<T>);
    /// A discrete flag: not a continuous state, but named so that none is
    /// missed.
    fn flag(&mut self, name: &'static str, b: &mut bool);
}

/// A state whose every stored number a [`Visitor`] can read and write.
pub trait StateVector<T> {
    /// How many reals [`StateVector::visit`] passes (a complex counts two,
    /// a flag none).
    const LEN: usize;

    /// Passes every stored number to `v`, in a fixed order.
    fn visit<V: Visitor<T>>(&mut self, v: &mut V);
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::{ControllerState, CurrentControllerState, PowerLoopState, VaState};
    use std::string::String;
    use std::vec::Vec;

    /// Counts the reals and records the full names, checking that every
    /// `enter` is left.
    #[derive(Default)]
    pub struct Names {
        path: Vec<&'static str>,
        pub names: Vec<String>,
    }

    impl Names {
        fn push(&mut self, name: &str) {
            let mut s = self.path.join(".");
            if !s.is_empty() {
                s.push('.');
            }
            s.push_str(name);
            self.names.push(s);
        }
    }

    impl<T> Visitor<T> for Names {
        fn enter(&mut self, name: &'static str) {
            self.path.push(name);
        }
        fn leave(&mut self) {
            assert!(self.path.pop().is_some(), "leave without enter");
        }
        fn real(&mut self, name: &'static str, _: Quantity, _: &mut T) {
            self.push(name);
        }
        fn complex(&mut self, name: &'static str, _: Quantity, _: &mut Complex<T>) {
            self.push(&std::format!("{name}.re"));
            self.push(&std::format!("{name}.im"));
        }
        fn flag(&mut self, _: &'static str, _: &mut bool) {}
    }

    /// Writes `base + k` into slot `k` (or reads the slots back).
    struct Fill {
        next: f64,
        read: Vec<f64>,
        write: bool,
    }

    impl Visitor<f64> for Fill {
        fn enter(&mut self, _: &'static str) {}
        fn leave(&mut self) {}
        fn real(&mut self, _: &'static str, _: Quantity, x: &mut f64) {
            if self.write {
                *x = self.next;
                self.next += 1.0;
            }
            self.read.push(*x);
        }
        fn complex(&mut self, n: &'static str, q: Quantity, z: &mut Complex<f64>) {
            self.real(n, q, &mut z.re);
            self.real(n, q, &mut z.im);
        }
        fn flag(&mut self, _: &'static str, _: &mut bool) {}
    }

    fn names<S: StateVector<f64> + Default>() -> Vec<String> {
        let mut v = Names::default();
        S::default().visit(&mut v);
        assert!(v.path.is_empty(), "unbalanced enter/leave");
        v.names
    }

    #[test]
    fn every_state_visits_as_many_reals_as_its_len_with_distinct_names() {
        fn check<S: StateVector<f64> + Default>() {
            let n = names::<S>();
            assert_eq!(n.len(), S::LEN, "{n:?}");
            let mut sorted = n.clone();
            sorted.sort();
            sorted.dedup();
            assert_eq!(sorted.len(), n.len(), "repeated name in {n:?}");
        }
        check::<ControllerState<f64>>();
        check::<PowerLoopState<f64>>();
        check::<VaState<f64>>();
        check::<CurrentControllerState<f64>>();
    }

    #[test]
    fn a_written_state_reads_back_and_differs_from_the_default_in_every_slot() {
        let mut s = ControllerState::<f64>::default();
        let mut w = Fill {
            next: 1.0,
            read: Vec::new(),
            write: true,
        };
        s.visit(&mut w);
        let mut r = Fill {
            next: 0.0,
            read: Vec::new(),
            write: false,
        };
        s.clone().visit(&mut r);
        assert_eq!(r.read, w.read);
        // Each slot is a distinct number: no two slots alias one field.
        let want: Vec<f64> = (1..=ControllerState::<f64>::LEN)
            .map(|k| k as f64)
            .collect();
        assert_eq!(r.read, want);
    }

    #[test]
    fn is_finite_sees_a_nan_in_every_slot() {
        for k in 0..ControllerState::<f64>::LEN {
            struct Poison(usize, usize);
            impl Visitor<f64> for Poison {
                fn enter(&mut self, _: &'static str) {}
                fn leave(&mut self) {}
                fn real(&mut self, _: &'static str, _: Quantity, x: &mut f64) {
                    if self.0 == self.1 {
                        *x = f64::NAN;
                    }
                    self.1 += 1;
                }
                fn complex(&mut self, n: &'static str, q: Quantity, z: &mut Complex<f64>) {
                    self.real(n, q, &mut z.re);
                    self.real(n, q, &mut z.im);
                }
                fn flag(&mut self, _: &'static str, _: &mut bool) {}
            }
            let mut s = ControllerState::<f64>::default();
            s.visit(&mut Poison(k, 0));
            assert!(
                !s.is_finite(),
                "a NaN in slot {k} ({}) is not seen",
                names::<ControllerState<f64>>()[k]
            );
        }
    }
}
