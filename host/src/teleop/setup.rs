//! Building the controller from rig descriptions and teleoperation settings (TOML).

use serde::{Deserialize, Serialize};
use tether_models::puma::{Damping, FollowerRig};
use tether_models::stewart::{Geometry, LeaderRig, Legs, Pose, Workspace};

use super::controller::TeleopModel;
use super::joint_map::{leg_travel, JointMap};
use super::trajectory::LeaderTrajectory;

/// How λ is chosen, as written in a settings file.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum DampingSettings {
    /// One λ everywhere.
    Fixed {
        /// λ (in the Jacobian rows' units).
        lambda: f64,
    },
    /// λ² = λmax²(1 − (w/w0)²) below w0, else 0 (damping only near singularities).
    Manipulability {
        /// λ at w = 0.
        lambda_max: f64,
        /// Manipulability where damping starts, m³.
        w0_m3: f64,
    },
}

impl DampingSettings {
    /// The models' damping law.
    pub fn damping(&self) -> Damping {
        match *self {
            DampingSettings::Fixed { lambda } => Damping::Fixed { lambda },
            DampingSettings::Manipulability { lambda_max, w0_m3 } => Damping::Manipulability {
                lambda_max,
                w0: w0_m3,
            },
        }
    }

    /// A short name for tables and file names.
    pub fn label(&self) -> String {
        match self {
            DampingSettings::Fixed { lambda } => format!("fixed λ={lambda}"),
            DampingSettings::Manipulability { lambda_max, w0_m3 } => {
                format!("adaptive λmax={lambda_max} w0={w0_m3}")
            }
        }
    }
}

/// Teleoperation settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeleopSettings {
    /// Joint span the leader's full leg travel may use below the rest pose, deg per joint.
    pub joint_span_below_deg: [f64; 6],
    /// Joint span above the rest pose, deg per joint.
    pub joint_span_above_deg: [f64; 6],
    /// Direction of each leg → joint coupling (+1 or −1).
    pub direction: [f64; 6],
    /// λ policy.
    pub damping: DampingSettings,
    /// Task-space error gain of phase 2, 1/s (0: the paper's open-loop integration).
    pub clik_gain_per_s: f64,
    /// Lookahead of phase 2 in cycles (the command-to-follower delay).
    pub lookahead_cycles: usize,
    /// What the leader follows in phase 1. Not read from `[teleop]`: the run
    /// configuration loads it from `run.trajectory` (default: eq. 80).
    #[serde(skip)]
    pub trajectory: LeaderTrajectory,
}

impl Default for TeleopSettings {
    /// ±30° around the rest pose on every joint: with the rig's rest pose (0, 45, −150, 0,
    /// −60, 0)° this keeps the wrist ≥ 30° from θ5 = 0 and the elbow ≥ 27° from stretched.
    fn default() -> Self {
        TeleopSettings {
            joint_span_below_deg: [30.0; 6],
            joint_span_above_deg: [30.0; 6],
            direction: [1.0; 6],
            damping: DampingSettings::Manipulability {
                lambda_max: 0.05,
                w0_m3: 0.02,
            },
            clik_gain_per_s: 20.0,
            // Command → leader measured 2 cycles, → follower measured 2 more, minus the one
            // cycle the leader is already commanded ahead (tests/teleop_ideal_axes.rs).
            lookahead_cycles: 3,
            trajectory: LeaderTrajectory::Paper,
        }
    }
}

/// The controller's model for these rigs and settings.
pub fn build_model(leader: &LeaderRig, follower: &FollowerRig, s: &TeleopSettings) -> TeleopModel {
    let geometry = Geometry::new(&leader.geometry);
    let workspace = Workspace::new(&leader.workspace);
    let travel = leg_travel(&geometry, &workspace);
    let neutral: [f64; 6] = Legs::new(&geometry, &Pose::zeros()).lengths_m.into();
    let rad = |d: [f64; 6]| d.map(f64::to_radians);
    let joint_map = JointMap::from_ranges(
        &travel,
        neutral,
        follower.rest_pose_rad().into(),
        rad(s.joint_span_below_deg),
        rad(s.joint_span_above_deg),
        s.direction,
    );
    TeleopModel {
        leader_geometry: geometry,
        leader_workspace: workspace,
        follower_chain: follower.task_chain(),
        joint_map,
        damping: s.damping.damping(),
        clik_gain_per_s: s.clik_gain_per_s,
        lookahead_cycles: s.lookahead_cycles,
        trajectory: s.trajectory.clone(),
        leader_max_leg_speed_m_s: LEG_SPEED_HEADROOM * leader_no_load_leg_speed_m_s(leader),
    }
}

/// Phase 2 commands leader legs up to this multiple of their no-load speed: a few cycles
/// above it are absorbed by the drives' lag (the demo's phase 2 starts at 1.01×), a
/// sustained demand beyond it cannot be followed (a following-error fault).
pub const LEG_SPEED_HEADROOM: f64 = 1.1;

/// The fastest a leader leg can move: its motor's no-load speed at the supply voltage
/// (back-EMF equal to the supply), through belt and screw, m/s. 0.0406 m/s on the paper's
/// rig at 24 V; trajectory (80) needs up to 0.034 m/s.
pub fn leader_no_load_leg_speed_m_s(leader: &LeaderRig) -> f64 {
    leader.supply_v / leader.motor.back_emf_v_s_per_rad * leader.leg_m_per_motor_rad()
}
