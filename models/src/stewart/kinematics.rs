//! Inverse kinematics (paper eqs. 5, 11), the inverse Jacobian Jp⁻¹ (eq. 61) and its
//! inverse Jp, forward kinematics by Newton–Raphson, and the workspace and stroke limits.
//!
//! Jp⁻¹ maps the **twist** `[v, ω]` (ω the angular velocity in the base frame, not Euler
//! rates) to leg speeds: row i is `[aᵢᵀ, (R sᵢ × aᵢ)ᵀ]`. For Euler rates use
//! [`Legs::leg_rates`], which applies `ω = E·η̇` first.

use core::fmt;

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

use super::geometry::{
    euler_rate_matrix, pose_rotation, twist_from_pose_rate, Geometry, Pose, PoseRate, Twist,
};
use super::params::{ActuatorParams, WorkspaceParams};

/// Inverse kinematics at one pose: everything the Jacobians and the dynamics need.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Legs {
    /// Platform orientation R.
    pub rotation: Matrix3<f64>,
    /// Platform joints relative to the platform origin, in the base frame (R sᵢ), m.
    pub arms_m: [Vector3<f64>; 6],
    /// Platform joints in the base frame, m.
    pub upper_joints_m: [Vector3<f64>; 6],
    /// Leg lengths Lᵢ (joint centre to joint centre), m.
    pub lengths_m: Vector6<f64>,
    /// Unit vectors aᵢ from base joint to platform joint.
    pub units: [Vector3<f64>; 6],
}

impl Legs {
    /// Solve the inverse kinematics for `pose` (eq. 5: lᵢ = u + R sᵢ − Bᵢ, eq. 11).
    pub fn new(geometry: &Geometry, pose: &Pose) -> Self {
        let rotation = pose_rotation(pose);
        let origin = geometry.origin_m(pose);
        let mut arms = [Vector3::zeros(); 6];
        let mut upper = [Vector3::zeros(); 6];
        let mut units = [Vector3::zeros(); 6];
        let mut lengths = Vector6::zeros();
        for i in 0..6 {
            arms[i] = rotation * geometry.platform_joints_m[i];
            upper[i] = origin + arms[i];
            let l = upper[i] - geometry.base_joints_m[i];
            lengths[i] = l.norm();
            units[i] = l / lengths[i];
        }
        Legs {
            rotation,
            arms_m: arms,
            upper_joints_m: upper,
            lengths_m: lengths,
            units,
        }
    }

    /// Jp⁻¹ (eq. 61): leg speeds = Jp⁻¹ · twist.
    pub fn inverse_jacobian(&self) -> Matrix6<f64> {
        let mut j = Matrix6::zeros();
        for i in 0..6 {
            let a = self.units[i];
            let m = self.arms_m[i].cross(&a);
            for c in 0..3 {
                j[(i, c)] = a[c];
                j[(i, 3 + c)] = m[c];
            }
        }
        j
    }

    /// Jp = (Jp⁻¹)⁻¹: twist = Jp · leg speeds; `None` at a kinematic singularity.
    pub fn jacobian(&self) -> Option<Matrix6<f64>> {
        self.inverse_jacobian().try_inverse()
    }

    /// ∂L/∂pose: leg speeds per pose rate (Euler-angle rates), `Jp⁻¹ · diag(I, E)`.
    pub fn pose_jacobian(&self, pose: &Pose) -> Matrix6<f64> {
        let mut j = self.inverse_jacobian();
        let e = euler_rate_matrix(pose[4], pose[5]);
        let ang = j.fixed_columns::<3>(3) * e;
        j.fixed_columns_mut::<3>(3).copy_from(&ang);
        j
    }

    /// Leg speeds for a twist, m/s.
    pub fn leg_speeds(&self, twist: &Twist) -> Vector6<f64> {
        let v = twist.fixed_rows::<3>(0);
        let w = twist.fixed_rows::<3>(3);
        Vector6::from_fn(|i, _| self.units[i].dot(&(v + w.cross(&self.arms_m[i]))))
    }

    /// Leg speeds for a pose rate (Euler-angle rates), m/s.
    pub fn leg_rates(&self, pose: &Pose, rate: &PoseRate) -> Vector6<f64> {
        self.leg_speeds(&twist_from_pose_rate(pose, rate))
    }

    /// The twist that produces these leg speeds; `None` at a singularity.
    pub fn twist_from_leg_speeds(&self, leg_speeds_m_s: &Vector6<f64>) -> Option<Twist> {
        self.inverse_jacobian().lu().solve(leg_speeds_m_s)
    }
}

/// Stroke limits of the legs: the hard stops.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stroke {
    /// Shortest leg, m.
    pub min_length_m: f64,
    /// Longest leg, m.
    pub max_length_m: f64,
}

impl Stroke {
    /// From the actuator description.
    pub fn new(p: &ActuatorParams) -> Self {
        Stroke {
            min_length_m: p.min_length_m,
            max_length_m: p.max_length_m,
        }
    }

    /// The first leg outside the stroke, with its length.
    pub fn violation(&self, lengths_m: &Vector6<f64>) -> Option<(usize, f64)> {
        lengths_m
            .iter()
            .position(|l| !(self.min_length_m..=self.max_length_m).contains(l))
            .map(|i| (i, lengths_m[i]))
    }
}

