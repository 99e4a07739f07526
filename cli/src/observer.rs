//! Per-cycle telemetry to CSV (off the control thread), a progress bar, the interrupt
//! flag and the answer to a control-loop overrun.

use std::path::Path;

use indicatif::{ProgressBar, ProgressStyle};
use tether_host::fixed_decimal::push_fixed;
use tether_host::run::{AxisCurrents, Observer, Overrun, OverrunPolicy};
use tether_host::telemetry::{RecordError, RecordStats, Recorder};
use tether_host::teleop::{CycleRecord, Feedback, Phase, Setpoints};

/// One cycle's telemetry, unformatted.
#[derive(Clone, Copy, Debug)]
struct Row {
    phase: u8,
    t_s: f64,
    /// Per leg: set point m, length m, speed m/s, current A.
    leader: [[f64; 4]; 6],
    /// Per joint: set point rad, angle rad, speed rad/s, current A.
    follower: [[f64; 4]; 6],
    /// Per task-space axis: desired, actual.
    twist: [[f64; 2]; 6],
    lambda: f64,
    manipulability: f64,
}

impl Row {
    fn new(
        phase: Phase,
        fb: &Feedback,
        sp: &Setpoints,
        rec: &CycleRecord,
        i: &AxisCurrents,
    ) -> Self {
        Row {
            phase: if phase == Phase::Record { 1 } else { 2 },
            t_s: rec.t_s,
            leader: core::array::from_fn(|k| {
                [
                    sp.leader_legs_m[k],
                    fb.leader_legs_m[k],
                    fb.leader_leg_speeds_m_s[k],
                    i.leader_a[k],
                ]
            }),
            follower: core::array::from_fn(|k| {
                [
                    sp.follower_q_rad[k],
                    fb.follower_q_rad[k],
                    fb.follower_qd_rad_s[k],
                    i.follower_a[k],
                ]
            }),
            twist: core::array::from_fn(|k| {
                [rec.follower_twist_desired[k], rec.follower_twist_actual[k]]
            }),
            lambda: rec.lambda,
            manipulability: rec.manipulability,
        }
    }

    fn line(&self) -> String {
        use std::fmt::Write as _;
        // `push_fixed` writes what `{:.N}` writes, several times faster: a row is a piece
        // of background work that a physics job may have to wait for.
        let mut s = String::with_capacity(1024);
        let _ = write!(s, "{},", self.phase);
        push_fixed(&mut s, self.t_s, 6);
        let mut field = |x: f64, decimals: usize| {
            s.push(',');
            push_fixed(&mut s, x, decimals);
        };
        for &[a, b, c, d] in self.leader.iter().chain(&self.follower) {
            field(a, 9);
            field(b, 9);
            field(c, 9);
            field(d, 5);
        }
        for &[a, b] in &self.twist {
            field(a, 9);
            field(b, 9);
        }
        field(self.lambda, 6);
        field(self.manipulability, 6);
        s
    }
}

/// Writes one CSV row per cycle and drives the progress bar.
pub struct TelemetryObserver {
    /// Rows are formatted on the demo's physics worker when there is one.
    recorder: Recorder,
    progress: ProgressBar,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    overrun: OverrunPolicy,
    overruns: u64,
}

fn header() -> String {
    let mut cols = vec!["phase".to_string(), "t_s".to_string()];
    for i in 1..=6 {
        cols.push(format!("leader{i}_cmd_m"));
        cols.push(format!("leader{i}_m"));
        cols.push(format!("leader{i}_m_s"));
        cols.push(format!("leader{i}_a"));
    }
    for i in 1..=6 {
        cols.push(format!("follower{i}_cmd_rad"));
        cols.push(format!("follower{i}_rad"));
        cols.push(format!("follower{i}_rad_s"));
        cols.push(format!("follower{i}_a"));
    }
    for axis in [
        "vx_m_s", "vy_m_s", "vz_m_s", "wx_rad_s", "wy_rad_s", "wz_rad_s",
    ] {
        cols.push(format!("desired_{axis}"));
        cols.push(format!("actual_{axis}"));
    }
    cols.push("lambda".into());
    cols.push("manipulability_m3".into());
    cols.join(",")
}

impl TelemetryObserver {
    /// Telemetry to `path`, a bar over `total_cycles`, stopping when `stop` is set, and
    /// `overrun` the answer to a late cycle.
    pub fn create(
        path: &Path,
        total_cycles: u64,
        label: &str,
        stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
        (show_progress, overrun): (bool, OverrunPolicy),
    ) -> Result<Self, RecordError> {
        let recorder = Recorder::create(path, &[header()], 1 << 16)?;
        let progress = if show_progress {
            let pb = ProgressBar::new(total_cycles);
            pb.set_style(
                ProgressStyle::with_template("{prefix:>30} [{bar:40}] {pos}/{len} cycles")
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .progress_chars("=> "),
            );
            pb.set_prefix(label.to_string());
            pb
        } else {
            ProgressBar::hidden()
        };
        Ok(TelemetryObserver {
            recorder,
            progress,
            stop,
            overrun,
            overruns: 0,
        })
    }

    /// Late cycles reported so far.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    /// Flush and close the file; returns the line counts.
    pub fn finish(&mut self) -> Result<RecordStats, RecordError> {
        self.progress.finish_and_clear();
        self.recorder.finish()
    }
}

impl Observer for TelemetryObserver {
    fn cycle(
        &mut self,
        phase: Phase,
        fb: &Feedback,
        sp: &Setpoints,
        rec: &CycleRecord,
        i: &AxisCurrents,
    ) {
        let row = Row::new(phase, fb, sp, rec, i);
        self.recorder.record(row.line());
        // The bar's prefix names the phase; no message repeats it.
        self.progress.inc(1);
    }

    fn should_stop(&self) -> bool {
        self.stop.load(std::sync::atomic::Ordering::Relaxed)
    }

    fn on_overrun(&mut self, o: &Overrun) -> OverrunPolicy {
        self.overruns += 1;
        // The first few, then every thousandth: a slow machine must not flood the terminal.
        if self.overrun == OverrunPolicy::Skip
            && (self.overruns <= 5 || self.overruns.is_multiple_of(1000))
        {
            self.progress.suspend(|| {
                eprintln!(
                    "tether: {} cycle {} started {:.1} ms late ({} SYNC period(s) skipped)",
                    o.rig,
                    o.cycle,
                    o.late_s * 1e3,
                    o.missed
                )
            });
        }
        self.overrun
    }
}
