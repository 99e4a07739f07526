//! Rigid-body dynamics of the leader with its legs and motor rotors (paper Section II,
//! eqs. 13–45), by Kane's method / virtual work.
//!
//! **Bodies.** The platform (mass mp, principal inertia in the platform frame, centre of
//! mass at the platform origin). Each leg: the rotating part (screw, hinged at the base
//! joint, centre of mass a fixed distance `d_b` up the leg), the actuating part (nut tube,
//! hinged at the platform joint, centre of mass `d_a` down the leg), each with an inertia
//! `i` across the leg and none about it (as the paper assumes), and the motor rotor, spinning
//! at `K·L̇` with `K = 2πγ/lead` (eq. 14). The legs' kinetic energy depends only on the
//! platform joint Sᵢ and its velocity, so each leg is a Lagrangian system in Sᵢ: it needs
//! the force `Fᵢ = Aᵢ(S)·S̈ + bᵢ(S, Ṡ) − gᵢ(S)` at the joint, with
//! `Aᵢ = α⊥ P + α∥ a aᵀ`, `P = I − a aᵀ`, `α∥ = m_a + J_m K²`,
//! `α⊥ = m_a (1 − d_a/L)² + (m_b d_b² + i_a + i_b)/L²`.
//! Projected through the joint's partial velocities `[I, −[R s]×]` these give the twist-space
//! equations `M_tw(q)·[p̈; ω̇] + h_tw(q, twist) = Jp⁻ᵀ·f` with f the leg forces; leg force
//! and motor torque are related by `f = K τ` (ideal screw, ηN = ηT = 1, eq. 42).
//!
//! In pose coordinates q (Euler angles, see [`super::geometry`]) with `twist = T(q)·q̇`,
//! `T = diag(I, E)`, this is the Lagrangian form `M(q) q̈ + h(q, q̇) = Tᵀ Jp⁻ᵀ f` with
//! `M = Tᵀ M_tw T`; total energy [`LeaderDynamics::energy_j`] is conserved when f = 0.
//! Everything is fixed-size and allocation-free.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

use super::geometry::{
    euler_rate_bias, euler_rate_matrix, euler_rate_matrix_inverse, skew, twist_from_pose_rate,
    Geometry, Pose, PoseRate, Twist,
};
use super::kinematics::Legs;
use super::params::LeaderRig;

/// Why a dynamics evaluation gave no answer.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum DynamicsError {
    /// The mass matrix is not positive definite (only with non-finite input).
    #[error("mass matrix is not positive definite (non-finite state?)")]
    MassMatrix,
    /// |θ| = 90°: Euler-angle rates are undefined.
    #[error("pitch at ±90°: Euler-angle rates are undefined")]
    GimbalLock,
    /// Jp⁻¹ is singular: the legs cannot balance every wrench.
    #[error("the leg Jacobian is singular")]
    Singular,
}

/// The leader's inertial model, built from a rig description.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LeaderDynamics {
    geometry: Geometry,
    platform_mass_kg: f64,
    platform_inertia_kg_m2: Matrix3<f64>,
    actuating_mass_kg: f64,
    actuating_com_m: f64,
    rotating_mass_kg: f64,
    rotating_com_m: f64,
    /// i_a + i_b, kg·m².
    leg_inertia_kg_m2: f64,
    /// Rotor inertia reflected to the leg axis, J_m K², kg.
    rotor_reflected_kg: f64,
    motor_rad_per_leg_m: f64,
    gravity_m_s2: f64,
}

/// Per-leg dynamic terms at one state.
struct LegTerms {
    /// Aᵢ = across·I + along_extra·a aᵀ: joint force per joint acceleration, kg (the leg's
    /// inertia is isotropic across its axis, so Aᵢ is a scaled identity plus a rank-one
    /// term along the unit vector a; the mass matrix is assembled from that form).
    across: f64,
    along_extra: f64,
    /// bᵢ − gᵢ: joint force at zero joint acceleration, N.
    bias_n: Vector3<f64>,
}