/// The task-space box of the paper (Section V), in pose coordinates (rad for the angles).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Workspace {
    /// Half-widths `[x, y, z]` m, `[φ, θ, ψ]` rad.
    pub half_widths: Vector6<f64>,
}

/// Names of the pose coordinates, for messages.
pub const POSE_AXES: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];

impl Workspace {
    /// From the rig description.
    pub fn new(p: &WorkspaceParams) -> Self {
        let d = std::f64::consts::PI / 180.0;
        Workspace {
            half_widths: Vector6::new(
                p.max_x_m,
                p.max_y_m,
                p.max_z_m,
                p.max_roll_deg * d,
                p.max_pitch_deg * d,
                p.max_yaw_deg * d,
            ),
        }
    }

    /// The first pose coordinate outside the box (index into [`POSE_AXES`]) and its value.
    pub fn violation(&self, pose: &Pose) -> Option<(usize, f64)> {
        (0..6)
            .find(|&i| !(-self.half_widths[i]..=self.half_widths[i]).contains(&pose[i]))
            .map(|i| (i, pose[i]))
    }

    /// The pose lies inside the box (boundary included).
    pub fn contains(&self, pose: &Pose) -> bool {
        self.violation(pose).is_none()
    }
}

/// Why forward kinematics gave no pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FkError {
    /// Newton–Raphson did not reach the tolerance (or diverged): the lengths may belong to
    /// no pose near the start. `residual_m` is the largest leg-length error at the end.
    NotConverged {
        /// Iterations done.
        iterations: u32,
        /// Largest |Lᵢ(pose) − Lᵢ| at the last iterate, m (NaN if it diverged).
        residual_m: f64,
    },
    /// The Jacobian became singular at an iterate.
    Singular,
    /// A requested length lies outside the legs' stroke: no reachable pose has it.
    OutsideWorkspace {
        /// The leg.
        leg: usize,
        /// Its requested length, m.
        length_m: f64,
    },
}

impl fmt::Display for FkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FkError::NotConverged {
                iterations,
                residual_m,
            } => write!(
                f,
                "forward kinematics did not converge in {iterations} iterations \
                 (residual {residual_m:.3e} m)"
            ),
            FkError::Singular => write!(f, "forward kinematics hit a singular Jacobian"),
            FkError::OutsideWorkspace { leg, length_m } => {
                write!(f, "leg {leg} length {length_m} m is outside the stroke")
            }
        }
    }
}

impl std::error::Error for FkError {}

/// Newton–Raphson settings for [`forward_kinematics`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FkOptions {
    /// Give up after this many iterations.
    pub max_iterations: u32,
    /// Converged when every leg-length error is below this, m.
    pub tolerance_m: f64,
}

impl Default for FkOptions {
    fn default() -> Self {
        FkOptions {
            max_iterations: 25,
            tolerance_m: 1e-12,
        }
    }
}

/// Iterates beyond these bounds count as divergence: no pose of the rig lies there.
const DIVERGED_POSITION_M: f64 = 1.0;
const DIVERGED_ANGLE_RAD: f64 = 1.2;

/// Forward kinematics: the pose whose legs have `lengths_m`, by Newton–Raphson in pose
/// coordinates from `guess` (warm start: the previous pose). Checks the stroke first.
/// Returns the pose and the iterations used.
pub fn forward_kinematics(
    geometry: &Geometry,
    stroke: &Stroke,
    lengths_m: &Vector6<f64>,
    guess: &Pose,
    options: &FkOptions,
) -> Result<(Pose, u32), FkError> {
    if let Some((leg, length_m)) = stroke.violation(lengths_m) {
        return Err(FkError::OutsideWorkspace { leg, length_m });
    }
    solve_pose(geometry, lengths_m, guess, options)
}

/// Newton–Raphson without the stroke check (for geometry studies beyond the stops).
pub fn solve_pose(
    geometry: &Geometry,
    lengths_m: &Vector6<f64>,
    guess: &Pose,
    options: &FkOptions,
) -> Result<(Pose, u32), FkError> {
    let mut pose = *guess;
    let mut legs = Legs::new(geometry, &pose);
    let mut residual = legs.lengths_m - lengths_m;
    let mut worst = residual.amax();
    let mut iterations = 0;
    while worst.is_nan() || worst >= options.tolerance_m {
        if iterations >= options.max_iterations || !worst.is_finite() {
            return Err(FkError::NotConverged {
                iterations,
                residual_m: worst,
            });
        }
        let step = legs
            .pose_jacobian(&pose)
            .lu()
            .solve(&residual)
            .ok_or(FkError::Singular)?;
        pose -= step;
        iterations += 1;
        let position_m = pose.fixed_rows::<3>(0).amax();
        let angle_rad = pose.fixed_rows::<3>(3).amax();
        if !(position_m < DIVERGED_POSITION_M && angle_rad < DIVERGED_ANGLE_RAD) {
            return Err(FkError::NotConverged {
                iterations,
                residual_m: f64::NAN,
            });
        }
        legs = Legs::new(geometry, &pose);
        residual = legs.lengths_m - lengths_m;
        worst = residual.amax();
    }
    Ok((pose, iterations))
}
