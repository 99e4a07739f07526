//! The in-process demo's worker tasks: a lock-step simulator per rig and a candump logger
//! per bus, each on a task of its own, and what each leaves when it ends (normally, with
//! an error, or by a panic).

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use anyhow::anyhow;
use serde::Serialize;
use tether_drivers::{CanBus, Clock as _, ManualClock, VirtualEndpoint};
use tether_firmware_sim::sim::config::FaultPlan;
use tether_firmware_sim::sim::limits::LimitReport;
use tether_firmware_sim::sim::rig::SimRig;
use tether_firmware_sim::sim::runner::{self, Mode as SimMode, RunOptions, RunnerStats};
use tether_firmware_sim::sim::worker::PhysicsWorker;
use tether_hal::Instant;
use tether_host::telemetry::{push_candump_line, RecordStats, Recorder};

use crate::deferred::DeferredRecorder;
use tether_models::plant::Plant;

use crate::outcome::{join_error, SimSummary};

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

/// What a simulator task gives back: the rig, its traffic, how its run ended.
/// The rig is boxed: a task's output is moved on every poll of its future, and a rig is
/// kilobytes.
pub type SimOutput<P> = (Box<SimRig<P>>, RunnerStats, Result<(), runner::SimError>);
pub type SimTask<P> = tokio::task::JoinHandle<SimOutput<P>>;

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

/// The lock-step runner of one rig on its endpoint, with the sim file's frame loss; it
/// panics at `panic_at` (simulated time) when a test asks. With a `worker`, the rig's
/// physics runs there between SYNCs (same frames, bit for bit).
#[allow(clippy::too_many_arguments)] // one call site per rig
pub fn spawn_sim<P: Plant + Send + 'static>(
    rig: SimRig<P>,
    endpoint: Arc<VirtualEndpoint>,
    clock: ManualClock,
    faults: &FaultPlan,
    panic_at: Option<f64>,
    stop: tokio::sync::watch::Receiver<bool>,
    worker: Option<Arc<PhysicsWorker>>,
) -> SimTask<P> {
    let (drop_rate, drop_seed) = (faults.drop_rate, faults.drop_seed);
    tokio::spawn(async move {
        let mut opts = RunOptions::new(SimMode::LockStep);
        opts.clock = Some(clock.clone());
        opts.drop_rate = drop_rate;
        opts.drop_seed = drop_seed;
        // Both rigs and the host share this process: holding the physics' frames until the
        // next SYNC keeps the frames the same whichever thread runs which rig's physics.
        opts.events_at_next_sync = true;
        let mut stop = stop;
        let injected = async move {
            let Some(t) = panic_at else {
                return std::future::pending().await;
            };
            while clock.now() < Instant::from_secs_f64(t) {
                tokio::time::sleep(std::time::Duration::from_millis(1)).await;
            }
            panic!("injected panic (--inject-panic) at {t} s of simulated time");
        };
        let until_stopped = async move {
            tokio::select! {
                _ = stop.wait_for(|s| *s) => {}
                () = injected => {}
            }
        };
        let mut rig = Box::new(rig);
        match worker {
            Some(w) => {
                runner::run_on_worker(rig, endpoint.clone(), &mut opts, until_stopped, &w).await
            }
            None => {
                let (stats, r) =
                    runner::run_with_stats(&mut rig, &*endpoint, &mut opts, until_stopped).await;
                (rig, stats, r)
            }
        }
    })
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

/// Frames of one bus taken off its log endpoint and written, piece by piece.
struct LogDrain {
    endpoint: VirtualEndpoint,
    iface: &'static str,
    /// Frames the queued pieces will take at most: what the endpoint holds beyond this
    /// needs new pieces.
    claimed: AtomicUsize,
    /// The bus failed (not a transient error): the message.
    failed: Mutex<Option<String>>,
}

impl LogDrain {
    /// Up to [`LOG_PIECE_FRAMES`] frames from the endpoint into the log.
    fn piece(&self, rec: &mut Recorder) {
        // The claim goes even if writing panics: else the last frames would never get a
        // piece and the logger would wait for them for ever (the panic is raised at finish).
        struct Release<'a>(&'a AtomicUsize);
        impl Drop for Release<'_> {
            fn drop(&mut self) {
                self.0.fetch_sub(LOG_PIECE_FRAMES, Ordering::AcqRel);
            }
        }
        let _release = Release(&self.claimed);
        for _ in 0..LOG_PIECE_FRAMES {
            match self.endpoint.try_recv() {
                Ok(Some(rx)) => log_frame(rec, self.iface, &rx),
                Ok(None) => break,
                Err(e) if e.is_transient() => {}
                // What was received before the failure is written.
                Err(e) => {
                    self.failed
                        .lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .get_or_insert(e.to_string());
                    break;
                }
            }
        }
    }

    fn failure(&self) -> Option<String> {
        self.failed
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }
}

