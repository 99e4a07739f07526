//! `summary.json`: what a `demo` or `run` did, written on every exit path — completed,
//! stopped (a fault, a lost drive, a dead simulator), interrupted — with the lines of every
//! file it wrote and every loss it counted, so nothing that went missing goes unsaid.
//! `metrics.json` (the deterministic figures) is written only for a completed run.

use std::path::{Path, PathBuf};

use serde::Serialize;
use tether_drivers::cia402::Cia402Rig;
use tether_drivers::CanBus;
use tether_host::run::SafeStop;

use anyhow::anyhow;

use crate::experiment::{ExperimentReport, FileRecord};
use crate::Failure;

/// How the run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Outcome {
    /// Both phases and every λ policy ran; exit code 0.
    Completed,
    /// Something stopped it (see `error`); exit code 1.
    Stopped,
    /// SIGINT or SIGTERM; exit code 130 or 143 (128 + the signal's number).
    Interrupted,
}

impl Outcome {
    /// The process exit code of this outcome.
    pub fn exit_code(self) -> u8 {
        match self {
            Outcome::Completed => 0,
            Outcome::Stopped => 1,
            Outcome::Interrupted => crate::signals::interrupted_exit_code(),
        }
    }
}

/// A simulator's traffic and how it ended.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SimSummary {
    /// `leader` or `follower`.
    pub rig: String,
    /// Frames received and handed to the drives.
    pub frames_in: u64,
    /// Frames the drives sent.
    pub frames_out: u64,
    /// Frames lost by the sim file's `faults.drop_rate`, to the drives and from them.
    pub dropped_in: u64,
    /// See `dropped_in`.
    pub dropped_out: u64,
    /// Bus error frames survived.
    pub bus_errors: u64,
    /// Why it stopped, if not asked to (a bus failure, a panic).
    pub error: Option<String>,
}

/// What the host saw of one rig.
#[derive(Clone, Debug, Default, Serialize)]
pub struct HostSummary {
    /// `leader` or `follower`.
    pub rig: String,
    /// The transport's name.
    pub bus: String,
    /// Cycles run.
    pub cycles: u64,
    /// Axis-cycles without feedback, and per axis.
    pub missing_feedback: u64,
    /// See `missing_feedback`.
    pub missing_per_axis: Vec<u64>,
    /// Bus error frames seen.
    pub bus_errors: u64,
    /// Frames the transport refused for the moment (lost).
    pub send_failures: u64,
    /// Real time: SYNC periods skipped because the loop came late.
    pub skipped_cycles: u64,
    /// Bring-up SDO transfers sent again after a timeout (a frame lost), all axes.
    pub sdo_retries: u64,
    /// Bring-up NMT commands sent again (a boot-up or the start's feedback not heard).
    pub nmt_retries: u64,
    /// Drives lost, as (node, why).
    pub lost: Vec<(u8, String)>,
}

impl HostSummary {
    /// The figures of `rig`.
    pub fn of<B: CanBus>(name: &str, rig: &Cia402Rig<B>) -> Self {
        let s = rig.stats();
        HostSummary {
            rig: name.into(),
            bus: rig.bus().name().into(),
            cycles: s.cycles,
            missing_feedback: s.missing_feedback,
            missing_per_axis: s.missing_per_axis.clone(),
            bus_errors: s.bus_errors,
            send_failures: s.send_failures,
            skipped_cycles: s.skipped_cycles,
            sdo_retries: s.sdo_retries,
            nmt_retries: s.nmt_retries,
            lost: rig
                .axis_list()
                .iter()
                .filter_map(|a| a.lost().map(|l| (a.node().raw(), format!("{l:?}"))))
                .collect(),
        }
    }
}

/// The whole of `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// How it ended.
    pub outcome: Outcome,
    /// The exit code that goes with it.
    pub exit_code: u8,
    /// The first error, naming the place (rig, bus, node); `None` when completed.
    pub error: Option<String>,
    /// Every telemetry CSV written (complete lines) and its counts.
    pub telemetry: Vec<FileRecord>,
    /// Every bus log written and its counts.
    pub bus_logs: Vec<FileRecord>,
    /// The in-process simulators (`demo`).
    pub simulators: Vec<SimSummary>,
    /// The host's view of each rig (absent when bring-up failed).
    pub host: Vec<HostSummary>,
    /// Cycles that started a SYNC period late or more.
    pub overruns: u64,
    /// How both rigs were brought to rest after a stop.
    pub safe_stop: Option<SafeStop>,
    /// Simulated against wall time (`demo`): measured, so here and not in metrics.json.
    pub speed: Option<Speed>,
}

