//! Host side: one control cycle over a group of axes, paced by the bus.
//!
//! Like ros2_control's `write()`/`read()` around a SYNC: the controller stages commands on
//! every axis, then [`ControlCycle::cycle`] sends them all, lets the bus cycle happen (SYNC,
//! drives sample and reply) and returns once every axis' feedback for that cycle is in, or
//! the cycle's deadline passed.
//!
//! ## For controller authors: six axes through one cycle
//!
//! ```
//! use tether_hal::axis::{Command, Encoder, MotorDrive};
//! use tether_hal::cycle::ControlCycle;
//!
//! async fn follow<G: ControlCycle>(group: &mut G, targets_rad: &[f64; 6]) -> Result<(), G::Error>
//! where
//!     G::Error: From<<G::Axis as tether_hal::axis::ErrorType>::Error>,
//! {
//!     for (axis, &target) in group.axes().iter_mut().zip(targets_rad) {
//!         axis.set_command(Command::Position { position: target, velocity_ff: 0.0 })?;
//!     }
//!     let report = group.cycle().await?; // RPDOs out, SYNC, TPDOs in
//!     if report.missing_feedback != 0 {
//!         // some axis did not answer this cycle: its sample is from an earlier one
//!     }
//!     let _positions: Vec<f64> = group
//!         .axes()
//!         .iter()
//!         .map(|a| a.position().unwrap_or(f64::NAN))
//!         .collect();
//!     Ok(())
//! }
//! ```

use crate::axis::{self, Encoder, MotorDrive};
use crate::time::Instant;

/// What one cycle achieved.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CycleReport {
    /// Cycle counter, from 0 at the first cycle.
    pub index: u64,
    /// When the SYNC of this cycle went out.
    pub sync_time: Instant,
    /// Bit `i` set: axis `i` sent no feedback this cycle (its sample is older).
    pub missing_feedback: u64,
}

/// A group of axes moved together through bus cycles.
pub trait ControlCycle {
    /// The axis type of this group.
    type Axis: MotorDrive + Encoder;
    /// The group's error (bus failure, deadline passed).
    type Error: axis::Error;

    /// The axes, in configuration order.
    fn axes(&mut self) -> &mut [Self::Axis];

    /// Send every staged command, run one bus cycle and collect the feedback.
    #[allow(async_fn_in_trait)] // Send-ness is the implementation's choice: the loop runs on one thread.
    async fn cycle(&mut self) -> Result<CycleReport, Self::Error>;
}
