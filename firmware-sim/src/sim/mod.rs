//! The simulated hardware: peripherals backed by the plant models, the rigs (six drive
//! firmwares per plant), their descriptions, and the runners that put a rig on a bus.
//!
//! - [`peripherals`]: PWM, pins, encoder, current and supply sense as plain registers;
//! - [`rig`]: [`rig::SimRig`], sans-I/O: frames, time and faults in, frames out;
//! - [`config`]: the sim rig descriptions (`rigs/*-sim.toml`);
//! - [`runner`]: lock-step and real-time runners over any `tether_drivers::CanBus`;
//! - [`limits`]: how long each axis ran at its drive's limits and above its ratings;
//! - [`inprocess`]: a rig on an in-process bus endpoint, on its own thread;
//! - [`worker`]: a spinning worker thread that runs a rig's physics between SYNCs.

pub mod config;
pub mod inprocess;
pub mod limits;
pub mod peripherals;
pub mod rig;
pub mod runner;
pub mod worker;
