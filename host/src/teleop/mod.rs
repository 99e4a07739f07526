//! The teleoperation controller: joint-space mapping K, task-space mapping S with the
//! damped-least-squares inverse, the leader's trajectory (eq. 80 or a file), and the paper's
//! two-phase experiment.

pub mod controller;
pub mod joint_map;
pub mod setup;
pub mod task_map;
pub mod trajectory;

pub use controller::{
    CycleRecord, Feedback, Phase, Recording, Setpoints, Teleop, TeleopError, TeleopModel,
};
pub use joint_map::{leg_travel, JointMap, LegTravel};
pub use setup::{build_model, leader_no_load_leg_speed_m_s, DampingSettings, TeleopSettings};
pub use task_map::{task_map, TaskMap, TaskMapError};
pub use trajectory::{
    FileTrajectory, LeaderTrajectory, TrajectoryError, TrajectoryErrorKind, TrajectoryLimits,
};
