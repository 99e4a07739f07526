//! Joint layout, pose coordinates and the Euler-angle maps (paper eqs. 1, 2, 4).
//!
//! **Coordinates.** A [`Pose`] is `[x, y, z, φ, θ, ψ]` *relative to the neutral pose*: the
//! platform frame's origin (the centre of the platform joint circle) sits at
//! `(x, y, H + z)` in the base frame (origin at the centre of the base joint circle, z up),
//! and its orientation is `R = Rz(ψ)·Ry(θ)·Rx(φ)` (paper eq. 2). A [`PoseRate`] is the time
//! derivative of a pose, i.e. **Euler-angle rates**, not the angular velocity. A [`Twist`]
//! is `[v, ω]`: the platform origin's velocity and the angular velocity ω, both in the base
//! frame. They are related by `ω = E(φ, θ, ψ)·(φ̇, θ̇, ψ̇)` ([`euler_rate_matrix`]), which is
//! the paper's eq. 4 `ω = R·W·(φ̇, θ̇, ψ̇)` multiplied out: E is singular only at |θ| = 90°.

use nalgebra::{Matrix3, Vector3, Vector6};

use super::params::GeometryParams;

/// Platform pose relative to neutral: `[x, y, z]` m, `[φ, θ, ψ]` rad (roll, pitch, yaw).
pub type Pose = Vector6<f64>;
/// Pose time derivative: `[ẋ, ẏ, ż]` m/s and Euler-angle rates `[φ̇, θ̇, ψ̇]` rad/s.
pub type PoseRate = Vector6<f64>;
/// Platform twist in the base frame: `[v]` m/s, `[ω]` rad/s.
pub type Twist = Vector6<f64>;

/// The six joint pairs: base joints `B_i` in the base frame and platform joints `s_i` in the
/// platform frame. Leg `2k` and `2k+1` start at base pair `k` and go to the two platform
/// joints that neighbour it (6-6 platform, Table II).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Geometry {
    /// Base joint centres, base frame, m.
    pub base_joints_m: [Vector3<f64>; 6],
    /// Platform joint centres, platform frame, m (z = 0: the joint plane).
    pub platform_joints_m: [Vector3<f64>; 6],
    /// Height H of the platform joint plane at the neutral pose, m.
    pub neutral_height_m: f64,
}

impl Geometry {
    /// Lay the joints out from the rig parameters.
    pub fn new(p: &GeometryParams) -> Self {
        let deg = std::f64::consts::PI / 180.0;
        let half_b = 0.5 * p.base_pair_spacing_deg * deg;
        let half_p = 0.5 * p.platform_pair_spacing_deg * deg;
        let mut base = [Vector3::zeros(); 6];
        let mut plat = [Vector3::zeros(); 6];
        for k in 0..3 {
            let c = (p.base_pair_azimuth_deg + 120.0 * k as f64) * deg;
            // Platform pairs are centred at c ± 60°; leg 2k goes to the joint of the pair
            // at c − 60° nearest to c, leg 2k+1 to the one of the pair at c + 60°.
            let angles = [
                (c - half_b, c - 60.0 * deg + half_p),
                (c + half_b, c + 60.0 * deg - half_p),
            ];
            for (j, (ab, ap)) in angles.into_iter().enumerate() {
                let ((sb, cb), (sp, cp)) = (crate::math::sin_cos(ab), crate::math::sin_cos(ap));
                base[2 * k + j] =
                    Vector3::new(p.base_joint_radius_m * cb, p.base_joint_radius_m * sb, 0.0);
                plat[2 * k + j] = Vector3::new(
                    p.platform_joint_radius_m * cp,
                    p.platform_joint_radius_m * sp,
                    0.0,
                );
            }
        }
        Geometry {
            base_joints_m: base,
            platform_joints_m: plat,
            neutral_height_m: p.neutral_height_m,
        }
    }

    /// Position of the platform origin in the base frame for `pose`, m.
    pub fn origin_m(&self, pose: &Pose) -> Vector3<f64> {
        Vector3::new(pose[0], pose[1], self.neutral_height_m + pose[2])
    }
}

/// `R = Rz(ψ)·Ry(θ)·Rx(φ)` (paper eq. 2) for `angles = [φ, θ, ψ]`.
pub fn rotation(phi: f64, theta: f64, psi: f64) -> Matrix3<f64> {
    let (sf, cf) = crate::math::sin_cos(phi);
    let (st, ct) = crate::math::sin_cos(theta);
    let (sp, cp) = crate::math::sin_cos(psi);
    Matrix3::new(
        cp * ct,
        cp * st * sf - sp * cf,
        cp * st * cf + sp * sf,
        sp * ct,
        sp * st * sf + cp * cf,
        sp * st * cf - cp * sf,
        -st,
        ct * sf,
        ct * cf,
    )
}

/// The rotation of a pose.
pub fn pose_rotation(pose: &Pose) -> Matrix3<f64> {
    rotation(pose[3], pose[4], pose[5])
}

/// E with `ω = E·(φ̇, θ̇, ψ̇)`, ω in the base frame. Columns: the x axis after Rz·Ry, the
/// y axis after Rz, and z. Equal to `R·W` of paper eq. 4.
pub fn euler_rate_matrix(theta: f64, psi: f64) -> Matrix3<f64> {
    let (st, ct) = crate::math::sin_cos(theta);
    let (sp, cp) = crate::math::sin_cos(psi);
    Matrix3::new(cp * ct, -sp, 0.0, sp * ct, cp, 0.0, -st, 0.0, 1.0)
}

