//! Forward kinematics, tool pose, task-space vector and the geometric Jacobian (eq. 64).
//!
//! **Task space.** `Xs = (x, y, z, α, β, γ)`: tool-point position in the base frame, m, and
//! fixed-axis roll–pitch–yaw angles, rad, with `R = Rz(γ) · Ry(β) · Rx(α)` (α about x,
//! β about y, γ about z; nalgebra's `euler_angles()` order). The velocity-level quantity
//! is the **twist** `(v, ω)`: tool-point linear velocity and angular velocity, both in the
//! base frame, `(v, ω) = J(q) q̇` with J the geometric Jacobian, linear rows first as in
//! eqs. (63) and (65)–(70). Euler-angle rates relate to ω through
//! [`omega_from_rpy_rates`]; the paper's `∂Xs = Js ∂θs` reads the angular rows as ω.
//!
//! The Jacobian is derived from the chain, column i = (zᵢ₋₁ × (p − oᵢ₋₁), zᵢ₋₁); the
//! paper's closed forms (65)–(70) are not used (they contain typos).

use nalgebra::{Isometry3, Matrix3, Matrix6, Rotation3, Translation3, UnitQuaternion};
use nalgebra::{Vector3, Vector6};

use super::dh::DhChain;

/// World (base-frame) rotation and origin of frames 0…6 for one configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frames {
    /// `⁰Rᵢ`, i = 0…6 (index 0 is the identity).
    pub rot: [Matrix3<f64>; 7],
    /// Origin of frame i in the base frame, m.
    pub origin: [Vector3<f64>; 7],
}

impl Frames {
    /// Axis of joint i (0-based), `z` of frame i, in the base frame.
    #[inline]
    pub fn axis(&self, joint: usize) -> Vector3<f64> {
        self.rot[joint].column(2).into_owned()
    }
}

/// A tool pose: position of the tool point and orientation of frame 6.
pub type ToolPose = Isometry3<f64>;

impl DhChain {
    /// World frames for joint angles `q` (rad).
    pub fn frames(&self, q: &Vector6<f64>) -> Frames {
        let mut rot = [Matrix3::identity(); 7];
        let mut origin = [Vector3::zeros(); 7];
        for i in 0..6 {
            let (r, p) = self.links[i].transform(q[i]);
            origin[i + 1] = origin[i] + rot[i] * p;
            rot[i + 1] = rot[i] * r;
        }
        Frames { rot, origin }
    }

    /// Tool point in the base frame, m.
    #[inline]
    pub fn tool_point(&self, f: &Frames) -> Vector3<f64> {
        f.origin[6] + f.rot[6].column(2) * self.tool_z_m
    }

    /// Tool pose for joint angles `q`.
    pub fn tool_pose(&self, q: &Vector6<f64>) -> ToolPose {
        let f = self.frames(q);
        let p = self.tool_point(&f);
        let r = Rotation3::from_matrix_unchecked(f.rot[6]);
        Isometry3::from_parts(
            Translation3::from(p),
            UnitQuaternion::from_rotation_matrix(&r),
        )
    }

    /// Geometric Jacobian at the tool point from precomputed frames: rows (v; ω).
    pub fn jacobian_from_frames(&self, f: &Frames) -> Matrix6<f64> {
        let p = self.tool_point(f);
        let mut j = Matrix6::zeros();
        for i in 0..6 {
            let z = f.axis(i);
            let v = z.cross(&(p - f.origin[i]));
            j.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
            j.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
        }
        j
    }

    /// Geometric Jacobian at the tool point (eq. 64), rows (v; ω) in the base frame.
    pub fn jacobian(&self, q: &Vector6<f64>) -> Matrix6<f64> {
        self.jacobian_from_frames(&self.frames(q))
    }

    /// Task-space vector `Xs = (x, y, z, α, β, γ)` for joint angles `q`.
    pub fn task_vector(&self, q: &Vector6<f64>) -> Vector6<f64> {
        let f = self.frames(q);
        task_vector_of(&self.tool_point(&f), &f.rot[6])
    }

    /// Twist `(v, ω)` of the tool for joint angles `q` and rates `qd`.
    pub fn twist(&self, q: &Vector6<f64>, qd: &Vector6<f64>) -> Vector6<f64> {
        self.jacobian(q) * qd
    }
}

/// `(x, y, z, α, β, γ)` of a position and rotation, `R = Rz(γ) Ry(β) Rx(α)`.
pub fn task_vector_of(p: &Vector3<f64>, r: &Matrix3<f64>) -> Vector6<f64> {
    let (roll, pitch, yaw) = Rotation3::from_matrix_unchecked(*r).euler_angles();
    Vector6::new(p.x, p.y, p.z, roll, pitch, yaw)
}

/// The matrix E with `ω = E(α, β, γ) · (α̇, β̇, γ̇)` for `R = Rz(γ) Ry(β) Rx(α)`;
/// singular at β = ±90° (the representation's own singularity, not the arm's).
pub fn omega_from_rpy_rates(rpy: &Vector3<f64>) -> Matrix3<f64> {
    let (sb, cb) = crate::math::sin_cos(rpy.y);
    let (sg, cg) = crate::math::sin_cos(rpy.z);
    Matrix3::new(cg * cb, -sg, 0.0, sg * cb, cg, 0.0, -sb, 0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn task_vector_round_trips_through_the_stated_convention() {
        let r = Rotation3::from_axis_angle(&Vector3::z_axis(), 0.3)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), -0.2)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), 0.1);
        let x = task_vector_of(&Vector3::new(1.0, 2.0, 3.0), r.matrix());
        assert!((x - Vector6::new(1.0, 2.0, 3.0, 0.1, -0.2, 0.3)).norm() < 1e-12);
    }

    #[test]
    fn rpy_rate_map_matches_a_finite_difference() {
        let rpy = Vector3::new(0.3, -0.4, 1.1);
        let rate = Vector3::new(0.7, -0.2, 0.5);
        // Quaternions: the rotation-matrix log (acos of the trace) is too coarse for 1e-6.
        let rot = |a: Vector3<f64>| UnitQuaternion::from_euler_angles(a.x, a.y, a.z);
        let h = 1e-6;
        let dr = rot(rpy + rate * h) * rot(rpy - rate * h).inverse();
        let omega_fd = dr.scaled_axis() / (2.0 * h);
        let omega = omega_from_rpy_rates(&rpy) * rate;
        assert!((omega - omega_fd).norm() < 1e-8, "{omega} vs {omega_fd}");
    }
}
