//! Task-space mapping (paper eqs. 71–79): a follower task-space motion δXs is turned into
//! the leader's task space by `δXp = S δXs` with
//!
//! `S = Jp · K⁻¹ · Js*`,  `Js* = (JsᵀJs + λ²I)⁻¹ Jsᵀ` (eq. 79).
//!
//! Jp is the leader's forward Jacobian (leg speeds → platform twist), K the joint map, Js
//! the follower's geometric Jacobian. Js* is the damped-least-squares inverse: exact away
//! from singularities when λ = 0, bounded near them when λ > 0. Both twists are
//! `[v; ω]` in their base frames.

use nalgebra::{Matrix6, Vector6};
use tether_models::puma::{Damping, DlsError};
use tether_models::stewart::Legs;

use super::joint_map::JointMap;

/// S and what went into it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TaskMap {
    /// The 6×6 mapping: leader twist = S · follower twist.
    pub s: Matrix6<f64>,
    /// The damping used, λ.
    pub lambda: f64,
    /// Manipulability |det Js| of the follower configuration, m³.
    pub manipulability: f64,
}

/// Why S could not be formed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum TaskMapError {
    /// The leader's Jp⁻¹ is singular at this pose.
    #[error("the leader is at a singular pose: Jp⁻¹ cannot be inverted")]
    LeaderSingular,
    /// Js is singular and λ = 0.
    #[error("the follower Jacobian is singular and λ = 0: use damping")]
    FollowerSingular,
}

impl From<DlsError> for TaskMapError {
    fn from(_: DlsError) -> Self {
        TaskMapError::FollowerSingular
    }
}

/// Form S at a leader pose (its `legs`) and a follower Jacobian `js`.
pub fn task_map(
    legs: &Legs,
    js: &Matrix6<f64>,
    map: &JointMap,
    damping: &Damping,
) -> Result<TaskMap, TaskMapError> {
    let jp = legs.jacobian().ok_or(TaskMapError::LeaderSingular)?;
    let lambda = damping.lambda(js);
    let js_star = tether_models::puma::dls_inverse(js, lambda)?;
    let k_inv = Matrix6::from_diagonal(&map.k_inverse());
    Ok(TaskMap {
        s: jp * k_inv * js_star,
        lambda,
        manipulability: tether_models::puma::manipulability(js),
    })
}

/// Apply S to a follower twist.
pub fn leader_twist(map: &TaskMap, follower_twist: &Vector6<f64>) -> Vector6<f64> {
    map.s * follower_twist
}

#[cfg(test)]
mod tests {
    use super::*;
    use tether_models::puma::FollowerRig;
    use tether_models::stewart::{Geometry, LeaderRig, Pose};

    #[test]
    fn undamped_s_inverts_the_forward_chain_exactly() {
        // Js K Jp⁻¹ S = I when λ = 0 (eq. 73): mapping a follower twist to the leader and
        // back through the joint spaces returns it.
        let leader = LeaderRig::paper();
        let g = Geometry::new(&leader.geometry);
        let pose = Pose::new(0.005, -0.003, 0.004, 0.02, -0.03, 0.1);
        let legs = Legs::new(&g, &pose);
        let follower = FollowerRig::standard();
        let chain = follower.task_chain();
        let q = follower.rest_pose_rad();
        let js = chain.jacobian(&q);
        let l0: [f64; 6] = Legs::new(&g, &Pose::zeros()).lengths_m.into();
        let map = JointMap {
            k_rad_per_m: [8.0, -7.0, 9.0, 12.0, -10.0, 11.0],
            leg_neutral_m: l0,
            joint_rest_rad: q.into(),
        };
        let tm = task_map(&legs, &js, &map, &Damping::Fixed { lambda: 0.0 }).unwrap();
        let xs = Vector6::new(0.01, -0.02, 0.015, 0.1, -0.05, 0.2);
        let xp = leader_twist(&tm, &xs);
        let leg_speeds = legs.inverse_jacobian() * xp;
        let qd = map.joint_rates_for_leg_speeds(&leg_speeds);
        let back = js * qd;
        assert!((back - xs).norm() < 1e-9 * xs.norm(), "{back} vs {xs}");
        assert_eq!(tm.lambda, 0.0);
    }

    #[test]
    fn damping_shrinks_the_mapped_motion() {
        let leader = LeaderRig::paper();
        let g = Geometry::new(&leader.geometry);
        let legs = Legs::new(&g, &Pose::zeros());
        let follower = FollowerRig::standard();
        let js = follower.task_chain().jacobian(&follower.rest_pose_rad());
        let l0: [f64; 6] = legs.lengths_m.into();
        let map = JointMap {
            k_rad_per_m: [8.0; 6],
            leg_neutral_m: l0,
            joint_rest_rad: follower.rest_pose_rad().into(),
        };
        let xs = Vector6::new(0.01, 0.0, 0.0, 0.0, 0.0, 0.1);
        let exact = leader_twist(
            &task_map(&legs, &js, &map, &Damping::Fixed { lambda: 0.0 }).unwrap(),
            &xs,
        );
        let damped = leader_twist(
            &task_map(&legs, &js, &map, &Damping::Fixed { lambda: 0.2 }).unwrap(),
            &xs,
        );
        assert!(damped.norm() < exact.norm());
    }
}
