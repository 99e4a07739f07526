//! The SYNC-paced experiment loop over two rigs, generic over the HAL: it never knows
//! whether the axes are real drives or simulated ones.
//!
//! Each cycle: read both rigs' feedback (from the last SYNC), let the controller compute,
//! stage the commands, run one bus cycle on both rigs concurrently. Before phase 1 every
//! axis is walked to Operation enabled while holding its position; after the run every axis
//! is disabled, on every exit path the caller sees.
//!
//! What stops a phase (each a [`RunError`] naming the rig and axis): an axis whose sample
//! fails (stale or lost feedback: the drive stopped answering), an axis in fault (an EMCY,
//! the drive's own protection), a refused set point (a limit), a failed bus cycle (a dead
//! simulator, bus-off), a controller error, an interrupt, and — with
//! [`OverrunPolicy::Stop`] — a cycle that started a whole SYNC period late or more. After
//! any of them the caller brings both rigs to rest with [`stop_safely`]: quick stop on
//! every axis of both rigs, wait for standstill, then disable.

use core::fmt::Display;

use nalgebra::Vector6;
use serde::Serialize;
use tether_hal::axis::{Command, DriveState, Encoder, ErrorType, MotorDrive};
use tether_hal::cycle::{ControlCycle, CycleReport};
use tether_hal::Instant;

mod stop;

pub use stop::{stop_safely, SafeStop, REST_LINEAR_M_S, REST_ROTARY_RAD_S, SAFE_STOP_S};

use crate::report::metrics::SpeedSeries;
use crate::teleop::{CycleRecord, Feedback, Phase, Setpoints, Teleop, TeleopError, TeleopModel};

/// Where the position loops run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum LoopPlacement {
    /// The paper's cascade in the drives (CSP): the host sends positions.
    Drive,
    /// Position loops on the host (P + velocity feed-forward), drives in CSV: for
    /// commercial drives without a lag compensator.
    Host {
        /// Leader position gain, 1/s.
        leader_kp_per_s: f64,
        /// Follower position gain, 1/s.
        follower_kp_per_s: f64,
    },
}

/// The experiment's timing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunPlan {
    /// SYNC period, s.
    pub period_s: f64,
    /// Duration of each phase, s.
    pub phase_duration_s: f64,
    /// How many cycles enabling may take before it is an error.
    pub enable_timeout_cycles: usize,
    /// Where the position loops run.
    pub placement: LoopPlacement,
}

/// A failure of the run, naming the rig and axis when there is one.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// An axis refused a command or reported an error.
    #[error("{rig} axis {axis}: {detail}")]
    Axis {
        /// `leader` or `follower`.
        rig: &'static str,
        /// Axis index 0–5.
        axis: usize,
        /// The axis' error.
        detail: String,
    },
    /// A bus cycle failed.
    #[error("{rig} bus cycle {cycle}: {detail}")]
    Cycle {
        /// `leader` or `follower`.
        rig: &'static str,
        /// Cycle number.
        cycle: u64,
        /// The group's error.
        detail: String,
    },
    /// An axis went to fault.
    #[error("{rig} axis {axis} faulted: {cause:?} (cycle {cycle})")]
    Fault {
        /// `leader` or `follower`.
        rig: &'static str,
        /// Axis index.
        axis: usize,
        /// The fault.
        cause: tether_hal::axis::FaultCause,
        /// Cycle number.
        cycle: u64,
    },
    /// The drives did not all reach Operation enabled in time.
    #[error("{rig} axis {axis} did not reach Operation enabled within {cycles} cycles (state {state:?})")]
    EnableTimeout {
        /// `leader` or `follower`.
        rig: &'static str,
        /// Axis index.
        axis: usize,
        /// Cycles waited.
        cycles: usize,
        /// State it was in.
        state: DriveState,
    },
    /// The controller failed.
    #[error(transparent)]
    Teleop(#[from] TeleopError),
    /// A cycle started a whole SYNC period late or more and the policy says stop.
    #[error(
        "{rig} bus cycle {cycle} started {late_ms:.1} ms late ({missed} SYNC period(s) \
         missed): control-loop overrun, policy `stop`"
    )]
    Overrun {
        /// `leader` or `follower`.
        rig: &'static str,
        /// Cycle number.
        cycle: u64,
        /// Time since the previous cycle's SYNC beyond one period, ms.
        late_ms: f64,
        /// Whole periods without a SYNC.
        missed: u64,
    },
    /// The run was interrupted (Ctrl-C, SIGTERM).
    #[error("interrupted")]
    Interrupted,
}

