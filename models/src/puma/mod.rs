//! PUMA 560 follower: DH chains, kinematics, damped-least-squares inverse, rigid-body
//! dynamics, the rig description and the simulated plant (paper Section III, docs/design.md §3).
//!
//! - [`dh`]: DH rows and chains, presets [`DhChain::paper`] (Table IV) and
//!   [`DhChain::standard`] (Armstrong–Khatib–Burdick frames), the joint map between them.
//! - [`kinematics`]: world frames, tool pose, task-space vector, geometric Jacobian.
//! - [`dls`]: `J* = (JᵀJ + λ²I)⁻¹Jᵀ`, manipulability, fixed and adaptive damping.
//! - [`dynamics`]: RNEA, CRBA mass matrix, gravity, Christoffel Coriolis matrix, forward
//!   dynamics, physical-consistency warnings.
//!
//! **Which model where.** Armstrong's inertias exist only in the standard frames, so the
//! plant is simulated there: the plant's joint angles (axis positions) are standard-frame
//! angles, its hard stops are Table IV's ranges re-expressed in those frames (joints 2 and
//! 3 reversed, = Corke's `qlim`). The controller's task-space kinematics should use the
//! same chain with the paper's 56.5 mm tool offset (`DhChain::standard().with_tool(0.0565)`,
//! what the rig file describes), so that the task space it controls is the one the plant
//! moves. Table IV's chain is kept as [`DhChain::paper`] for comparison with the paper; it
//! gives the same tool frame through [`dh::PAPER_FROM_STANDARD`] (to a₃ = 20.3 mm, which it
//! omits, and its rounding).
//!
//! Nothing in a step allocates: all types are fixed-size nalgebra values.

pub mod dh;
pub mod dls;
pub mod dynamics;
pub mod kinematics;
pub mod params;
pub mod plant;
mod spatial;

pub use dh::{DhChain, DhLink, JointMap, JointRange};
pub use dls::{dls_inverse, dls_solve, manipulability, Damping, DlsError, DlsSolution};
pub use dynamics::{Configuration, DynamicsError, InertiaWarning, LinkInertial, PumaDynamics};
pub use kinematics::{Frames, ToolPose};
pub use params::{FollowerRig, JointDesc};
pub use plant::{FollowerPlant, StateError};
