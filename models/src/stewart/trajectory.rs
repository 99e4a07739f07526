//! The paper's test trajectory for the leader (eq. 80), relative to the neutral pose.

use super::geometry::{Pose, PoseRate};

/// Amplitudes of eq. 80: x, y, z in m; φ, θ, ψ in deg (5°, 5°, 15°).
pub const PAPER_AMPLITUDES: [f64; 6] = [0.015, 0.015, 0.012, 5.0, 5.0, 15.0];
/// Frequency of eq. 80, Hz.
pub const PAPER_FREQUENCY_HZ: f64 = 0.2;

/// Eq. 80 at time `t_s`: every coordinate `Aₖ sin(2π·0.2·t)`, returned as
/// (pose, pose rate, pose acceleration); angles in rad, their rates are Euler-angle rates.
pub fn paper_trajectory(t_s: f64) -> (Pose, PoseRate, PoseRate) {
    let w = 2.0 * std::f64::consts::PI * PAPER_FREQUENCY_HZ;
    let (s, c) = crate::math::sin_cos(w * t_s);
    let d = std::f64::consts::PI / 180.0;
    let amp = Pose::from_fn(|i, _| {
        if i < 3 {
            PAPER_AMPLITUDES[i]
        } else {
            PAPER_AMPLITUDES[i] * d
        }
    });
    (amp * s, amp * (w * c), amp * (-w * w * s))
}