impl RunError {
    /// The rig and axis the error is about, when it is about one.
    pub fn axis(&self) -> Option<(&'static str, usize)> {
        match self {
            RunError::Axis { rig, axis, .. }
            | RunError::Fault { rig, axis, .. }
            | RunError::EnableTimeout { rig, axis, .. } => Some((rig, *axis)),
            _ => None,
        }
    }

    /// The rig the error is about, when it is about one.
    pub fn rig(&self) -> Option<&'static str> {
        match self {
            RunError::Cycle { rig, .. } | RunError::Overrun { rig, .. } => Some(rig),
            e => e.axis().map(|(r, _)| r),
        }
    }
}

/// What the loop does when a cycle starts a whole SYNC period late or more (the
/// controller, the host stack or the machine overran the period; real-time pacing only:
/// in lock-step time waits for the loop).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OverrunPolicy {
    /// Count it and go on at the next SYNC period still ahead (the drives hold their last
    /// target meanwhile; the skipped periods are counted by the rig).
    #[default]
    Skip,
    /// Stop the run ([`RunError::Overrun`]).
    Stop,
}

impl core::str::FromStr for OverrunPolicy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "skip" => Ok(OverrunPolicy::Skip),
            "stop" => Ok(OverrunPolicy::Stop),
            _ => Err(format!("`{s}`: expected `skip` or `stop`")),
        }
    }
}

/// A cycle that started late.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Overrun {
    /// `leader` or `follower`.
    pub rig: &'static str,
    /// Cycle number (of the phase).
    pub cycle: u64,
    /// SYNC-to-SYNC time beyond one period, s.
    pub late_s: f64,
    /// Whole periods without a SYNC.
    pub missed: u64,
}

/// The overrun in `report`, if its SYNC came at least 1.5 periods after `previous`.
fn overrun_of(
    rig: &'static str,
    cycle: u64,
    previous: Option<Instant>,
    report: &CycleReport,
    period_s: f64,
) -> Option<Overrun> {
    let gap_s = (report.sync_time - previous?).as_secs_f64();
    (gap_s > 1.5 * period_s).then(|| Overrun {
        rig,
        cycle,
        late_s: gap_s - period_s,
        missed: ((gap_s / period_s).round() as u64).saturating_sub(1),
    })
}

/// What the loop reports per cycle to whoever records and shows progress. The loop takes
/// it as `dyn Observer + Send`, so that the loop can run as a task of its own (the demo
/// spawns it: a spawned task is polled in turn with the simulators, where the runtime's
/// `block_on` future waits for a whole round of them).
pub trait Observer {
    /// One cycle done.
    fn cycle(
        &mut self,
        phase: Phase,
        fb: &Feedback,
        sp: &Setpoints,
        rec: &CycleRecord,
        status: &AxisCurrents,
    );
    /// Whether to stop now (interrupt).
    fn should_stop(&self) -> bool {
        false
    }
    /// A cycle started late; the answer says whether to go on. Counted either way.
    fn on_overrun(&mut self, _overrun: &Overrun) -> OverrunPolicy {
        OverrunPolicy::Skip
    }
}

/// Motor currents of all axes at the last SYNC, A.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AxisCurrents {
    /// Leader.
    pub leader_a: [f64; 6],
    /// Follower.
    pub follower_a: [f64; 6],
}

