//! Host-side simulator and analysis toolkit for the `gfm-firmware` controller.

pub mod admittance;
pub mod analysis;
pub mod columnar;
pub mod engine;
pub mod envelope;
pub mod error;
pub mod faults;
pub mod figures;
pub mod output;
pub mod plant;
pub mod render;
pub mod resources;
pub mod scenario;
pub mod sweep;
