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
use tether_drivers::cia402::{Cia402Rig, TimingStats};
use tether_drivers::CanBus;
use tether_host::report::metrics::{tracking, Tracking};
use tether_host::report::plot;
use tether_host::run::{disable_all, enable_all, run_phase, RunError, RunPlan};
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

/// Run phase 1 once and phase 2 per policy; write the outputs into `out`.
#[allow(clippy::too_many_arguments)] // one call site per command, each argument distinct
pub async fn execute<A: CanBus, B: CanBus>(
    leader: &mut Cia402Rig<A>,
    follower: &mut Cia402Rig<B>,
    model: &TeleopModel,
    dampings: &[DampingSettings],
    plan: &RunPlan,
    out: &Path,
    stop: Arc<AtomicBool>,
    show_progress: bool,
) -> anyhow::Result<ExperimentReport> {
    let result = execute_inner(
        leader,
        follower,
        model,
        dampings,
        plan,
        out,
        stop,
        show_progress,
    )
    .await;
    // Every exit path leaves the drives disabled.
    disable_all(leader, follower).await;
    result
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
    show_progress: bool,
) -> anyhow::Result<ExperimentReport> {
    let n = (plan.phase_duration_s / plan.period_s).round() as u64;
    let enable_cycles = enable_all(leader, follower, plan).await.map_err(run_err)?;

    let record_path = out.join("telemetry-phase1-record.csv");
    let mut obs = TelemetryObserver::create(
        &record_path,
        n,
        "phase 1 (record)",
        stop.clone(),
        show_progress,
    )?;
    let mut record = Teleop::record(model.clone(), plan.period_s);
    let phase1 = run_phase(leader, follower, &mut record, plan, &mut obs).await;
    let record_telemetry = obs.finish()?;
    phase1.map_err(run_err)?;
    let recording = record.into_recording();

    let mut runs = Vec::new();
    for (k, d) in dampings.iter().enumerate() {
        let mut m = model.clone();
        m.damping = d.damping();
        let tag = format!("phase2-{}-{}", k + 1, slug(d));
        let csv = out.join(format!("telemetry-{tag}.csv"));
        let label = format!("phase 2, {}", d.label());
        let mut obs = TelemetryObserver::create(&csv, n, &label, stop.clone(), show_progress)?;
        let mut track = Teleop::track(m, recording.clone());
        let phase2 = run_phase(leader, follower, &mut track, plan, &mut obs).await;
        let telemetry = obs.finish()?;
        let exp = phase2.map_err(run_err)?;
        let t = tracking(&exp.speeds, 1.0);
        let png = out.join(format!("fig7-{tag}.png"));
        let svg = out.join(format!("fig7-{tag}.svg"));
        let title = format!(
            "Follower task-space speeds, desired vs actual — {} (worst RMS error {:.2} % of peak)",
            d.label(),
            t.worst_percent()
        );
        plot::speed_tracking(&exp.speeds, &title, Some(&png), Some(&svg))?;
        runs.push(TrackResult {
            damping: d.label(),
            worst_percent: t.worst_percent(),
            tracking: t,
            workspace_violations: exp.workspace_violations,
            peak_current_a: exp.peak_current_a,
            missing_feedback_cycles: exp.missing_feedback_cycles,
            telemetry,
            // Names relative to the output folder, so that metrics.json does not depend on
            // where a run wrote it (two identical runs give identical files).
            files: [csv, png, svg]
                .iter()
                .filter_map(|p| p.file_name().map(PathBuf::from))
                .collect(),
        });
    }
    Ok(ExperimentReport {
        period_s: plan.period_s,
        phase_duration_s: plan.phase_duration_s,
        enable_cycles,
        record_telemetry,
        runs,
        timing: vec![
            (leader.name().to_string(), leader.stats().clone()),
            (follower.name().to_string(), follower.stats().clone()),
        ],
    })
}

fn run_err(e: RunError) -> anyhow::Error {
    anyhow::Error::new(e).context("the experiment stopped")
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
