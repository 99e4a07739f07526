//! # tether-hal
//!
//! The trait layer of Tether, shaped like `embedded-hal` 1.0: every module has an
//! `Error` trait with `kind()`, a `#[non_exhaustive]` `ErrorKind`, an `ErrorType`
//! holding `type Error`, then small operation traits with provided methods.
//!
//! Two audiences, two halves:
//!
//! - **Host side** ([`axis`], [`cycle`]): what a controller is written against. One
//!   [`axis::MotorDrive`] + [`axis::Encoder`] per DC-motor axis, and one
//!   [`cycle::ControlCycle`] that moves the whole group through one bus cycle
//!   (write all commands, SYNC, read all feedback). Whether the axes are real CiA 402
//!   drives or simulated firmware is invisible here.
//! - **Firmware side** ([`peripheral`]): what a drive microcontroller has. The PWM bridge and
//!   enable pins come from `embedded-hal` ([`peripheral::SetDutyCycle`],
//!   [`peripheral::OutputPin`]); the encoder counter and the current sense, which
//!   `embedded-hal` lacks, are defined here.
//!
//! CAN frames are `embedded_can`'s [`can::Frame`] and id types; Tether has no frame type of
//! its own. Time is one monotonic type, [`time::Instant`], so the same protocol core runs
//! in `no_std` firmware, in lock-step simulation and on the host.
//!
//! All values are SI: metres, radians, seconds, amperes, volts, newtons and newton-metres.
#![no_std]
#![cfg_attr(not(test), deny(clippy::unwrap_used))]

pub mod axis;
pub mod can;
pub mod cycle;
pub mod peripheral;
pub mod time;

pub use time::Instant;