/// How fast a lock-step run went.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Speed {
    /// Simulated time of the leader rig's bus at the end, s.
    pub simulated_s: f64,
    /// Wall time from the simulators' start to the host's end, s.
    pub wall_s: f64,
    /// `simulated_s / wall_s`.
    pub real_time_factor: f64,
    /// SYNC periods of the follower's physics run on its thread (`--physics-thread`).
    pub follower_physics_periods_on_thread: u64,
    /// SYNC periods of the follower's physics run on the host's thread.
    pub follower_physics_periods_here: u64,
}

impl Summary {
    /// An empty summary of `outcome`.
    pub fn new(outcome: Outcome, error: Option<String>) -> Self {
        Summary {
            outcome,
            exit_code: outcome.exit_code(),
            error,
            telemetry: Vec::new(),
            bus_logs: Vec::new(),
            simulators: Vec::new(),
            host: Vec::new(),
            overruns: 0,
            safe_stop: None,
            speed: None,
        }
    }

    /// Write it to `out/summary.json`; the path written.
    pub fn write(&self, out: &Path) -> anyhow::Result<PathBuf> {
        let path = out.join("summary.json");
        crate::experiment::write_metrics(&path, self)?;
        Ok(path)
    }
}

/// How a run ended, from everything that can go wrong, root causes first; the summary.
pub fn conclude(
    host: crate::rigs::HostPart,
    mut errors: Vec<String>,
) -> (Summary, Option<ExperimentReport>) {
    let mut summary = Summary::new(Outcome::Completed, None);
    let mut report = None;
    let mut interrupted = false;
    match host {
        Err(e) => errors.push(describe(&e)),
        Ok((exec, hosts)) => {
            summary.host = hosts;
            summary.telemetry = exec.telemetry;
            summary.safe_stop = exec.safe_stop;
            summary.overruns = exec.overruns;
            interrupted = exec.interrupted;
            match exec.result {
                Ok(r) => report = Some(r),
                Err(e) if interrupted => drop(e),
                Err(e) => errors.push(describe(&e)),
            }
        }
    }
    summary.outcome = match (interrupted, errors.is_empty()) {
        (true, _) => Outcome::Interrupted,
        (false, false) => Outcome::Stopped,
        (false, true) => Outcome::Completed,
    };
    summary.exit_code = summary.outcome.exit_code();
    summary.error = errors.first().cloned();
    if summary.outcome != Outcome::Completed {
        report = None;
    }
    // Every further error, after the first, for the terminal.
    if errors.len() > 1 {
        let rest = errors[1..].join("\n  also: ");
        summary.error = Some(format!("{}\n  also: {rest}", errors[0]));
    }
    (summary, report)
}

/// Write the summary and turn the outcome into the command's result.
pub fn report_outcome(summary: &Summary, out: &Path) -> Result<(), Failure> {
    let written = summary.write(out);
    let saved = match &written {
        Ok(p) => format!("; see {}", p.display()),
        Err(e) => format!("; the summary could not be written: {}", describe(e)),
    };
    match summary.outcome {
        Outcome::Completed => written.map(|_| ()).map_err(Failure::Run),
        Outcome::Interrupted => Err(Failure::Interrupted),
        Outcome::Stopped => Err(Failure::Run(anyhow!(
            "{}{saved}",
            summary.error.as_deref().unwrap_or("stopped")
        ))),
    }
}

/// An error and its causes on one line, `a: b: c`, leaving out a cause whose text the
/// message already holds (many of our errors print their source themselves; anyhow's
/// `{:#}` would then say it twice).
pub fn describe(e: &anyhow::Error) -> String {
    let mut out = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !out.contains(&c) {
            out.push_str(": ");
            out.push_str(&c);
        }
    }
    out
}

#[cfg(test)]
mod describe_tests {
    use super::describe;

    #[test]
    fn a_cause_is_said_once() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file");
        let inner = anyhow::Error::new(io).context("x.toml: cannot read: No such file");
        assert_eq!(describe(&inner), "x.toml: cannot read: No such file");
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file");
        let plain = anyhow::Error::new(io).context("x.toml: cannot read");
        assert_eq!(describe(&plain), "x.toml: cannot read: No such file");
    }
}
