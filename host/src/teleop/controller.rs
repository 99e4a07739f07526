//! The integrated teleoperation controller (paper Section IV-D, Fig. 5 and 6), one cycle
//! at a time, sans I/O: feedback in, set points out.
//!
//! **Phase 1, record** (Fig. 6): the leader follows trajectory (80), or one read from a
//! file ([`LeaderTrajectory`]), in its task space (through its inverse kinematics); the follower's joints follow the leader's *measured*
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
//!
//! The leader's workspace box holds whatever the input: a commanded pose outside it (a
//! recording that asks for more than the box, a trajectory's interpolation) is saturated
//! per coordinate onto the box, its rate on those coordinates zeroed, and the cycle counted
//! (`workspace_violations`). In phase 2 a cycle whose corrected command would leave the box
//! drops the correction (anti-windup: the other coordinates do not chase an error the box
//! keeps), the correction acts on at most a few millimetres of error, and the leader twist
//! is scaled so that no leg is commanded much beyond its no-load speed.

use nalgebra::{Matrix3, Rotation3, Vector3, Vector6};
use serde::Serialize;
use tether_models::puma::{Damping, DhChain};
use tether_models::stewart::geometry::{pose_rate_from_twist, twist_from_pose_rate};
use tether_models::stewart::{Geometry, Legs, Pose, PoseRate, Workspace};

use super::joint_map::JointMap;
use super::task_map::{task_map, TaskMapError};
use super::trajectory::LeaderTrajectory;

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
    /// What the leader follows in phase 1.
    pub trajectory: LeaderTrajectory,
    /// The fastest phase 2 may command a leader leg, m/s (about the legs' no-load speed).
    pub leader_max_leg_speed_m_s: f64,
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
    /// Leader on its trajectory ((80) or a file), follower through K, follower recorded.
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
    /// Cycles in which the commanded leader pose would have left the workspace box (and
    /// was kept in it).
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
        let (actual_task, actual_rot, actual_twist, manipulability) = self.follower_actual(fb);
        let mut rec = CycleRecord {
            t_s: t,
            follower_task_actual: actual_task.into(),
            follower_twist_actual: actual_twist.into(),
            // Where the follower is; phase 2 records the value its λ was computed from.
            manipulability,
            ..CycleRecord::default()
        };

        // Leader: the commanded pose and the twist it moves with.
        let leader_twist = match self.phase {
            Phase::Record => {
                // The command for the next SYNC: where the trajectory is one period on.
                let (mut pose, mut rate) = m.trajectory.sample(t + self.period_s);
                if clamp_to_box(&m.leader_workspace, &mut pose, &mut rate) {
                    self.workspace_violations += 1;
                }
                self.leader_pose = pose;
                twist_from_pose_rate(&pose, &rate)
            }
            Phase::Track => {
                if self.cycle == 0 {
                    // Bumpless start: from where the leader is, not from the recording's
                    // start pose (see `start_pose`).
                    self.leader_pose = start_pose(m, &fb.leader_legs_m);
                }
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
                // No leg is asked to move faster than it can: a large task error (after a
                // saturation) or a recording faster than the rig scales the twist down.
                let bounded = |twist: Vector6<f64>| {
                    let fastest = legs.leg_speeds(&twist).amax();
                    if fastest > m.leader_max_leg_speed_m_s {
                        twist * (m.leader_max_leg_speed_m_s / fastest)
                    } else {
                        twist
                    }
                };
                let from = self.leader_pose;
                let advance = |twist: &Vector6<f64>| {
                    pose_rate_from_twist(&from, twist)
                        .map(|rate| (from + rate * self.period_s, rate))
                        .ok_or(TeleopError::GimbalLock)
                };
                let mut twist = bounded(tm.s * (v_d + saturated(e) * m.clik_gain_per_s));
                let (mut pose, mut rate) = advance(&twist)?;
                let leaves = !m.leader_workspace.contains(&pose);
                if leaves {
                    // Anti-windup: the error the box leaves cannot shrink, so the other
                    // coordinates do not chase it; this cycle follows the recorded twist.
                    twist = bounded(tm.s * v_d);
                    (pose, rate) = advance(&twist)?;
                }
                // Saturated, the integration stops at the box's face (no wind-up outside).
                let clamped = clamp_to_box(&m.leader_workspace, &mut pose, &mut rate);
                self.leader_pose = pose;
                rec.lambda = tm.lambda;
                rec.manipulability = tm.manipulability;
                if let (Some(x), Some(v)) = (
                    self.recording.task.get(self.cycle),
                    self.recording.twist.get(self.cycle),
                ) {
                    rec.follower_task_desired = (*x).into();
                    rec.follower_twist_desired = (*v).into();
                }
                if leaves {
                    self.workspace_violations += 1;
                }
                if clamped {
                    twist_from_pose_rate(&self.leader_pose, &rate)
                } else {
                    twist
                }
            }
        };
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

    /// The follower's task-space position, tool rotation, twist and manipulability
    /// √det(Js Jsᵀ) at the measured joints.
    fn follower_actual(&self, fb: &Feedback) -> (Vector6<f64>, Matrix3<f64>, Vector6<f64>, f64) {
        let chain = &self.model.follower_chain;
        let tool = chain.tool_pose(&fb.follower_q_rad);
        let rot = *tool.rotation.to_rotation_matrix().matrix();
        let task = chain.task_vector(&fb.follower_q_rad);
        let js = chain.jacobian(&fb.follower_q_rad);
        let twist = js * fb.follower_qd_rad_s;
        (task, rot, twist, tether_models::puma::manipulability(&js))
    }
}

