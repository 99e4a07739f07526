//! The paper's experiment on two brought-up rigs, with everything a run leaves behind:
//! telemetry CSV per phase-2 run, Fig. 7 as PNG and SVG, `metrics.json`, a table.
//!
//! Phase 1 does not depend on λ, so it runs once; phase 2 runs once per λ policy of the
//! configuration (fixed and adaptive, to compare them), each from where the last ended.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use anyhow::Context as _;
use serde::Serialize;
use tether_drivers::cia402::{Cia402Rig, Lost, TimingStats};
use tether_drivers::CanBus;
use tether_hal::axis::{DriveState, MotorDrive};
use tether_host::report::metrics::{tracking, SpeedSeries, Tracking, EVALUATED_FROM_S};
use tether_host::report::plot;
use tether_host::run::{
    disable_all, enable_all, run_phase, stop_safely, OverrunPolicy, RunError, RunPlan, SafeStop,
};
use tether_host::telemetry::RecordStats;
use tether_host::teleop::{DampingSettings, Teleop, TeleopModel};

use crate::observer::TelemetryObserver;

/// One phase-2 run's figures.
#[derive(Clone, Debug, Serialize)]
pub struct TrackResult {
    /// The λ policy.
    pub damping: String,
    /// Per-axis speed tracking after the first second.
    pub tracking: Tracking,
    /// Worst axis, % of its peak desired speed.
    pub worst_percent: f64,
    /// Cycles whose commanded leader pose left the workspace box.
    pub workspace_violations: u64,
    /// Largest |current| reported by the drives, A (leader, follower).
    pub peak_current_a: (f64, f64),
    /// Cycles with some feedback missing (leader, follower).
    pub missing_feedback_cycles: (u64, u64),
    /// Telemetry lines written and dropped.
    pub telemetry: RecordStats,
    /// Files written for this run, in the output folder.
    pub files: Vec<PathBuf>,
}

/// Everything the experiment measured.
#[derive(Clone, Debug, Serialize)]
pub struct ExperimentReport {
    /// SYNC period, s.
    pub period_s: f64,
    /// Each phase's duration, s.
    pub phase_duration_s: f64,
    /// Cycles spent enabling the drives.
    pub enable_cycles: u64,
    /// Phase 1's telemetry.
    pub record_telemetry: RecordStats,
    /// One entry per λ policy.
    pub runs: Vec<TrackResult>,
    /// Host timing of each rig's cycles: wall-clock figures, so they go to `timing.json`,
    /// not into the deterministic `metrics.json`.
    #[serde(skip)]
    pub timing: Vec<(String, TimingStats)>,
}

/// One telemetry file and what went into it.
#[derive(Clone, Debug, Serialize)]
pub struct FileRecord {
    /// File name in the output folder.
    pub file: PathBuf,
    /// Lines written and dropped (a full queue).
    pub lines: RecordStats,
}

/// What an execution left, whatever its outcome: the report or the error, and what a
/// summary must say either way.
pub struct Execution {
    /// The report, or why the experiment stopped (naming the rig's bus and the node).
    pub result: anyhow::Result<ExperimentReport>,
    /// The run was interrupted (Ctrl-C, SIGTERM).
    pub interrupted: bool,
    /// How both rigs were brought to rest after a stop (`None`: the run completed).
    pub safe_stop: Option<SafeStop>,
    /// Every telemetry file written, complete lines, with its counts.
    pub telemetry: Vec<FileRecord>,
    /// Cycles that started a SYNC period late or more.
    pub overruns: u64,
}

/// How the experiment runs, beyond the plan.
#[derive(Clone)]
pub struct Settings {
    /// Show progress bars.
    pub show_progress: bool,
    /// What a late cycle does.
    pub overrun: OverrunPolicy,
}