/// What an experiment produced.
#[derive(Clone, Debug, Default)]
pub struct Experiment {
    /// Phase 2: desired vs actual follower twist per cycle (Fig. 7).
    pub speeds: SpeedSeries,
    /// Cycles run (both phases, enabling included).
    pub cycles: u64,
    /// Cycles in which the commanded leader pose left the workspace box.
    pub workspace_violations: u64,
    /// Largest |current| seen per rig, A.
    pub peak_current_a: (f64, f64),
    /// Cycles in which some axis sent no feedback (rig: leader, follower).
    pub missing_feedback_cycles: (u64, u64),
    /// Cycles that started a whole SYNC period late or more (both rigs counted).
    pub overruns: u64,
}

struct Pair<'a, L, F> {
    leader: &'a mut L,
    follower: &'a mut F,
    cycles: u64,
    missing: (u64, u64),
    last_sync: (Option<Instant>, Option<Instant>),
}

impl<'a, L, F> Pair<'a, L, F> {
    fn new(leader: &'a mut L, follower: &'a mut F) -> Self {
        Pair {
            leader,
            follower,
            cycles: 0,
            missing: (0, 0),
            last_sync: (None, None),
        }
    }
}

fn axis_err<E: Display>(rig: &'static str, axis: usize) -> impl FnOnce(E) -> RunError {
    move |e| RunError::Axis {
        rig,
        axis,
        detail: e.to_string(),
    }
}

/// Positions, velocities and currents of a rig's six axes.
type RigRead = ([f64; 6], [f64; 6], [f64; 6]);