impl LeaderDynamics {
    /// Build from a rig description.
    pub fn new(rig: &LeaderRig) -> Self {
        let a = &rig.actuator;
        let k = 1.0 / rig.leg_m_per_motor_rad();
        let [ix, iy, iz] = rig.platform.inertia_kg_m2;
        LeaderDynamics {
            geometry: Geometry::new(&rig.geometry),
            platform_mass_kg: rig.platform.mass_kg,
            platform_inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(ix, iy, iz)),
            actuating_mass_kg: a.actuating_mass_kg,
            actuating_com_m: a.actuating_com_from_platform_joint_m,
            rotating_mass_kg: a.rotating_mass_kg,
            rotating_com_m: a.rotating_com_from_base_joint_m,
            leg_inertia_kg_m2: a.actuating_inertia_kg_m2 + a.rotating_inertia_kg_m2,
            rotor_reflected_kg: rig.motor.rotor_inertia_kg_m2 * k * k,
            motor_rad_per_leg_m: k,
            gravity_m_s2: rig.gravity_m_s2,
        }
    }

    /// The joint layout.
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// K = 2πγ/lead: motor radians per metre of leg travel.
    pub fn motor_rad_per_leg_m(&self) -> f64 {
        self.motor_rad_per_leg_m
    }

    /// Motor rotor inertia reflected to one leg's axis, J_m K², kg.
    pub fn rotor_reflected_mass_kg(&self) -> f64 {
        self.rotor_reflected_kg
    }

    fn leg_terms(&self, legs: &Legs, i: usize, twist: &Twist) -> LegTerms {
        let (ma, da) = (self.actuating_mass_kg, self.actuating_com_m);
        let (mb, db) = (self.rotating_mass_kg, self.rotating_com_m);
        let a = legs.units[i];
        let l = legs.lengths_m[i];
        let r = legs.arms_m[i];
        let v = twist.fixed_rows::<3>(0).into_owned();
        let w = twist.fixed_rows::<3>(3).into_owned();
        let kappa = da / l;
        let c_rot = mb * db * db + self.leg_inertia_kg_m2;
        let along = ma + self.rotor_reflected_kg;
        let across = ma * (1.0 - kappa) * (1.0 - kappa) + c_rot / (l * l);
        let along_extra = along - across;
        // Joint velocity and the leg's direction rate.
        let sdot = v + w.cross(&r);
        let ldot = a.dot(&sdot);
        let adot = (sdot - a * ldot) / l;
        // Velocity-product forces of the leg (S̈ = 0), then the joint's centripetal part.
        let b = adot * (2.0 * ldot / l) * (ma * da * (1.0 - kappa) - c_rot / l)
            + a * adot.norm_squared() * (ma * da + self.rotor_reflected_kg * l);
        let centripetal = w.cross(&w.cross(&r));
        // Gravity's generalised force on S.
        let g = Vector3::new(0.0, 0.0, -self.gravity_m_s2);
        // (I − a aᵀ) g: gravity across the leg.
        let pg = g - a * a.dot(&g);
        let gen_gravity = (g - pg * kappa) * ma + pg * (mb * db / l);
        // Aᵢ·centripetal without forming Aᵢ.
        let a_cen = centripetal * across + a * (along_extra * a.dot(&centripetal));
        LegTerms {
            across,
            along_extra,
            bias_n: a_cen + b - gen_gravity,
        }
    }

    /// Twist-space mass matrix `M_tw`: wrench per `[p̈; ω̇]` at zero velocity.
    pub fn mass_matrix_twist(&self, legs: &Legs) -> Matrix6<f64> {
        self.twist_terms(legs, &Twist::zeros()).0
    }

    /// `M_tw` and the bias wrench `h_tw` (velocity products and gravity): the wrench the
    /// legs must apply for `[p̈; ω̇] = 0`.
    pub fn twist_terms(&self, legs: &Legs, twist: &Twist) -> (Matrix6<f64>, Vector6<f64>) {
        // Leg i adds, with sᵢ = [aᵢ; rᵢ × aᵢ] and Aᵢ = αᵢ I + βᵢ aᵢaᵢᵀ projected through
        // [I, −rᵢ×]:  βᵢ sᵢsᵢᵀ + αᵢ [I, −rᵢ×; rᵢ×, −(rᵢ×)²],  and (rᵢ×)² = rᵢrᵢᵀ − |rᵢ|² I.
        // So the six legs are six rank-one updates plus the sums Σα, Σαr, Σαrrᵀ, Σα|r|²,
        // assembled once: a third of the arithmetic of forming each leg's blocks.
        let mut m = Matrix6::zeros();
        let mut h = Vector6::zeros();
        let iw = legs.rotation * self.platform_inertia_kg_m2 * legs.rotation.transpose();
        let w = twist.fixed_rows::<3>(3).into_owned();
        h[2] = self.platform_mass_kg * self.gravity_m_s2;
        h.fixed_rows_mut::<3>(3).copy_from(&w.cross(&(iw * w)));
        let (mut sum_a, mut sum_a_r2) = (0.0, 0.0);
        let mut sum_a_r = Vector3::zeros();
        let mut sum_a_rrt = Matrix3::zeros();
        for i in 0..6 {
            let t = self.leg_terms(legs, i, twist);
            let a = legs.units[i];
            let r = legs.arms_m[i];
            let ra = r.cross(&a);
            let s = Vector6::new(a.x, a.y, a.z, ra.x, ra.y, ra.z);
            m.ger(t.along_extra, &s, &s, 1.0);
            sum_a += t.across;
            sum_a_r += r * t.across;
            sum_a_rrt.ger(t.across, &r, &r, 1.0);
            sum_a_r2 += t.across * r.norm_squared();
            let mut hf = h.fixed_rows_mut::<3>(0);
            hf += t.bias_n;
            let mut hm = h.fixed_rows_mut::<3>(3);
            hm += r.cross(&t.bias_n);
        }
        let rx = skew(&sum_a_r);
        let mut tl = m.fixed_view_mut::<3, 3>(0, 0);
        tl += Matrix3::identity() * (self.platform_mass_kg + sum_a);
        let mut tr = m.fixed_view_mut::<3, 3>(0, 3);
        tr -= rx;
        let mut bl = m.fixed_view_mut::<3, 3>(3, 0);
        bl += rx;
        let mut br = m.fixed_view_mut::<3, 3>(3, 3);
        br += iw - sum_a_rrt + Matrix3::identity() * sum_a_r2;
        // Rank-one updates round (βsᵢ)sⱼ and (βsⱼ)sᵢ apart: keep M exactly symmetric.
        m.fill_upper_triangle_with_lower_triangle();
        (m, h)
    }

    /// [`Self::twist_terms`] formed leg block by leg block, the way the equations read: the
    /// oracle the rank-one form is tested against.
    #[cfg(test)]
    fn twist_terms_by_blocks(&self, legs: &Legs, twist: &Twist) -> (Matrix6<f64>, Vector6<f64>) {
        let mut m = Matrix6::zeros();
        let mut h = Vector6::zeros();
        let iw = legs.rotation * self.platform_inertia_kg_m2 * legs.rotation.transpose();
        let w = twist.fixed_rows::<3>(3).into_owned();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(Matrix3::identity() * self.platform_mass_kg));
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&iw);
        h[2] = self.platform_mass_kg * self.gravity_m_s2;
        h.fixed_rows_mut::<3>(3).copy_from(&w.cross(&(iw * w)));
        for i in 0..6 {
            let t = self.leg_terms(legs, i, twist);
            let a = legs.units[i];
            let r = legs.arms_m[i];
            let rx = skew(&r);
            let (alpha, beta) = (t.across, t.along_extra);
            let ra = r.cross(&a);
            let a_rx = rx * alpha - a * ra.transpose() * beta;
            let mut tl = m.fixed_view_mut::<3, 3>(0, 0);
            tl += Matrix3::identity() * alpha + a * a.transpose() * beta;
            let mut tr = m.fixed_view_mut::<3, 3>(0, 3);
            tr -= a_rx;
            let mut bl = m.fixed_view_mut::<3, 3>(3, 0);
            bl -= a_rx.transpose();
            let mut br = m.fixed_view_mut::<3, 3>(3, 3);
            br -= rx * rx * alpha - ra * ra.transpose() * beta;
            let mut hf = h.fixed_rows_mut::<3>(0);
            hf += t.bias_n;
            let mut hm = h.fixed_rows_mut::<3>(3);
            hm += legs.arms_m[i].cross(&t.bias_n);
        }
        (m, h)
    }

    /// Mass matrix in pose coordinates, `M(q) = Tᵀ M_tw T` (symmetric positive definite).
    pub fn mass_matrix(&self, pose: &Pose) -> Matrix6<f64> {
        let legs = Legs::new(&self.geometry, pose);
        let t = pose_to_twist_matrix(pose);
        t.transpose() * self.mass_matrix_twist(&legs) * t
    }

    /// Wrench `Jp⁻ᵀ f` that leg forces `f` (N, positive pushing the legs longer) apply.
    pub fn leg_wrench(legs: &Legs, leg_forces_n: &Vector6<f64>) -> Vector6<f64> {
        let mut wr = Vector6::zeros();
        for i in 0..6 {
            let f = legs.units[i] * leg_forces_n[i];
            let mut wf = wr.fixed_rows_mut::<3>(0);
            wf += f;
            let mut wm = wr.fixed_rows_mut::<3>(3);
            wm += legs.arms_m[i].cross(&f);
        }
        wr
    }

    /// Forward dynamics with the inverse kinematics already solved: the pose acceleration
    /// (q̈) for leg forces `f`, N.
    pub fn forward_with_legs(
        &self,
        legs: &Legs,
        pose: &Pose,
        rate: &PoseRate,
        leg_forces_n: &Vector6<f64>,
    ) -> Result<PoseRate, DynamicsError> {
        let twist = twist_from_pose_rate(pose, rate);
        let (m, h) = self.twist_terms(legs, &twist);
        let rhs = Self::leg_wrench(legs, leg_forces_n) - h;
        let acc = crate::spd6::solve_spd6(&m, &rhs).ok_or(DynamicsError::MassMatrix)?;
        let e_inv = euler_rate_matrix_inverse(pose[4], pose[5]).ok_or(DynamicsError::GimbalLock)?;
        let bias = euler_rate_bias(pose[4], pose[5], &rate.fixed_rows::<3>(3).into_owned());
        let ang = e_inv * (acc.fixed_rows::<3>(3) - bias);
        Ok(Vector6::new(acc[0], acc[1], acc[2], ang[0], ang[1], ang[2]))
    }

    /// Forward dynamics: q̈ for leg forces `f`, N.
    pub fn forward(
        &self,
        pose: &Pose,
        rate: &PoseRate,
        leg_forces_n: &Vector6<f64>,
    ) -> Result<PoseRate, DynamicsError> {
        let legs = Legs::new(&self.geometry, pose);
        self.forward_with_legs(&legs, pose, rate, leg_forces_n)
    }

    /// Forward dynamics: q̈ for motor shaft torques τ (N·m), f = K τ.
    pub fn forward_motor(
        &self,
        pose: &Pose,
        rate: &PoseRate,
        motor_torques_n_m: &Vector6<f64>,
    ) -> Result<PoseRate, DynamicsError> {
        self.forward(pose, rate, &(motor_torques_n_m * self.motor_rad_per_leg_m))
    }

    /// Inverse dynamics: the leg forces (N) that give pose acceleration `accel` at
    /// (`pose`, `rate`).
    pub fn inverse(
        &self,
        pose: &Pose,
        rate: &PoseRate,
        accel: &PoseRate,
    ) -> Result<Vector6<f64>, DynamicsError> {
        let legs = Legs::new(&self.geometry, pose);
        let twist = twist_from_pose_rate(pose, rate);
        let (m, h) = self.twist_terms(&legs, &twist);
        let e = euler_rate_matrix(pose[4], pose[5]);
        let bias = euler_rate_bias(pose[4], pose[5], &rate.fixed_rows::<3>(3).into_owned());
        let w_dot = e * accel.fixed_rows::<3>(3) + bias;
        let acc = Vector6::new(accel[0], accel[1], accel[2], w_dot[0], w_dot[1], w_dot[2]);
        let wrench = m * acc + h;
        // Jp⁻ᵀ f = wrench.
        legs.inverse_jacobian()
            .transpose()
            .lu()
            .solve(&wrench)
            .ok_or(DynamicsError::Singular)
    }

    /// Inverse dynamics: the motor shaft torques (N·m) for `accel`, τ = f / K.
    pub fn inverse_motor(
        &self,
        pose: &Pose,
        rate: &PoseRate,
        accel: &PoseRate,
    ) -> Result<Vector6<f64>, DynamicsError> {
        Ok(self.inverse(pose, rate, accel)? / self.motor_rad_per_leg_m)
    }

    /// Kinetic energy of platform, leg parts and rotors, J, summed body by body (not from
    /// the mass matrix, so the two can check each other).
    pub fn kinetic_energy_j(&self, pose: &Pose, rate: &PoseRate) -> f64 {
        let legs = Legs::new(&self.geometry, pose);
        let twist = twist_from_pose_rate(pose, rate);
        let v = twist.fixed_rows::<3>(0).into_owned();
        let w = twist.fixed_rows::<3>(3).into_owned();
        let iw = legs.rotation * self.platform_inertia_kg_m2 * legs.rotation.transpose();
        let mut t = 0.5 * self.platform_mass_kg * v.norm_squared() + 0.5 * w.dot(&(iw * w));
        for i in 0..6 {
            let a = legs.units[i];
            let l = legs.lengths_m[i];
            let sdot = v + w.cross(&legs.arms_m[i]);
            let ldot = a.dot(&sdot);
            let adot = (sdot - a * ldot) / l;
            let va = sdot - adot * self.actuating_com_m;
            let vb = adot * self.rotating_com_m;
            t += 0.5 * self.actuating_mass_kg * va.norm_squared()
                + 0.5 * self.rotating_mass_kg * vb.norm_squared()
                + 0.5 * self.leg_inertia_kg_m2 * adot.norm_squared()
                + 0.5 * self.rotor_reflected_kg * ldot * ldot;
        }
        t
    }

    /// Gravitational potential energy, zero with every centre of mass in the base joint
    /// plane, J.
    pub fn potential_energy_j(&self, pose: &Pose) -> f64 {
        let legs = Legs::new(&self.geometry, pose);
        let mut mz = self.platform_mass_kg * self.geometry.origin_m(pose)[2];
        for i in 0..6 {
            let az = legs.units[i][2];
            mz += self.actuating_mass_kg * (legs.upper_joints_m[i][2] - self.actuating_com_m * az)
                + self.rotating_mass_kg * self.rotating_com_m * az;
        }
        self.gravity_m_s2 * mz
    }

    /// Kinetic + potential energy, J.
    pub fn energy_j(&self, pose: &Pose, rate: &PoseRate) -> f64 {
        self.kinetic_energy_j(pose, rate) + self.potential_energy_j(pose)
    }
}

