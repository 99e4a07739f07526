//! The teleoperation controller: joint-space mapping K, task-space mapping S with the
//! damped-least-squares inverse, and the paper's two-phase experiment.

pub mod controller;
pub mod joint_map;
pub mod setup;
pub mod task_map;

pub use controller::{
    CycleRecord, Feedback, Phase, Recording, Setpoints, Teleop, TeleopError, TeleopModel,
};
pub use joint_map::{leg_travel, JointMap, LegTravel};
pub use setup::{build_model, DampingSettings, TeleopSettings};
pub use task_map::{task_map, TaskMap, TaskMapError};
