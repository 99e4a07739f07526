//! # tether-host
//!
//! The host side of Tether: the teleoperation controller (generic over the HAL traits; it
//! never knows whether a drive is real or simulated), and what a run reports.
#![cfg_attr(not(test), deny(clippy::unwrap_used))]

pub mod fixed_decimal;
pub mod report;
pub mod run;
pub mod telemetry;
pub mod teleop;