/// T(q) = diag(I, E): twist = T · pose rate.
pub fn pose_to_twist_matrix(pose: &Pose) -> Matrix6<f64> {
    let mut t = Matrix6::identity();
    t.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&euler_rate_matrix(pose[4], pose[5]));
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stewart::params::LeaderRig;

    #[test]
    fn rank_one_form_equals_the_leg_blocks() {
        let dy = LeaderDynamics::new(&LeaderRig::paper());
        // A spread of poses and twists through the workspace (deterministic).
        let mut worst = 0.0f64;
        for k in 0..200 {
            let f = |j: usize| ((k * 7 + j * 13) as f64 * 0.618_034).fract() * 2.0 - 1.0;
            let pose = Pose::new(
                0.03 * f(0),
                0.03 * f(1),
                0.02 * f(2),
                0.15 * f(3),
                0.15 * f(4),
                0.2 * f(5),
            );
            let twist = Twist::new(0.1 * f(6), 0.1 * f(7), 0.1 * f(8), f(9), f(10), f(11));
            let legs = Legs::new(dy.geometry(), &pose);
            let (m1, h1) = dy.twist_terms(&legs, &twist);
            let (m0, h0) = dy.twist_terms_by_blocks(&legs, &twist);
            let dm = (m1 - m0).abs().max() / m0.abs().max();
            let dh = (h1 - h0).abs().max() / h0.abs().max();
            assert!(
                dm < 1e-13 && dh < 1e-13,
                "pose {pose:?}: ΔM {dm:e}, Δh {dh:e}"
            );
            assert_eq!(m1, m1.transpose(), "M_tw stays exactly symmetric");
            worst = worst.max(dm);
        }
        println!("largest relative difference of M_tw: {worst:e}");
    }
}