/// Where a track phase starts its commanded leader: the pose of the measured legs
/// (forward kinematics, warm-started at neutral), kept in the box; neutral if the legs
/// name no pose.
///
/// The recording starts at neutral, but the previous phase need not have left the leader
/// there: a track phase ends holding the recording's last sample, a fraction of a
/// millimetre off neutral in lock-step and more when real-time cycles came late or were
/// skipped (the follower recorded further behind). Restarting the integration at neutral
/// then commanded that distance in one SYNC (0.28 mm in the lock-step demo, three top-speed
/// steps; 0.9–1.2 mm measured under load, refused by the leader's `max_step` of 1 mm).
/// From the measured pose the first set point differs from the previous phase's last one
/// by the following error only, and the closed-loop correction (bounded error, bounded leg
/// speed) carries the leader onto the recorded path within the first second, which the
/// tracking figures leave out. With the correction off (`clik_gain_per_s = 0`) the phase
/// keeps the offset, as the paper's open loop keeps any.
fn start_pose(m: &TeleopModel, legs_m: &Vector6<f64>) -> Pose {
    let opts = tether_models::stewart::FkOptions::default();
    match tether_models::stewart::kinematics::solve_pose(
        &m.leader_geometry,
        legs_m,
        &Pose::zeros(),
        &opts,
    ) {
        Ok((mut pose, _)) => {
            let mut rate = PoseRate::zeros();
            clamp_to_box(&m.leader_workspace, &mut pose, &mut rate);
            pose
        }
        Err(_) => Pose::zeros(),
    }
}

/// Largest position error the closed-loop correction acts on, m. It corrects drift (the
/// demo's error stays below 0.14 mm); an error larger than this is one the leader cannot
/// remove (a recording beyond the box), and acting on all of it would wind up.
pub const CLIK_MAX_ERROR_M: f64 = 2e-3;
/// Largest rotation error the correction acts on, rad (the demo's stays below 0.42 mrad).
pub const CLIK_MAX_ERROR_RAD: f64 = 0.02;

/// The task error with its position and rotation parts each limited in length to
/// [`CLIK_MAX_ERROR_M`] and [`CLIK_MAX_ERROR_RAD`], direction kept.
fn saturated(e: Vector6<f64>) -> Vector6<f64> {
    let scale = |n: f64, max: f64| if n > max { max / n } else { 1.0 };
    let p = scale(e.fixed_rows::<3>(0).norm(), CLIK_MAX_ERROR_M);
    let r = scale(e.fixed_rows::<3>(3).norm(), CLIK_MAX_ERROR_RAD);
    if p == 1.0 && r == 1.0 {
        return e;
    }
    Vector6::new(e[0] * p, e[1] * p, e[2] * p, e[3] * r, e[4] * r, e[5] * r)
}