/// Frames a piece of log work takes: a physics job that comes while a piece runs waits for
/// it, so a piece is a few microseconds.
const LOG_PIECE_FRAMES: usize = 8;

/// A task that writes every frame of `endpoint` to `path` in candump format until `stop`
/// is set and the queue is empty. It polls instead of awaiting `recv`, so that stopping
/// never cancels a receive: the stop is only given after every sender finished. The frames
/// are taken and written in pieces of [`LOG_PIECE_FRAMES`], in order: with a `formatter`,
/// as background work there (this task only counts what is queued), else on this task.
pub fn spawn_logger(
    endpoint: VirtualEndpoint,
    iface: &'static str,
    path: &Path,
    stop: tokio::sync::watch::Receiver<bool>,
    formatter: Option<Arc<PhysicsWorker>>,
) -> anyhow::Result<tokio::task::JoinHandle<Result<RecordStats, String>>> {
    let rec = Recorder::create(path, &[], 1 << 18).map_err(|e| anyhow!("{e}"))?;
    let rec = DeferredRecorder::new(rec, formatter);
    let drain = Arc::new(LogDrain {
        endpoint,
        iface,
        claimed: AtomicUsize::new(0),
        failed: Mutex::new(None),
    });
    Ok(tokio::spawn(async move {
        loop {
            let queued = drain.endpoint.queued();
            let unclaimed = queued.saturating_sub(drain.claimed.load(Ordering::Acquire));
            for _ in 0..unclaimed.div_ceil(LOG_PIECE_FRAMES) {
                drain.claimed.fetch_add(LOG_PIECE_FRAMES, Ordering::AcqRel);
                let d = drain.clone();
                rec.write(move |r| d.piece(r));
            }
            if drain.failure().is_some() || (queued == 0 && *stop.borrow()) {
                break;
            }
            tokio::time::sleep(std::time::Duration::from_micros(200)).await;
        }
        // The pieces still queued take the last frames.
        let finished = rec.finish();
        if let Some(e) = drain.failure() {
            return Err(e);
        }
        // Frames the endpoint's queue could not hold never reached the log: dropped too.
        let overflowed = drain.endpoint.stats().rx_overflows;
        finished
            .map(|s| RecordStats {
                dropped: s.dropped + overflowed,
                ..s
            })
            .map_err(|e| e.to_string())
    }))
}

/// What a simulator task left: its traffic and error, and its figures if it did not die.
pub fn sim_outcome<P: Plant>(
    name: &str,
    joined: Result<SimOutput<P>, tokio::task::JoinError>,
) -> (SimSummary, Option<SimFigures>) {
    let mut s = SimSummary {
        rig: name.into(),
        ..SimSummary::default()
    };
    match joined {
        Ok((rig, stats, r)) => {
            s.frames_in = stats.frames_in;
            s.frames_out = stats.frames_out;
            s.dropped_in = stats.dropped_in;
            s.dropped_out = stats.dropped_out;
            s.bus_errors = stats.bus_errors;
            s.error = r.err().map(|e| format!("{name} simulator: {e}"));
            (s, Some(figures(rig.as_ref(), &stats)))
        }
        Err(e) => {
            s.error = Some(join_error(&format!("the {name} simulator"), e));
            (s, None)
        }
    }
}
