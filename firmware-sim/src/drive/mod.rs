//! The drive firmware: a CiA 402 servo drive over the HAL's peripheral traits.
//!
//! - [`board`] — the hardware a drive has, built from HAL peripherals;
//! - [`objects`] — the object dictionary (source of truth for the EDS);
//! - [`params`] — what the drive is flashed with;
//! - [`faults`] — protection;
//! - [`firmware`] — [`DriveFirmware`], tying CANopen, CiA 402, cascade and protection.

pub mod board;
pub mod faults;
pub mod firmware;
pub mod objects;
pub mod params;

pub use board::{Board, HalBoard, SensorFault};
pub use faults::Fault;
pub use firmware::{DriveFirmware, FirmwareError};
pub use params::{DriveParams, MotorRating, Protection};

#[cfg(all(test, feature = "std"))]
mod tests;