/// Saturate `pose` onto the box per coordinate and zero `rate` on every coordinate
/// saturated; whether any was. A pose inside is left bit for bit as it was.
fn clamp_to_box(ws: &Workspace, pose: &mut Pose, rate: &mut PoseRate) -> bool {
    let mut clamped = false;
    for i in 0..6 {
        let h = ws.half_widths[i];
        if !(-h..=h).contains(&pose[i]) {
            // NaN stays NaN and is caught downstream by the axis' own limits.
            pose[i] = pose[i].clamp(-h, h);
            rate[i] = 0.0;
            clamped = true;
        }
    }
    clamped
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teleop::joint_map::leg_travel;
    use crate::teleop::setup::{build_model, TeleopSettings};
    use crate::teleop::trajectory::{FileTrajectory, TrajectoryLimits};
    use std::sync::Arc;
    use tether_models::puma::FollowerRig;
    use tether_models::stewart::LeaderRig;

    const PERIOD_S: f64 = 0.002;

    fn model() -> TeleopModel {
        build_model(
            &LeaderRig::paper(),
            &FollowerRig::standard(),
            &TeleopSettings::default(),
        )
    }

    /// Ideal rigs: every axis is where it was commanded two cycles ago. The leader legs
    /// each cycle commands, after `cycles` cycles.
    fn run(teleop: &mut Teleop, cycles: usize) -> Vec<Setpoints> {
        let rest = teleop.rest_setpoints();
        let mut sent = vec![rest, rest];
        for _ in 0..cycles {
            let s = &sent[sent.len() - 2];
            let fb = Feedback {
                leader_legs_m: s.leader_legs_m,
                leader_leg_speeds_m_s: s.leader_leg_speeds_m_s,
                follower_q_rad: s.follower_q_rad,
                follower_qd_rad_s: s.follower_qd_rad_s,
            };
            sent.push(teleop.step(&fb).unwrap().0);
        }
        sent.split_off(2)
    }

    #[test]
    fn a_recording_that_leaves_the_box_never_commands_legs_beyond_the_boxs_travel() {
        let m = model();
        let mut record = Teleop::record(m.clone(), PERIOD_S);
        run(&mut record, 2500);
        assert_eq!(record.workspace_violations, 0, "eq. 80 lies inside the box");
        // The recorded follower path drifts 0.1 m sideways: the leader is asked far out
        // of its box along x.
        let mut desired = record.into_recording();
        let n = desired.task.len() as f64;
        for (k, x) in desired.task.iter_mut().enumerate() {
            x[0] += 0.1 * k as f64 / n;
        }
        let mut track = Teleop::track(m.clone(), desired);
        let sent = run(&mut track, 2500);
        let travel = leg_travel(&m.leader_geometry, &m.leader_workspace);
        for sp in &sent {
            for i in 0..6 {
                let l = sp.leader_legs_m[i];
                assert!(
                    travel.min_m[i] - 1e-9 <= l && l <= travel.max_m[i] + 1e-9,
                    "leg {i}: {l} outside {}..{}",
                    travel.min_m[i],
                    travel.max_m[i]
                );
            }
        }
        assert!(
            track.workspace_violations > 1000,
            "clamped and counted: {}",
            track.workspace_violations
        );
        // Anti-windup and the speed bound: the legs are never asked for more than the
        // bound (to 2 %: it is applied at the cycle's starting pose).
        let fastest = sent
            .iter()
            .map(|s| s.leader_leg_speeds_m_s.amax())
            .fold(0.0, f64::max);
        eprintln!("fastest leg feed-forward {fastest:.4} m/s");
        assert!(fastest <= m.leader_max_leg_speed_m_s * 1.02, "{fastest}");
    }

    #[test]
    fn a_track_phase_starts_where_the_leader_is_and_closes_on_the_recording() {
        let m = model();
        let mut record = Teleop::record(m.clone(), PERIOD_S);
        run(&mut record, 2500);
        let recording = record.into_recording();
        // The leader was left 2 mm and 10 mrad off neutral (a previous phase that ended
        // behind its recording): more than a max_step of 1 mm of leg from the neutral
        // legs, so restarting at neutral would be refused.
        let off = Pose::new(2e-3, 0.0, 0.0, 0.0, 0.0, 10e-3);
        let legs_off = Legs::new(&m.leader_geometry, &off).lengths_m;
        let neutral = Legs::new(&m.leader_geometry, &Pose::zeros()).lengths_m;
        assert!(
            (legs_off - neutral).amax() > 1e-3,
            "{}",
            (legs_off - neutral).amax()
        );
        let mut track = Teleop::track(m.clone(), recording.clone());
        let held = Setpoints {
            leader_legs_m: legs_off,
            follower_q_rad: m.joint_map.joints_for_legs(&legs_off),
            ..Setpoints::default()
        };
        let mut sent = vec![held, held];
        for _ in 0..1000 {
            let s = &sent[sent.len() - 2];
            let fb = Feedback {
                leader_legs_m: s.leader_legs_m,
                leader_leg_speeds_m_s: s.leader_leg_speeds_m_s,
                follower_q_rad: s.follower_q_rad,
                follower_qd_rad_s: s.follower_qd_rad_s,
            };
            sent.push(track.step(&fb).unwrap().0);
        }
        // No set point moves a leg further than the bounded leg speed allows in a cycle
        // (2 % over: the bound is applied at the cycle's starting pose), the first
        // included.
        let top_step_m = m.leader_max_leg_speed_m_s * PERIOD_S * 1.02;
        for (k, w) in sent.windows(2).enumerate() {
            let step = (w[1].leader_legs_m - w[0].leader_legs_m).amax();
            assert!(step <= top_step_m, "cycle {k}: {step} m > {top_step_m} m");
        }
        // After the first second (what the tracking figures evaluate) the commanded
        // follower is back on the recording, as from a neutral start.
        let error_at = |k: usize| {
            let q = m.joint_map.joints_for_legs(&sent[k + 2].leader_legs_m);
            let tool = m.follower_chain.tool_pose(&q);
            let i = k + 1 + m.lookahead_cycles;
            let e = task_error(
                &recording.task[i],
                &recording.rotation[i],
                &tool.translation.vector,
                tool.rotation.to_rotation_matrix().matrix(),
            );
            (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm())
        };
        // It starts off the path (m, rad) and is on it within half a second.
        let (p0, r0) = error_at(0);
        assert!(p0 > 2e-3 && r0 > 1e-2, "{p0} {r0}");
        for k in 250..900 {
            let (p, r) = error_at(k);
            assert!(p < 2e-5 && r < 5e-5, "cycle {k}: {p} m, {r} rad");
        }
    }

    #[test]
    fn the_correction_acts_on_a_bounded_error() {
        let small = Vector6::new(1e-4, -2e-4, 3e-5, 1e-3, 0.0, -4e-4);
        assert_eq!(saturated(small), small);
        let big = Vector6::new(0.03, 0.04, 0.0, 0.0, 0.0, 0.001);
        let s = saturated(big);
        assert!((s.fixed_rows::<3>(0).norm() - CLIK_MAX_ERROR_M).abs() < 1e-15);
        assert!((s[0] / s[1] - 0.75).abs() < 1e-12, "direction kept");
        assert_eq!(s.fixed_rows::<3>(3), big.fixed_rows::<3>(3));
    }

    #[test]
    fn inside_the_box_nothing_is_clamped() {
        let ws = model().leader_workspace;
        let mut pose = ws.half_widths * 0.999;
        let mut rate = PoseRate::repeat(1.0);
        let (p0, r0) = (pose, rate);
        assert!(!clamp_to_box(&ws, &mut pose, &mut rate));
        assert_eq!((pose, rate), (p0, r0));
        let mut pose = Pose::new(0.03, 0.0, -0.5, 0.0, 0.0, 0.0);
        assert!(clamp_to_box(&ws, &mut pose, &mut rate));
        assert_eq!(pose[0], ws.half_widths[0]);
        assert_eq!(pose[2], -ws.half_widths[2]);
        assert_eq!(rate, PoseRate::new(0.0, 1.0, 0.0, 1.0, 1.0, 1.0));
    }

    #[test]
    fn phase_1_follows_a_file_trajectory() {
        let mut m = model();
        let text = "t_s,x_m,y_m,z_m,phi_rad,theta_rad,psi_rad\n0,0,0,0,0,0,0\n1,0.01,0,0,0,0,0.1\n2,0.01,0,0,0,0,0.1\n3,0,0,0,0,0,0\n";
        let limits = TrajectoryLimits {
            workspace: m.leader_workspace,
            geometry: m.leader_geometry,
            max_leg_speed_m_s: 0.04,
        };
        let f = Arc::new(FileTrajectory::parse(text, "t.csv", &limits).unwrap());
        m.trajectory = LeaderTrajectory::File(f.clone());
        let mut record = Teleop::record(m.clone(), PERIOD_S);
        let sent = run(&mut record, 2000);
        // Cycle k commands the pose one period after its own time.
        for (k, sp) in sent.iter().enumerate() {
            let (pose, _) = f.sample(k as f64 * PERIOD_S + PERIOD_S);
            let legs = Legs::new(&m.leader_geometry, &pose).lengths_m;
            assert_eq!(sp.leader_legs_m, legs, "cycle {k}");
        }
        // After its end the file holds its last pose at rest.
        let last = sent.last().unwrap();
        assert_eq!(last.leader_leg_speeds_m_s, Vector6::zeros());
        assert_eq!(record.workspace_violations, 0);
    }
}
