//! The in-process demo's simulators and bus logs: how each rig's stepped simulator runs, a
//! candump log per bus, and what a simulator leaves when it ends (normally, with an error,
//! or by a panic).

use std::path::Path;
use std::sync::{Arc, Mutex};

use anyhow::anyhow;
use serde::Serialize;
use tether_firmware_sim::sim::config::FaultPlan;
use tether_firmware_sim::sim::limits::LimitReport;
use tether_firmware_sim::sim::lockstep::{Events, LockStepOptions};
use tether_firmware_sim::sim::rig::SimRig;
use tether_firmware_sim::sim::runner::RunnerStats;
use tether_firmware_sim::sim::stepped::{FrameTap, SteppedOutcome};
use tether_host::telemetry::{push_candump_line, RecordStats, Recorder};
use tether_models::plant::Plant;

use crate::outcome::SimSummary;

/// Peak figures of a simulated rig, for metrics.json.
#[derive(Clone, Debug, Serialize)]
pub struct SimFigures {
    /// Physics steps.
    pub steps: u64,
    /// Steps with some voltage clipped to the supply.
    pub voltage_clipped_steps: u64,
    /// Steps with some axis on a hard stop.
    pub hard_stop_steps: u64,
    /// Largest |current|, A.
    pub peak_current_a: f64,
    /// Largest |terminal voltage|, V.
    pub peak_voltage_v: f64,
    /// Largest |motor speed|, rad/s.
    pub peak_motor_speed_rad_s: f64,
    /// The same, rpm.
    pub peak_motor_speed_rpm: f64,
    /// Frames the simulator took.
    pub frames_in: u64,
    /// Frames its drives sent.
    pub frames_out: u64,
    /// SYNC frames handled.
    pub syncs: u64,
    /// Each axis' time at its drive's limits and above its motor's ratings, and what
    /// was reached, in words.
    pub limits: LimitReport,
}

/// A rig's peak figures and limit report, with its simulator's traffic.
pub fn figures<P: Plant>(sim: &SimRig<P>, runner: &RunnerStats) -> SimFigures {
    let rig = &sim.stats();
    SimFigures {
        steps: rig.steps,
        voltage_clipped_steps: rig.voltage_clipped_steps,
        hard_stop_steps: rig.hard_stop_steps,
        peak_current_a: rig.peak_current_a,
        peak_voltage_v: rig.peak_voltage_v,
        peak_motor_speed_rad_s: rig.peak_motor_speed_rad_s,
        peak_motor_speed_rpm: rig.peak_motor_speed_rad_s * 60.0 / std::f64::consts::TAU,
        frames_in: runner.frames_in,
        frames_out: runner.frames_out,
        syncs: runner.syncs,
        limits: LimitReport::of(sim),
    }
}

/// Where a test asks the demo to panic a worker (`--inject-panic`): the simulator of a
/// rig, at a simulated time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PanicAt {
    /// `true`: the leader's simulator; `false`: the follower's.
    pub leader: bool,
    /// Simulated time, s.
    pub at_s: f64,
}

impl std::str::FromStr for PanicAt {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("`{s}`: expected `leader-sim@SECONDS` or `follower-sim@SECONDS`");
        let (who, at) = s.split_once('@').ok_or_else(bad)?;
        let leader = match who {
            "leader-sim" => true,
            "follower-sim" => false,
            _ => return Err(bad()),
        };
        let at_s = at
            .parse::<f64>()
            .ok()
            .filter(|t| t.is_finite() && *t >= 0.0);
        Ok(PanicAt {
            leader,
            at_s: at_s.ok_or_else(bad)?,
        })
    }
}

/// How a rig's in-process simulator runs: lock-step, what the physics queues sent at the
/// next SYNC (the frames then depend on the frames received alone), and the sim file's
/// frame loss.
pub fn lock_step_options(faults: &FaultPlan) -> LockStepOptions {
    LockStepOptions {
        events: Events::AtNextSync,
        fallback_period: None,
        drop_rate: faults.drop_rate,
        drop_seed: faults.drop_seed,
    }
}

fn log_frame(rec: &mut Recorder, iface: &str, rx: &tether_drivers::Received) {
    use tether_hal::can::Frame as _;
    let f = &rx.frame;
    let id = match f.id() {
        tether_hal::can::Id::Standard(s) => u32::from(s.as_raw()),
        tether_hal::can::Id::Extended(e) => e.as_raw(),
    };
    let fd = matches!(f, tether_drivers::CanAnyFrame::Fd(_)).then_some(0);
    rec.record_with(|line| {
        push_candump_line(
            line,
            rx.timestamp.as_secs_f64(),
            iface,
            id,
            f.is_extended(),
            f.data(),
            fd,
        )
    });
}

/// A bus log in candump format, written as the frames go by ([`BusLog::tap`]).
pub struct BusLog {
    recorder: Arc<Mutex<Recorder>>,
    iface: &'static str,
}

fn lock(m: &Mutex<Recorder>) -> std::sync::MutexGuard<'_, Recorder> {
    // A panic while a line was recorded leaves the recorder as it was between two lines.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl BusLog {
    /// Create (truncate) `path`; lines name the interface `iface`.
    pub fn create(path: &Path, iface: &'static str) -> anyhow::Result<Self> {
        let rec = Recorder::create(path, &[], 1 << 18).map_err(|e| anyhow!("{e}"))?;
        Ok(BusLog {
            recorder: Arc::new(Mutex::new(rec)),
            iface,
        })
    }

    /// What the bus calls for every frame.
    pub fn tap(&self) -> FrameTap {
        let (rec, iface) = (self.recorder.clone(), self.iface);
        Box::new(move |rx| log_frame(&mut lock(&rec), iface, rx))
    }

    /// Flush and close the file: its lines and drops.
    pub fn finish(&self) -> Result<RecordStats, String> {
        lock(&self.recorder).finish().map_err(|e| e.to_string())
    }
}

/// What a simulator left: its traffic and error, and its figures if it did not die.
pub fn sim_outcome<P: Plant>(name: &str, o: SteppedOutcome<P>) -> (SimSummary, Option<SimFigures>) {
    let stats = o.stats;
    let s = SimSummary {
        rig: name.into(),
        frames_in: stats.frames_in,
        frames_out: stats.frames_out,
        dropped_in: stats.dropped_in,
        dropped_out: stats.dropped_out,
        bus_errors: stats.bus_errors,
        error: o.result.err().map(|e| format!("the {name} simulator {e}")),
    };
    let figures = o.rig.map(|rig| figures(&rig, &stats));
    (s, figures)
}
