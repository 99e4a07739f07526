//! CiA 402 axis drivers over the CANopen master: the host side of a rig bus.
//!
//! - [`config`] — [`RigBusConfig`] and [`AxisConfig`], serde-loadable, units in the names;
//! - [`layout`] — the PDO layouts ([`PdoLayout::Packed`] for a 2 ms cycle on classic CAN,
//!   [`PdoLayout::PerNode`]) and their [`FrameBudget`];
//! - [`scale`] — CiA 402 units (counts, counts/s, ‰ of rated) ↔ load-side SI;
//! - [`axis`] — [`Cia402Axis`], a HAL `MotorDrive` + `Encoder`;
//! - [`core`] — [`RigCore`], the sans-I/O rig (master, axes, wiring);
//! - [`rig`] — [`Cia402Rig`], the core over a [`crate::CanBus`], a HAL `ControlCycle`;
//! - [`profile`] — [`DriveProfile`], a drive family from `profiles/*.toml`, checked before
//!   bring-up sends anything and against what each drive reports;
//! - [`bringup`] — [`bring_up`], from drives in any state to an Operational, disabled rig;
//! - [`stats`] — [`TimingStats`].
//!
//! ```no_run
//! # async fn demo(bus: tether_drivers::VirtualEndpoint, config: tether_drivers::cia402::RigBusConfig)
//! # -> Result<(), Box<dyn std::error::Error>> {
//! use std::sync::Arc;
//! use tether_drivers::cia402::bring_up;
//! use tether_drivers::MonotonicClock;
//! use tether_hal::axis::{Command, Encoder, MotorDrive};
//! use tether_hal::cycle::ControlCycle;
//!
//! let mut rig = bring_up(bus, config, Arc::new(MonotonicClock)).await?;
//! rig.enable_all().await?; // the drives hold where they were
//! let start: Vec<f64> = rig.axes().iter().map(|a| a.position()).collect::<Result<_, _>>()?;
//! for k in 0..1000 {
//!     let t = k as f64 * 0.002;
//!     for (axis, x0) in rig.axes().iter_mut().zip(&start) {
//!         let x = x0 + 0.001 * (std::f64::consts::TAU * 0.5 * t).sin();
//!         axis.set_command(Command::Position { position: x, velocity_ff: 0.0 })?;
//!     }
//!     let report = rig.cycle().await?; // RPDOs, SYNC, TPDOs
//!     if report.missing_feedback != 0 { /* some axis' sample is older */ }
//! }
//! # Ok(()) }
//! ```

pub mod axis;
pub mod bringup;
pub mod budget;
pub mod config;
pub mod core;
pub mod dbc;
pub mod error;
pub mod layout;
pub mod profile;
pub mod rig;
pub mod scale;
pub mod stats;

pub use axis::{fault_cause, Cia402Axis, Lost};
pub use bringup::{bring_up, SERVO_DEVICE_TYPE};
pub use config::{
    AxisConfig, BringUpOptions, CycleOptions, ExpectedIdentity, HeartbeatConfig, Pacing,
    RigBusConfig, SoftLimits, MAX_AXES,
};
pub use core::{CoreCounters, RigCore, SdoTicket};
pub use error::{AxisError, BringUpError, ConfigError, RigError, Step};
pub use layout::{FrameBudget, NodeLayout, PdoLayout, PdoSetup};
pub use profile::{DriveProfile, ProfileError, ProfileMismatch};
pub use rig::Cia402Rig;
pub use scale::Scaling;
pub use stats::{Summary, TimingStats};

#[cfg(test)]
mod tests;
