//! The hardware-free logic of a control application around
//! `gfm-firmware`, kept apart from the register code so that it runs and is
//! tested on the host (`cargo test -p gfm-board`):
//!
//! | module | what |
//! |---|---|
//! | [`adc`] | ADC counts to SI measurements, a rail reading as a fault |
//! | [`pwm`] | duties to the compare values of a centre-aligned timer |
//! | [`mailbox`] | commands from the main loop to the control ISR, status back |
//!
//! `firmware/stm32f407/` is the application on a real board (STM32F407)
//! that uses it; `docs/embedding.md` explains the timing and the wiring.
#![no_std]
#![deny(missing_docs)]

#[cfg(test)]
extern crate std;

pub mod adc;
pub mod mailbox;
pub mod pwm;

pub use adc::{AdcChannel, AdcSample, AdcScaling};
pub use mailbox::{apply, Command, Mailbox, Snapshot};
pub use pwm::{CentreAlignedPwm, PwmError};
