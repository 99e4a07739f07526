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
//!
//! Assumptions where the paper is silent (each also commented in `rigs/leader.toml`):
//! - platform inertia: a uniform thin disc of radius ra (m ra²/4, m ra²/4, m ra²/2), centre
//!   of mass at the centre of the platform joint circle;
//! - leg parts: each a uniform rod whose inertia about its centre is Table II's ia / ib,
//!   so 0.134 m long with its centre of mass 0.067 m from its joint (the actuating part
//!   from the platform joint, the rotating part from the base joint); no inertia about the
//!   leg axis (as the paper assumes); the motor stator's mass and the screw's spin inertia
//!   are not given and left out; screw and belt are ideal (ηN = ηT = 1);
//! - stroke: 0.185–0.324 m, about 5 mm beyond the legs' extremes over the whole workspace
//!   box (0.1905–0.3185 m); beyond it a one-sided spring–damper end stop.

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
