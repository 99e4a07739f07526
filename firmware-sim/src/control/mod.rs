//! Per-axis control loops of the drive firmware: PID stages, the lag compensator and the
//! three-stage cascade that combines them.

pub mod cascade;
pub mod lag;
pub mod pid;

pub use cascade::{Cascade, CascadeConfig, Measurement, Output, Setpoint, Stage};
pub use lag::{LagCompensator, LagParams};
pub use pid::{Pid, PidGains};
