//! # tether-firmware-sim
//!
//! The drive firmware of a simulated Tether axis, and the simulated hardware around it.
//!
//! - [`control`]: the paper's per-axis cascade (position PID + lag compensator → speed PID
//!   → current PI → PWM duty), `no_std`, allocation-free, `f32` as on a drive MCU.
//!
//! With the default `std` feature off, the firmware modules build for a microcontroller;
//! the simulator (plants behind the HAL's peripheral traits, the `tether-sim` process)
//! needs `std`.
#![cfg_attr(not(feature = "std"), no_std)]
#![cfg_attr(not(test), deny(clippy::unwrap_used))]

pub mod control;
pub mod drive;
pub mod eds;
#[cfg(feature = "std")]
pub mod sim;