/// Run phase 1 once and phase 2 per policy; write the outputs into `out`. On every exit
/// path the drives end disabled: after a completed run directly, after anything else
/// (a fault, a lost drive, an interrupt) through a quick stop of both rigs to rest.
#[allow(clippy::too_many_arguments)] // one call site per command, each argument distinct
pub async fn execute<A: CanBus, B: CanBus>(
    leader: &mut Cia402Rig<A>,
    follower: &mut Cia402Rig<B>,
    model: &TeleopModel,
    dampings: &[DampingSettings],
    plan: &RunPlan,
    out: &Path,
    stop: Arc<AtomicBool>,
    settings: Settings,
) -> Execution {
    let mut telemetry = Vec::new();
    let mut overruns = 0;
    let result = execute_inner(
        leader,
        follower,
        model,
        dampings,
        plan,
        out,
        stop,
        settings,
        &mut telemetry,
        &mut overruns,
    )
    .await;
    match result {
        Ok((report, figures)) => {
            disable_all(leader, follower).await;
            // Drawn once the drives are off (it takes longer than a cycle), each figure on
            // a thread of its own: rasterising is most of a demo's last 50 ms.
            let drawn = std::thread::scope(|s| {
                let draws: Vec<_> = figures
                    .iter()
                    .map(|f| {
                        s.spawn(|| {
                            plot::speed_tracking(
                                &f.speeds,
                                &f.title,
                                EVALUATED_FROM_S,
                                Some(&f.png),
                                Some(&f.svg),
                            )
                        })
                    })
                    .collect();
                // A drawing thread that panicked is a bug in the plotting: report it as
                // the panic it is.
                draws
                    .into_iter()
                    .map(|d| d.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
                    .collect::<Result<Vec<()>, _>>()
                    .map(|_| ())
            });
            Execution {
                result: drawn.map(|()| report).map_err(anyhow::Error::new),
                interrupted: false,
                safe_stop: None,
                telemetry,
                overruns,
            }
        }
        Err(e) => {
            let safe_stop = stop_safely(leader, follower, plan.period_s).await;
            let interrupted = matches!(e.downcast_ref::<RunError>(), Some(RunError::Interrupted));
            let e = match e.downcast::<RunError>() {
                Ok(run) => named(run, leader, follower),
                Err(other) => other,
            };
            Execution {
                result: Err(e),
                interrupted,
                safe_stop: Some(safe_stop),
                telemetry,
                overruns,
            }
        }
    }
}

/// Why a rig's axis stopped, in words, with the node and the bus.
fn place<A: CanBus>(rig: &Cia402Rig<A>, name: &str, axis: Option<usize>) -> String {
    let bus = format!("{name} rig on bus `{}`", rig.bus().name());
    let Some(a) = axis.and_then(|i| rig.axis_list().get(i)) else {
        return bus;
    };
    let why = match (a.lost(), a.status().state) {
        (Some(Lost::NoFeedback), _) => format!(
            "not answering: no feedback for {} SYNC cycles",
            rig.core().lost_after_missing_cycles()
        ),
        (Some(Lost::Heartbeat), _) => "not answering: heartbeat lost".into(),
        (Some(Lost::NotOperational), _) => "left NMT Operational".into(),
        (Some(Lost::Rebooted), _) => "rebooted: bring the rig up again".into(),
        (None, DriveState::Fault(cause)) => {
            format!("fault {cause:?}, error code 0x{:04X}", a.error_code())
        }
        (None, s) => format!("{s:?}"),
    };
    format!("{bus}, node {}: {why}", a.node().raw())
}

/// A run error with the bus and node it concerns.
fn named<A: CanBus, B: CanBus>(
    e: RunError,
    leader: &Cia402Rig<A>,
    follower: &Cia402Rig<B>,
) -> anyhow::Error {
    let axis = e.axis().map(|(_, a)| a);
    let at = match e.rig() {
        Some("leader") => place(leader, "leader", axis),
        Some(_) => place(follower, "follower", axis),
        None => return anyhow::Error::new(e).context("the experiment stopped"),
    };
    anyhow::Error::new(e).context(format!("the experiment stopped ({at})"))
}

/// A Fig. 7 to draw once every run is over (drawing takes time a real-time loop has not).
struct Figure {
    speeds: SpeedSeries,
    title: String,
    png: PathBuf,
    svg: PathBuf,
}

#[allow(clippy::too_many_arguments)]
async fn execute_inner<A: CanBus, B: CanBus>(
    leader: &mut Cia402Rig<A>,
    follower: &mut Cia402Rig<B>,
    model: &TeleopModel,
    dampings: &[DampingSettings],
    plan: &RunPlan,
    out: &Path,
    stop: Arc<AtomicBool>,
    settings: Settings,
    telemetry: &mut Vec<FileRecord>,
    overruns: &mut u64,
) -> anyhow::Result<(ExperimentReport, Vec<Figure>)> {
    let n = (plan.phase_duration_s / plan.period_s).round() as u64;
    let enable_cycles = enable_all(leader, follower, plan)
        .await
        .map_err(anyhow::Error::new)?;
    let observer = |path: &Path, label: &str| {
        TelemetryObserver::create(
            path,
            n,
            label,
            stop.clone(),
            (settings.show_progress, settings.overrun),
        )
    };
    let mut keep = |path: &Path, lines: RecordStats| {
        if let Some(file) = path.file_name() {
            telemetry.push(FileRecord {
                file: file.into(),
                lines,
            });
        }
    };

    let record_path = out.join("telemetry-phase1-record.csv");
    let mut obs = observer(&record_path, "phase 1 (record)")?;
    let mut record = Teleop::record(model.clone(), plan.period_s);
    let phase1 = run_phase(leader, follower, &mut record, plan, &mut obs).await;
    let record_telemetry = obs.finish()?;
    keep(&record_path, record_telemetry);
    *overruns += obs.overruns();
    phase1?;
    let recording = record.into_recording();

    let mut runs = Vec::new();
    let mut figures = Vec::new();
    for (k, d) in dampings.iter().enumerate() {
        let mut m = model.clone();
        m.damping = d.damping();
        let tag = format!("phase2-{}-{}", k + 1, slug(d));
        let csv = out.join(format!("telemetry-{tag}.csv"));
        let label = format!("phase 2, {}", d.label());
        let mut obs = observer(&csv, &label)?;
        let mut track = Teleop::track(m, recording.clone());
        let phase2 = run_phase(leader, follower, &mut track, plan, &mut obs).await;
        let lines = obs.finish()?;
        keep(&csv, lines);
        *overruns += obs.overruns();
        let exp = phase2?;
        let t = tracking(&exp.speeds, EVALUATED_FROM_S);
        let png = out.join(format!("fig7-{tag}.png"));
        let svg = out.join(format!("fig7-{tag}.svg"));
        let title = format!(
            "Follower task-space speeds, desired vs actual — {} (worst RMS error {:.2} % of peak)",
            d.label(),
            t.worst_percent()
        );
        runs.push(TrackResult {
            damping: d.label(),
            worst_percent: t.worst_percent(),
            tracking: t,
            workspace_violations: exp.workspace_violations,
            peak_current_a: exp.peak_current_a,
            missing_feedback_cycles: exp.missing_feedback_cycles,
            telemetry: lines,
            // Names relative to the output folder, so that metrics.json does not depend on
            // where a run wrote it (two identical runs give identical files).
            files: [&csv, &png, &svg]
                .iter()
                .filter_map(|p| p.file_name().map(PathBuf::from))
                .collect(),
        });
        figures.push(Figure {
            speeds: exp.speeds,
            title,
            png,
            svg,
        });
    }
    let report = ExperimentReport {
        period_s: plan.period_s,
        phase_duration_s: plan.phase_duration_s,
        enable_cycles,
        record_telemetry,
        runs,
        timing: vec![
            (leader.name().to_string(), leader.stats().clone()),
            (follower.name().to_string(), follower.stats().clone()),
        ],
    };
    Ok((report, figures))
}

fn slug(d: &DampingSettings) -> &'static str {
    match d {
        DampingSettings::Fixed { .. } => "fixed",
        DampingSettings::Manipulability { .. } => "adaptive",
    }
}

/// The tracking table for the terminal.
pub fn table(report: &ExperimentReport) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Follower task-space speed tracking, phase 2, after the first second"
    );
    let _ = writeln!(
        s,
        "(RMS error in % of each axis' peak desired speed; target ≤ 5 %)"
    );
    let _ = write!(s, "{:<34}", "λ policy");
    for a in tether_host::report::metrics::AXIS_NAMES {
        let _ = write!(s, "{a:>8}");
    }
    let _ = writeln!(s, "{:>9}", "worst");
    for r in &report.runs {
        let _ = write!(s, "{:<34}", r.damping);
        for a in &r.tracking.axes {
            let _ = write!(s, "{:>7.3}%", a.rms_error_percent_of_peak);
        }
        let _ = writeln!(s, "{:>8.3}%", r.worst_percent);
    }
    s
}

/// Write `metrics.json` (pretty, stable key order).
pub fn write_metrics<T: Serialize>(path: &Path, value: &T) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value).context("serialising metrics")?;
    std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))
}
