//! The Stewart-platform **leader** (the paper's master, Section II): a 6-6 platform on six
//! ball-screw legs driven by coreless DC motors.
//!
//! - [`params`]: the rig description (`rigs/leader.toml`), Tables II/III with the unit fixes;
//! - [`geometry`]: joint layout, pose coordinates, Euler-angle maps (eqs. 1, 2, 4);
//! - [`kinematics`]: inverse kinematics, Jp⁻¹ and Jp (eq. 61), forward kinematics,
//!   workspace and stroke;
//! - [`dynamics`]: mass matrix, bias forces, forward/inverse dynamics, energy (eqs. 13–45);
//! - [`plant`]: the simulated leader (mechanics + six motors) behind [`crate::plant::Plant`];
//! - [`trajectory`]: the paper's test trajectory (eq. 80).

pub mod dynamics;
pub mod geometry;
pub mod kinematics;
pub mod params;
pub mod plant;
pub mod trajectory;

pub use dynamics::{DynamicsError, LeaderDynamics};
pub use geometry::{Geometry, Pose, PoseRate, Twist};
pub use kinematics::{forward_kinematics, FkError, FkOptions, Legs, Stroke, Workspace};
pub use params::LeaderRig;
pub use plant::{Integrator, LeaderMechanics, LeaderPlant};
pub use trajectory::paper_trajectory;
