//! The integrated teleoperation controller (paper Section IV-D, Fig. 5 and 6), one cycle
//! at a time, sans I/O: feedback in, set points out.
//!
//! **Phase 1, record** (Fig. 6): the leader follows trajectory (80) in its task space
//! (through its inverse kinematics); the follower's joints follow the leader's *measured*
//! legs through K (eq. 59); the follower's actual task-space pose and twist are recorded.
//!
//! **Phase 2, track**: the recording is the desired follower trajectory. Its twist goes
//! through S = Jp K⁻¹ Js* (eq. 79) into a leader twist, integrated into the leader's
//! commanded pose; the leader follows through IK, the follower through K as before. The
//! desired and actual follower twists are compared (Fig. 7).
//!
//! Improvement over the paper, off by setting `clik_gain_per_s = 0`: integrating S·δXs
//! open loop lets DLS damping and integration error accumulate into drift. The controller
//! adds the task-space error between the desired follower pose and the pose the commanded
//! leader implies (closed-loop inverse kinematics), `δXs + Kc·e·h`, which keeps the
//! commanded chain on the recorded path while DLS still bounds the speeds near
//! singularities.

use nalgebra::{Matrix3, Rotation3, Vector3, Vector6};
use serde::Serialize;
use tether_models::puma::{Damping, DhChain};
use tether_models::stewart::geometry::pose_rate_from_twist;
use tether_models::stewart::{paper_trajectory, Geometry, Legs, Pose, Workspace};

use super::joint_map::JointMap;
use super::task_map::{task_map, TaskMapError};

/// What the controller needs to know about both rigs.
#[derive(Clone, Debug)]
pub struct TeleopModel {
    /// Leader geometry (IK, Jacobians).
    pub leader_geometry: Geometry,
    /// Leader task-space box.
    pub leader_workspace: Workspace,
    /// Follower task chain (the plant's frames with the tool).
    pub follower_chain: DhChain,
    /// K.
    pub joint_map: JointMap,
    /// λ policy for Js*.
    pub damping: Damping,
    /// Closed-loop gain on the task-space error in phase 2, 1/s (0: the paper's open loop).
    pub clik_gain_per_s: f64,
    /// Phase 2 commands the leader toward the recording this many cycles ahead: the
    /// known delay from a leader command to the follower's measured motion (one SYNC to
    /// apply, one period of interpolation, the same again for the follower), so that the
    /// follower meets each recorded sample on time. 0 disables.
    pub lookahead_cycles: usize,
}

/// Measured state of both rigs at one SYNC.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Feedback {
    /// Leader leg lengths, m.
    pub leader_legs_m: Vector6<f64>,
    /// Leader leg speeds, m/s.
    pub leader_leg_speeds_m_s: Vector6<f64>,
    /// Follower joint angles, rad.
    pub follower_q_rad: Vector6<f64>,
    /// Follower joint rates, rad/s.
    pub follower_qd_rad_s: Vector6<f64>,
}

/// What both rigs are told to do next.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Setpoints {
    /// Leader leg lengths, m.
    pub leader_legs_m: Vector6<f64>,
    /// Leader leg speed feed-forward, m/s.
    pub leader_leg_speeds_m_s: Vector6<f64>,
    /// Follower joint angles, rad.
    pub follower_q_rad: Vector6<f64>,
    /// Follower joint rate feed-forward, rad/s.
    pub follower_qd_rad_s: Vector6<f64>,
}

/// One cycle's account, for telemetry and Fig. 7.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct CycleRecord {
    /// Phase time, s.
    pub t_s: f64,
    /// Leader commanded pose (x, y, z m; φ, θ, ψ rad), relative to neutral.
    pub leader_pose: [f64; 6],
    /// Desired follower task vector (x, y, z m; α, β, γ rad).
    pub follower_task_desired: [f64; 6],
    /// Actual follower task vector.
    pub follower_task_actual: [f64; 6],
    /// Desired follower twist (v m/s; ω rad/s).
    pub follower_twist_desired: [f64; 6],
    /// Actual follower twist Js(q)·q̇.
    pub follower_twist_actual: [f64; 6],
    /// λ used for Js* this cycle (phase 2).
    pub lambda: f64,
    /// |det Js| at the commanded follower configuration, m³.
    pub manipulability: f64,
}