fn read<G: ControlCycle>(g: &mut G, rig: &'static str) -> Result<RigRead, RunError>
where
    <G::Axis as ErrorType>::Error: Display,
{
    let (mut p, mut v, mut i) = ([0.0; 6], [0.0; 6], [0.0; 6]);
    for (k, a) in g.axes().iter().enumerate().take(6) {
        let s = a.sample().map_err(axis_err(rig, k))?;
        p[k] = s.position;
        v[k] = s.velocity;
        i[k] = a.status().current_a;
    }
    Ok((p, v, i))
}

fn check_faults<G: ControlCycle>(g: &mut G, rig: &'static str, cycle: u64) -> Result<(), RunError> {
    for (axis, a) in g.axes().iter().enumerate() {
        if let DriveState::Fault(cause) = a.status().state {
            return Err(RunError::Fault {
                rig,
                axis,
                cause,
                cycle,
            });
        }
    }
    Ok(())
}

fn stage<G: ControlCycle>(
    g: &mut G,
    rig: &'static str,
    pos: &Vector6<f64>,
    vel: &Vector6<f64>,
    actual: &[f64; 6],
    placement: LoopPlacement,
    kp: f64,
) -> Result<(), RunError>
where
    <G::Axis as ErrorType>::Error: Display,
{
    for (k, a) in g.axes().iter_mut().enumerate().take(6) {
        let cmd = match placement {
            LoopPlacement::Drive => Command::Position {
                position: pos[k],
                velocity_ff: vel[k],
            },
            LoopPlacement::Host { .. } => Command::Velocity(vel[k] + kp * (pos[k] - actual[k])),
        };
        a.set_command(cmd).map_err(axis_err(rig, k))?;
    }
    Ok(())
}

impl<L: ControlCycle, F: ControlCycle> Pair<'_, L, F>
where
    L::Error: Display,
    F::Error: Display,
{
    /// One bus cycle on both rigs; the overruns it showed, if any.
    async fn cycle(&mut self, period_s: f64) -> Result<[Option<Overrun>; 2], RunError> {
        let c = self.cycles;
        // Leader first, every cycle: a rotating order (join!'s default) put each rig's SYNC
        // first and second in turn, ±35 µs of jitter in real time for nothing.
        let (l, f) = tokio::join!(biased; self.leader.cycle(), self.follower.cycle());
        let l = l.map_err(|e| RunError::Cycle {
            rig: "leader",
            cycle: c,
            detail: e.to_string(),
        })?;
        let f = f.map_err(|e| RunError::Cycle {
            rig: "follower",
            cycle: c,
            detail: e.to_string(),
        })?;
        self.missing.0 += u64::from(l.missing_feedback != 0);
        self.missing.1 += u64::from(f.missing_feedback != 0);
        let late = [
            overrun_of("leader", c, self.last_sync.0, &l, period_s),
            overrun_of("follower", c, self.last_sync.1, &f, period_s),
        ];
        self.last_sync = (Some(l.sync_time), Some(f.sync_time));
        self.cycles += 1;
        Ok(late)
    }
}

/// Walk every axis of both rigs to Operation enabled, holding where it is.
pub async fn enable_all<L: ControlCycle, F: ControlCycle>(
    leader: &mut L,
    follower: &mut F,
    plan: &RunPlan,
) -> Result<u64, RunError>
where
    <L::Axis as ErrorType>::Error: Display,
    <F::Axis as ErrorType>::Error: Display,
    L::Error: Display,
    F::Error: Display,
{
    let mut pair = Pair::new(leader, follower);
    pair.cycle(plan.period_s).await?; // first feedback
    for k in 0..6 {
        pair.leader.axes()[k]
            .enable()
            .map_err(axis_err("leader", k))?;
        pair.follower.axes()[k]
            .enable()
            .map_err(axis_err("follower", k))?;
    }
    for n in 0..plan.enable_timeout_cycles {
        let (lp, _, _) = read(pair.leader, "leader")?;
        let (fp, _, _) = read(pair.follower, "follower")?;
        let hold = |p: [f64; 6]| Vector6::from(p);
        stage(
            pair.leader,
            "leader",
            &hold(lp),
            &Vector6::zeros(),
            &lp,
            plan.placement,
            0.0,
        )?;
        stage(
            pair.follower,
            "follower",
            &hold(fp),
            &Vector6::zeros(),
            &fp,
            plan.placement,
            0.0,
        )?;
        pair.cycle(plan.period_s).await?;
        let all = |states: Vec<DriveState>| states.iter().all(|s| *s == DriveState::Enabled);
        let ls: Vec<_> = pair
            .leader
            .axes()
            .iter()
            .map(|a| a.status().state)
            .collect();
        let fs: Vec<_> = pair
            .follower
            .axes()
            .iter()
            .map(|a| a.status().state)
            .collect();
        if all(ls.clone()) && all(fs.clone()) {
            return Ok(pair.cycles);
        }
        if n + 1 == plan.enable_timeout_cycles {
            for (rig, states) in [("leader", ls), ("follower", fs)] {
                if let Some((axis, state)) = states
                    .iter()
                    .enumerate()
                    .find(|(_, s)| **s != DriveState::Enabled)
                {
                    return Err(RunError::EnableTimeout {
                        rig,
                        axis,
                        cycles: plan.enable_timeout_cycles,
                        state: *state,
                    });
                }
            }
        }
        check_faults(pair.leader, "leader", pair.cycles)?;
        check_faults(pair.follower, "follower", pair.cycles)?;
    }
    Ok(pair.cycles)
}

/// Run both phases of the paper's experiment. The axes must be enabled
/// ([`enable_all`]); they are left enabled, holding the last set point.
pub async fn run_experiment<L: ControlCycle, F: ControlCycle>(
    leader: &mut L,
    follower: &mut F,
    model: TeleopModel,
    plan: &RunPlan,
    observer: &mut (dyn Observer + Send),
) -> Result<Experiment, RunError>
where
    <L::Axis as ErrorType>::Error: Display,
    <F::Axis as ErrorType>::Error: Display,
    L::Error: Display,
    F::Error: Display,
{
    let mut record = Teleop::record(model.clone(), plan.period_s);
    let first = run_phase(leader, follower, &mut record, plan, observer).await?;
    let mut track = Teleop::track(model, record.into_recording());
    let mut second = run_phase(leader, follower, &mut track, plan, observer).await?;
    second.cycles += first.cycles;
    second.workspace_violations += first.workspace_violations;
    second.peak_current_a.0 = second.peak_current_a.0.max(first.peak_current_a.0);
    second.peak_current_a.1 = second.peak_current_a.1.max(first.peak_current_a.1);
    second.missing_feedback_cycles.0 += first.missing_feedback_cycles.0;
    second.missing_feedback_cycles.1 += first.missing_feedback_cycles.1;
    second.overruns += first.overruns;
    Ok(second)
}

/// Run one phase of `plan.phase_duration_s` with `teleop` (record or track). In the track
/// phase the result's `speeds` hold Fig. 7's desired and actual twists.
pub async fn run_phase<L: ControlCycle, F: ControlCycle>(
    leader: &mut L,
    follower: &mut F,
    teleop: &mut Teleop,
    plan: &RunPlan,
    observer: &mut (dyn Observer + Send),
) -> Result<Experiment, RunError>
where
    <L::Axis as ErrorType>::Error: Display,
    <F::Axis as ErrorType>::Error: Display,
    L::Error: Display,
    F::Error: Display,
{
    let mut pair = Pair::new(leader, follower);
    let n = (plan.phase_duration_s / plan.period_s).round() as usize;
    let (leader_kp, follower_kp) = match plan.placement {
        LoopPlacement::Drive => (0.0, 0.0),
        LoopPlacement::Host {
            leader_kp_per_s,
            follower_kp_per_s,
        } => (leader_kp_per_s, follower_kp_per_s),
    };
    let phase = teleop.phase();
    let mut out = Experiment::default();
    for _ in 0..n {
        if observer.should_stop() {
            return Err(RunError::Interrupted);
        }
        let (lp, lv, li) = read(pair.leader, "leader")?;
        let (fp, fv, fi) = read(pair.follower, "follower")?;
        check_faults(pair.leader, "leader", pair.cycles)?;
        check_faults(pair.follower, "follower", pair.cycles)?;
        let fb = Feedback {
            leader_legs_m: lp.into(),
            leader_leg_speeds_m_s: lv.into(),
            follower_q_rad: fp.into(),
            follower_qd_rad_s: fv.into(),
        };
        let (sp, rec) = teleop.step(&fb)?;
        stage(
            pair.leader,
            "leader",
            &sp.leader_legs_m,
            &sp.leader_leg_speeds_m_s,
            &lp,
            plan.placement,
            leader_kp,
        )?;
        stage(
            pair.follower,
            "follower",
            &sp.follower_q_rad,
            &sp.follower_qd_rad_s,
            &fp,
            plan.placement,
            follower_kp,
        )?;
        let currents = AxisCurrents {
            leader_a: li,
            follower_a: fi,
        };
        out.peak_current_a.0 = li.iter().fold(out.peak_current_a.0, |m, x| m.max(x.abs()));
        out.peak_current_a.1 = fi.iter().fold(out.peak_current_a.1, |m, x| m.max(x.abs()));
        observer.cycle(phase, &fb, &sp, &rec, &currents);
        if phase == Phase::Track {
            out.speeds.push(
                rec.t_s,
                rec.follower_twist_desired,
                rec.follower_twist_actual,
            );
        }
        for o in pair.cycle(plan.period_s).await?.into_iter().flatten() {
            out.overruns += 1;
            if observer.on_overrun(&o) == OverrunPolicy::Stop {
                return Err(RunError::Overrun {
                    rig: o.rig,
                    cycle: o.cycle,
                    late_ms: o.late_s * 1e3,
                    missed: o.missed,
                });
            }
        }
    }
    out.workspace_violations = teleop.workspace_violations;
    out.cycles = pair.cycles;
    out.missing_feedback_cycles = pair.missing;
    Ok(out)
}

/// Disable every axis and run one cycle so the command goes out (best effort: used on
/// every exit path, so it reports nothing).
pub async fn disable_all<L: ControlCycle, F: ControlCycle>(leader: &mut L, follower: &mut F) {
    for a in leader.axes() {
        let _ = a.disable();
    }
    for a in follower.axes() {
        let _ = a.disable();
    }
    let _ = tokio::join!(leader.cycle(), follower.cycle());
}
