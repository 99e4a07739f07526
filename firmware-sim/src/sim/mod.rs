//! The simulated hardware: peripherals backed by the plant models, the rigs (six drive
//! firmwares per plant), their descriptions, and the runners that put a rig on a bus.
//!
//! - [`peripherals`]: PWM, pins, encoder, current and supply sense as plain registers;
//! - [`rig`]: [`rig::SimRig`], sans-I/O: frames, time and faults in, frames out;
//! - [`config`]: the sim rig descriptions (`rigs/*-sim.toml`);
//! - [`lockstep`]: the simulator's side of lock-step pacing, sans-I/O;
//! - [`runner`]: lock-step and real-time runners over any `tether_drivers::CanBus`;
//! - [`stepped`]: a rig behind an in-memory bus, stepped by the host that uses it;
//! - [`limits`]: how long each axis ran at its drive's limits and above its ratings;
//! - [`inprocess`]: a rig on an in-process bus endpoint, on its own thread;

pub mod config;
pub mod inprocess;
pub mod limits;
pub mod lockstep;
pub mod peripherals;
pub mod rig;
pub mod runner;
pub mod stepped;