/// A recorded follower trajectory: the desired input of phase 2.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Recording {
    /// Cycle period, s.
    pub period_s: f64,
    /// Task vectors per cycle.
    pub task: Vec<Vector6<f64>>,
    /// Twists per cycle.
    pub twist: Vec<Vector6<f64>>,
    /// Tool rotations per cycle (task vectors' angles are for display; the error uses these).
    pub rotation: Vec<Matrix3<f64>>,
}

/// Which phase a controller runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Phase {
    /// Leader on trajectory (80), follower through K, follower recorded.
    Record,
    /// Recording as desired follower trajectory through S.
    Track,
}

/// The controller could not produce set points.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum TeleopError {
    /// S could not be formed.
    #[error(transparent)]
    TaskMap(#[from] TaskMapError),
    /// The commanded leader pose reached Euler-angle gimbal lock.
    #[error("the commanded leader pose reached gimbal lock (pitch ±90°)")]
    GimbalLock,
    /// Phase 2 ran past the end of the recording.
    #[error("phase 2 needs a recording at least as long as the run ({cycles} cycles recorded)")]
    RecordingTooShort {
        /// Cycles in the recording.
        cycles: usize,
    },
}

/// The controller state.
#[derive(Clone, Debug)]
pub struct Teleop {
    model: TeleopModel,
    phase: Phase,
    period_s: f64,
    cycle: usize,
    leader_pose: Pose,
    recording: Recording,
    /// Cycles in which the commanded leader pose left the workspace box.
    pub workspace_violations: u64,
}

impl Teleop {
    /// Phase 1: record, starting at the neutral pose.
    pub fn record(model: TeleopModel, period_s: f64) -> Self {
        Teleop {
            model,
            phase: Phase::Record,
            period_s,
            cycle: 0,
            leader_pose: Pose::zeros(),
            recording: Recording {
                period_s,
                ..Recording::default()
            },
            workspace_violations: 0,
        }
    }

