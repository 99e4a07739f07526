//! The simulated hardware: peripherals backed by the plant models, and (later) the rigs and
//! the `tether-sim` process that run six drive firmwares per plant.

pub mod peripherals;
pub mod rig;
