//! Tracking metrics of a run: per task-space axis, the RMS of the speed error after a
//! settling window, relative to that axis' peak desired speed (the 5 % criterion).

use serde::Serialize;

/// Names of the six task-space speed axes, in order: linear x, y, z (m/s) and angular
/// x, y, z (rad/s).
pub const AXIS_NAMES: [&str; 6] = ["vx", "vy", "vz", "wx", "wy", "wz"];

/// Desired and actual six-axis speeds sampled at the same instants.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SpeedSeries {
    /// Sample times, s.
    pub time_s: Vec<f64>,
    /// Desired speeds per sample: (vx, vy, vz) m/s, (wx, wy, wz) rad/s.
    pub desired: Vec<[f64; 6]>,
    /// Actual speeds per sample, same units.
    pub actual: Vec<[f64; 6]>,
}

impl SpeedSeries {
    /// Append one sample.
    pub fn push(&mut self, time_s: f64, desired: [f64; 6], actual: [f64; 6]) {
        self.time_s.push(time_s);
        self.desired.push(desired);
        self.actual.push(actual);
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.time_s.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }
}

/// Tracking figures of one axis.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AxisTracking {
    /// Axis name (see [`AXIS_NAMES`]).
    pub axis: String,
    /// RMS of desired − actual over the evaluated window, m/s or rad/s.
    pub rms_error: f64,
    /// Largest |desired| over the window.
    pub peak_desired: f64,
    /// `rms_error / peak_desired` in percent.
    pub rms_error_percent_of_peak: f64,
    /// Largest |desired − actual| over the window.
    pub max_error: f64,
}

/// Figures for all six axes.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Tracking {
    /// Samples before this time are left out (start-up transient), s.
    pub evaluated_from_s: f64,
    /// Number of samples evaluated.
    pub samples: usize,
    /// One entry per axis, in [`AXIS_NAMES`] order.
    pub axes: Vec<AxisTracking>,
}

impl Tracking {
    /// The worst axis' RMS error in percent of its peak.
    pub fn worst_percent(&self) -> f64 {
        self.axes
            .iter()
            .map(|a| a.rms_error_percent_of_peak)
            .fold(0.0, f64::max)
    }
}

/// The tracking is evaluated from this time of a phase on: the first second is the start
/// transient (trajectory (80) starts at full speed), left out as in the paper.
pub const EVALUATED_FROM_S: f64 = 1.0;

/// Per-axis tracking of `series` from `from_s` on.
pub fn tracking(series: &SpeedSeries, from_s: f64) -> Tracking {
    let mut sum_sq = [0.0f64; 6];
    let mut peak = [0.0f64; 6];
    let mut max_err = [0.0f64; 6];
    let mut n = 0usize;
    for ((t, d), a) in series
        .time_s
        .iter()
        .zip(&series.desired)
        .zip(&series.actual)
    {
        if *t < from_s {
            continue;
        }
        n += 1;
        for i in 0..6 {
            let e = d[i] - a[i];
            sum_sq[i] += e * e;
            peak[i] = peak[i].max(d[i].abs());
            max_err[i] = max_err[i].max(e.abs());
        }
    }
    let axes = (0..6)
        .map(|i| {
            let rms = if n > 0 {
                (sum_sq[i] / n as f64).sqrt()
            } else {
                f64::NAN
            };
            AxisTracking {
                axis: AXIS_NAMES[i].to_string(),
                rms_error: rms,
                peak_desired: peak[i],
                rms_error_percent_of_peak: if peak[i] > 0.0 {
                    100.0 * rms / peak[i]
                } else {
                    f64::NAN
                },
                max_error: max_err[i],
            }
        })
        .collect();
    Tracking {
        evaluated_from_s: from_s,
        samples: n,
        axes,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rms_of_a_known_error_and_the_window() {
        let mut s = SpeedSeries::default();
        for k in 0..2000 {
            let t = k as f64 * 1e-3;
            let d = (2.0 * std::f64::consts::PI * t).sin();
            // Before 1 s a big error that must not count; after, a constant 0.01 offset.
            let a = if t < 1.0 { d + 5.0 } else { d - 0.01 };
            s.push(t, [d; 6], [a; 6]);
        }
        let m = tracking(&s, 1.0);
        assert_eq!(m.samples, 1000);
        for ax in &m.axes {
            assert!((ax.rms_error - 0.01).abs() < 1e-12);
            assert!((ax.peak_desired - 1.0).abs() < 1e-5);
            assert!((ax.rms_error_percent_of_peak - 1.0).abs() < 1e-3);
        }
        assert!((m.worst_percent() - 1.0).abs() < 1e-3);
    }

    #[test]
    fn empty_window_gives_nan_not_zero() {
        let m = tracking(&SpeedSeries::default(), 0.0);
        assert!(m.axes[0].rms_error.is_nan());
    }
}