/// The inverse of [`euler_rate_matrix`] in closed form; `None` at |θ| = 90° (gimbal lock).
pub fn euler_rate_matrix_inverse(theta: f64, psi: f64) -> Option<Matrix3<f64>> {
    let (st, ct) = crate::math::sin_cos(theta);
    if ct.abs() < 1e-9 {
        return None;
    }
    let (sp, cp) = crate::math::sin_cos(psi);
    Some(Matrix3::new(
        cp / ct,
        sp / ct,
        0.0,
        -sp,
        cp,
        0.0,
        cp * st / ct,
        sp * st / ct,
        1.0,
    ))
}

/// `Ė·η̇` for Euler rates `η̇`: the part of the angular acceleration that the Euler-angle
/// accelerations do not carry (`ω̇ = E·η̈ + Ė·η̇`).
pub fn euler_rate_bias(theta: f64, psi: f64, rates: &Vector3<f64>) -> Vector3<f64> {
    let (st, ct) = crate::math::sin_cos(theta);
    let (sp, cp) = crate::math::sin_cos(psi);
    let (dphi, dtheta, dpsi) = (rates[0], rates[1], rates[2]);
    // d/dt of column 1 (cψcθ, sψcθ, −sθ) and column 2 (−sψ, cψ, 0).
    let de1 = Vector3::new(
        -cp * st * dtheta - sp * ct * dpsi,
        -sp * st * dtheta + cp * ct * dpsi,
        -ct * dtheta,
    );
    let de2 = Vector3::new(-cp * dpsi, -sp * dpsi, 0.0);
    de1 * dphi + de2 * dtheta
}

/// Twist `[v, ω]` of the platform for a pose and its rate.
pub fn twist_from_pose_rate(pose: &Pose, rate: &PoseRate) -> Twist {
    let w = euler_rate_matrix(pose[4], pose[5]) * rate.fixed_rows::<3>(3);
    Vector6::new(rate[0], rate[1], rate[2], w[0], w[1], w[2])
}

/// Pose rate from a twist; `None` at gimbal lock (|θ| = 90°).
pub fn pose_rate_from_twist(pose: &Pose, twist: &Twist) -> Option<PoseRate> {
    let e_inv = euler_rate_matrix_inverse(pose[4], pose[5])?;
    let r = e_inv * twist.fixed_rows::<3>(3);
    Some(Vector6::new(twist[0], twist[1], twist[2], r[0], r[1], r[2]))
}

/// The skew matrix `[v]×` with `[v]×·u = v × u`.
pub(crate) fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v[2], v[1], v[2], 0.0, -v[0], -v[1], v[0], 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_is_the_zyx_product() {
        let (f, t, p) = (0.1, -0.2, 0.3);
        let rx = nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), f);
        let ry = nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), t);
        let rz = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), p);
        let want = (rz * ry * rx).into_inner();
        assert!((rotation(f, t, p) - want).norm() < 1e-15);
    }

    #[test]
    fn euler_rate_matrix_matches_paper_eq4_and_its_inverse() {
        let (f, t, p): (f64, f64, f64) = (0.15, -0.12, 0.3);
        let (sf, cf) = crate::math::sin_cos(f);
        let (st, ct) = f64::sin_cos(t);
        // Paper eq. 4: ω = R · [[1, 0, −sθ], [0, cφ, cθ sφ], [0, −sφ, cθ cφ]] · η̇.
        let w = Matrix3::new(1.0, 0.0, -st, 0.0, cf, ct * sf, 0.0, -sf, ct * cf);
        let paper = rotation(f, t, p) * w;
        assert!((euler_rate_matrix(t, p) - paper).norm() < 1e-14);
        let inv = euler_rate_matrix_inverse(t, p).unwrap();
        assert!((inv * euler_rate_matrix(t, p) - Matrix3::identity()).norm() < 1e-14);
        assert!(euler_rate_matrix_inverse(std::f64::consts::FRAC_PI_2, 0.0).is_none());
    }

    #[test]
    fn omega_is_the_derivative_of_the_rotation() {
        // [ω]× = Ṙ Rᵀ, checked by central differences.
        let pose = Vector6::new(0.0, 0.0, 0.0, 0.1, -0.15, 0.25);
        let rate = Vector6::new(0.0, 0.0, 0.0, 0.3, -0.2, 0.5);
        let h = 1e-6;
        let rdot =
            (pose_rotation(&(pose + rate * h)) - pose_rotation(&(pose - rate * h))) / (2.0 * h);
        let w = rdot * pose_rotation(&pose).transpose();
        let tw = twist_from_pose_rate(&pose, &rate);
        assert!((w - skew(&tw.fixed_rows::<3>(3).into_owned())).norm() < 1e-9);
        let back = pose_rate_from_twist(&pose, &tw).unwrap();
        assert!((back - rate).norm() < 1e-14);
    }

    #[test]
    fn euler_rate_bias_is_the_derivative_of_e() {
        let (t, p) = (0.2, -0.4);
        let rates = Vector3::new(0.7, -0.3, 0.9);
        let h = 1e-6;
        let de = (euler_rate_matrix(t + rates[1] * h, p + rates[2] * h)
            - euler_rate_matrix(t - rates[1] * h, p - rates[2] * h))
            / (2.0 * h);
        assert!((de * rates - euler_rate_bias(t, p, &rates)).norm() < 1e-9);
    }
}
