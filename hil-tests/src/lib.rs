//! The stability regression suite (`docs/testing.md`): the paper's claims,
//! grid events and bad input as tables of rows, and the runners that
//! execute them. A new case is a new row.
//!
//! - [`error`]: [`SuiteError`], why a row or a helper could not run, and
//!   [`PilError`], why a PIL session could not.
//! - [`check`]: a measured number against its bound, a row's result, the
//!   printed report and the failure message that names the row and the miss.
//! - [`claims`]: rows of the paper's claims (time-domain scenarios, Nyquist,
//!   passivity, the IMC target) and their [`claims::Runner`].
//! - [`events`]: rows of grid events (ride-through, or a justified clean
//!   trip and restart) and [`events::run`].
//! - [`sim`]: one closed-loop run of a scenario (`Controller<f32>` against
//!   the averaged plant), as `plant-sim run` makes it.
//! - [`workspace`]: paths into `params/` and the fixtures, and the
//!   `plant-sim` binary.
//! - [`pil`]: processor-in-the-loop on QEMU.

pub mod check;
pub mod claims;
pub mod error;
pub mod events;
pub mod pil;
pub mod sim;
pub mod workspace;

pub use error::{PilError, SuiteError};