    /// Phase 2: track `recording`, starting at the neutral pose.
    pub fn track(model: TeleopModel, recording: Recording) -> Self {
        Teleop {
            period_s: recording.period_s,
            model,
            phase: Phase::Track,
            cycle: 0,
            leader_pose: Pose::zeros(),
            recording,
            workspace_violations: 0,
        }
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The model.
    pub fn model(&self) -> &TeleopModel {
        &self.model
    }

    /// Hand over what phase 1 recorded.
    pub fn into_recording(self) -> Recording {
        self.recording
    }

    /// Set points for the rest pose (before the run, between phases).
    pub fn rest_setpoints(&self) -> Setpoints {
        let legs = Legs::new(&self.model.leader_geometry, &Pose::zeros()).lengths_m;
        Setpoints {
            leader_legs_m: legs,
            follower_q_rad: self.model.joint_map.joints_for_legs(&legs),
            ..Setpoints::default()
        }
    }

    /// One cycle: feedback of this SYNC in, set points for the next out.
    pub fn step(&mut self, fb: &Feedback) -> Result<(Setpoints, CycleRecord), TeleopError> {
        let t = self.cycle as f64 * self.period_s;
        let m = &self.model;
        let (actual_task, actual_rot, actual_twist) = self.follower_actual(fb);
        let mut rec = CycleRecord {
            t_s: t,
            follower_task_actual: actual_task.into(),
            follower_twist_actual: actual_twist.into(),
            ..CycleRecord::default()
        };

        // Leader: the commanded pose and the twist it moves with.
        let leader_twist = match self.phase {
            Phase::Record => {
                // The command for the next SYNC: where (80) is one period on.
                let (pose, rate, _) = paper_trajectory(t + self.period_s);
                self.leader_pose = pose;
                tether_models::stewart::geometry::twist_from_pose_rate(&pose, &rate)
            }
            Phase::Track => {
                // This step moves the commanded leader from recording sample `i` (where the
                // previous step aimed) to sample `j`; past the end it holds the last one.
                let last = self.recording.task.len().saturating_sub(1);
                let want = self.cycle + 1 + m.lookahead_cycles;
                let (i, j) = if want > last {
                    (last, last)
                } else {
                    (want - 1, want)
                };
                let (Some(xs_d), Some(r_d), Some(v_i), Some(v_j)) = (
                    self.recording.task.get(i),
                    self.recording.rotation.get(i),
                    self.recording.twist.get(i),
                    self.recording.twist.get(j),
                ) else {
                    return Err(TeleopError::RecordingTooShort {
                        cycles: self.recording.task.len(),
                    });
                };
                // Mid-step twist (trapezoidal), zero when holding.
                let v_d = if i == j {
                    Vector6::zeros()
                } else {
                    (v_i + v_j) * 0.5
                };
                let legs = Legs::new(&m.leader_geometry, &self.leader_pose);
                let q_cmd = m.joint_map.joints_for_legs(&legs.lengths_m);
                let js = m.follower_chain.jacobian(&q_cmd);
                let tm = task_map(&legs, &js, &m.joint_map, &m.damping)?;
                let tool = m.follower_chain.tool_pose(&q_cmd);
                let e = task_error(
                    xs_d,
                    r_d,
                    &tool.translation.vector,
                    tool.rotation.to_rotation_matrix().matrix(),
                );
                let twist = tm.s * (v_d + e * m.clik_gain_per_s);
                let rate = pose_rate_from_twist(&self.leader_pose, &twist)
                    .ok_or(TeleopError::GimbalLock)?;
                self.leader_pose += rate * self.period_s;
                rec.lambda = tm.lambda;
                rec.manipulability = tm.manipulability;
                if let (Some(x), Some(v)) = (
                    self.recording.task.get(self.cycle),
                    self.recording.twist.get(self.cycle),
                ) {
                    rec.follower_task_desired = (*x).into();
                    rec.follower_twist_desired = (*v).into();
                }
                twist
            }
        };
        if !m.leader_workspace.contains(&self.leader_pose) {
            self.workspace_violations += 1;
        }
        rec.leader_pose = self.leader_pose.into();
        let legs = Legs::new(&m.leader_geometry, &self.leader_pose);
        let sp = Setpoints {
            leader_legs_m: legs.lengths_m,
            leader_leg_speeds_m_s: legs.inverse_jacobian() * leader_twist,
            // Teleoperation proper: the follower follows the leader's measured legs.
            follower_q_rad: m.joint_map.joints_for_legs(&fb.leader_legs_m),
            follower_qd_rad_s: m
                .joint_map
                .joint_rates_for_leg_speeds(&fb.leader_leg_speeds_m_s),
        };

        if self.phase == Phase::Record {
            self.recording.task.push(actual_task);
            self.recording.twist.push(actual_twist);
            self.recording.rotation.push(actual_rot);
            rec.follower_task_desired = actual_task.into();
            rec.follower_twist_desired = actual_twist.into();
        }
        self.cycle += 1;
        Ok((sp, rec))
    }

    fn follower_actual(&self, fb: &Feedback) -> (Vector6<f64>, Matrix3<f64>, Vector6<f64>) {
        let chain = &self.model.follower_chain;
        let tool = chain.tool_pose(&fb.follower_q_rad);
        let rot = *tool.rotation.to_rotation_matrix().matrix();
        let task = chain.task_vector(&fb.follower_q_rad);
        let twist = chain.jacobian(&fb.follower_q_rad) * fb.follower_qd_rad_s;
        (task, rot, twist)
    }
}

/// Task-space error `[p_d − p; log(R_d Rᵀ)]` (position m, rotation vector rad), in the base
/// frame like the twists.
pub fn task_error(
    xs_d: &Vector6<f64>,
    r_d: &Matrix3<f64>,
    p: &Vector3<f64>,
    r: &Matrix3<f64>,
) -> Vector6<f64> {
    let dp = xs_d.fixed_rows::<3>(0) - p;
    let dr = Rotation3::from_matrix_unchecked(r_d * r.transpose()).scaled_axis();
    Vector6::new(dp[0], dp[1], dp[2], dr[0], dr[1], dr[2])
}
