//! The composition root of `tether`, as a library: run configurations, rig files → rig
//! bus configurations (soft limits, period checks, bus budgets), the in-process stepper
//! wiring of `tether demo`, `tether run` over real buses, the bring-up tools, and what a
//! run writes. The binary (`tether`) and the tests use it; nothing here is
//! copied elsewhere.

pub mod bus_log;
pub mod busload;
pub mod config;
pub mod experiment;
pub mod gen;
pub mod observer;
pub mod outcome;
pub mod rigs;
pub mod signals;
pub mod tools;
pub mod workers;

/// A failure and the exit code it maps to.
#[derive(Debug)]
pub enum Failure {
    /// Bad input (arguments, configuration, rig files; nothing was started): exit 2.
    BadInput(anyhow::Error),
    /// The run failed or a drive faulted (a fault stop): exit 1.
    Run(anyhow::Error),
    /// Interrupted by a signal: exit 130 or 143.
    Interrupted,
}
