//! Joint-space mapping (paper eq. 59): `δθs = K δLp`, K diagonal. Leg i of the leader
//! drives joint i of the follower:
//!
//! `θs,i = θrest,i + K_i (L_i − L0,i)`
//!
//! with L0 the legs at the leader's neutral pose and θrest the follower's rest pose. K
//! comes from the ranges (the paper: "the maximum possible variations of each actuator's
//! length … and respective variations of the joint-angles"): the leg's travel over the
//! whole leader workspace maps onto the joint span allowed around the rest pose. The
//! neutral leg length is not centred in its travel, so K_i is the largest gain that keeps
//! both ends of the travel inside the span.

use nalgebra::Vector6;
use serde::Serialize;
use tether_models::stewart::{Geometry, Legs, Pose, Workspace};

/// The diagonal mapping between leader legs and follower joints.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct JointMap {
    /// Gains K_i, rad/m.
    pub k_rad_per_m: [f64; 6],
    /// Leg lengths at the leader's neutral pose, m.
    pub leg_neutral_m: [f64; 6],
    /// Follower rest pose, rad.
    pub joint_rest_rad: [f64; 6],
}

/// Range of each leg's length over the leader's workspace.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LegTravel {
    /// Shortest, m.
    pub min_m: [f64; 6],
    /// Longest, m.
    pub max_m: [f64; 6],
}

/// The legs' travel over the workspace box: every corner of the six-dimensional box plus
/// its axis extremes (the extremes of a leg length over a box lie on its boundary; corners
/// and face centres cover them to within the curvature of IK over ±20°, which a test checks
/// against random interior samples).
pub fn leg_travel(geometry: &Geometry, workspace: &Workspace) -> LegTravel {
    let mut min_m = [f64::INFINITY; 6];
    let mut max_m = [f64::NEG_INFINITY; 6];
    let h = workspace.half_widths;
    let mut visit = |pose: &Pose| {
        let legs = Legs::new(geometry, pose);
        for i in 0..6 {
            min_m[i] = min_m[i].min(legs.lengths_m[i]);
            max_m[i] = max_m[i].max(legs.lengths_m[i]);
        }
    };
    for corner in 0..64u32 {
        let pose = Vector6::from_fn(|i, _| if corner >> i & 1 == 1 { h[i] } else { -h[i] });
        visit(&pose);
    }
    for i in 0..6 {
        for s in [-1.0, 1.0] {
            let mut pose = Pose::zeros();
            pose[i] = s * h[i];
            visit(&pose);
        }
    }
    LegTravel { min_m, max_m }
}

impl JointMap {
    /// K from the legs' travel and the follower's allowed span `[rest − below, rest + above]`
    /// per joint (rad, both ≥ 0), with `sign` ±1 per joint to choose the direction.
    pub fn from_ranges(
        travel: &LegTravel,
        leg_neutral_m: [f64; 6],
        joint_rest_rad: [f64; 6],
        span_below_rad: [f64; 6],
        span_above_rad: [f64; 6],
        sign: [f64; 6],
    ) -> Self {
        let mut k = [0.0; 6];
        for i in 0..6 {
            let up = travel.max_m[i] - leg_neutral_m[i];
            let down = leg_neutral_m[i] - travel.min_m[i];
            let (room_up, room_down) = if sign[i] >= 0.0 {
                (span_above_rad[i], span_below_rad[i])
            } else {
                (span_below_rad[i], span_above_rad[i])
            };
            let gain = (room_up / up.max(1e-9)).min(room_down / down.max(1e-9));
            k[i] = gain * if sign[i] >= 0.0 { 1.0 } else { -1.0 };
        }
        JointMap {
            k_rad_per_m: k,
            leg_neutral_m,
            joint_rest_rad,
        }
    }

    /// Follower joints for leader legs.
    pub fn joints_for_legs(&self, legs_m: &Vector6<f64>) -> Vector6<f64> {
        Vector6::from_fn(|i, _| {
            self.joint_rest_rad[i] + self.k_rad_per_m[i] * (legs_m[i] - self.leg_neutral_m[i])
        })
    }

    /// Follower joint rates for leg speeds.
    pub fn joint_rates_for_leg_speeds(&self, leg_speeds_m_s: &Vector6<f64>) -> Vector6<f64> {
        Vector6::from_fn(|i, _| self.k_rad_per_m[i] * leg_speeds_m_s[i])
    }

    /// Leader legs for follower joints (the inverse map).
    pub fn legs_for_joints(&self, joints_rad: &Vector6<f64>) -> Vector6<f64> {
        Vector6::from_fn(|i, _| {
            self.leg_neutral_m[i] + (joints_rad[i] - self.joint_rest_rad[i]) / self.k_rad_per_m[i]
        })
    }

    /// K⁻¹ as a diagonal, m/rad.
    pub fn k_inverse(&self) -> Vector6<f64> {
        Vector6::from_fn(|i, _| 1.0 / self.k_rad_per_m[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tether_models::stewart::LeaderRig;

    fn rig() -> (Geometry, Workspace) {
        let r = LeaderRig::paper();
        (Geometry::new(&r.geometry), Workspace::new(&r.workspace))
    }

    #[test]
    fn travel_covers_random_poses_in_the_workspace() {
        let (g, w) = rig();
        let t = leg_travel(&g, &w);
        let mut seed = 12345u64;
        let mut uniform = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        for _ in 0..2000 {
            let pose = Vector6::from_fn(|i, _| uniform() * w.half_widths[i]);
            let legs = Legs::new(&g, &pose);
            for i in 0..6 {
                assert!(
                    legs.lengths_m[i] >= t.min_m[i] - 1e-9
                        && legs.lengths_m[i] <= t.max_m[i] + 1e-9
                );
            }
        }
    }

    #[test]
    fn the_travel_maps_inside_the_span_and_neutral_maps_to_rest() {
        let (g, w) = rig();
        let t = leg_travel(&g, &w);
        let l0 = Legs::new(&g, &Pose::zeros()).lengths_m;
        let l0: [f64; 6] = l0.into();
        let rest = [0.0, 0.8, -2.6, 0.0, -1.0, 0.0];
        let span = [0.5; 6];
        let m = JointMap::from_ranges(&t, l0, rest, span, span, [1.0, -1.0, 1.0, 1.0, -1.0, 1.0]);
        let q0 = m.joints_for_legs(&Vector6::from(l0));
        for i in 0..6 {
            assert!((q0[i] - rest[i]).abs() < 1e-12);
        }
        let lo = m.joints_for_legs(&Vector6::from(t.min_m));
        let hi = m.joints_for_legs(&Vector6::from(t.max_m));
        for i in 0..6 {
            for q in [lo[i], hi[i]] {
                assert!(
                    q >= rest[i] - 0.5 - 1e-9 && q <= rest[i] + 0.5 + 1e-9,
                    "joint {i}: {q}"
                );
            }
            // Tight on one side at least.
            let reach = (lo[i] - rest[i]).abs().max((hi[i] - rest[i]).abs());
            assert!((reach - 0.5).abs() < 1e-9);
        }
        // Round trip.
        let legs = Vector6::new(0.25, 0.24, 0.26, 0.25, 0.23, 0.27);
        let back = m.legs_for_joints(&m.joints_for_legs(&legs));
        assert!((back - legs).norm() < 1e-12);
    }
}
