//! Timing statistics of a rig: period jitter, turnaround, feedback latency, deadline
//! misses, missing feedback and bring-up SDO retries, serde-serializable for reports.

use std::time::Duration;

use serde::Serialize;

/// Running summary of a duration-valued quantity, in µs (signed: jitter can be early):
/// extremes, mean, RMS and, from a histogram of ~1 % wide bins, the median and the 99th
/// percentile.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
#[serde(into = "SummaryFigures")]
pub struct Summary {
    /// Samples.
    pub count: u64,
    /// Smallest, µs.
    pub min_us: f64,
    /// Largest, µs.
    pub max_us: f64,
    /// Mean, µs.
    pub mean_us: f64,
    /// Root mean square, µs.
    pub rms_us: f64,
    histogram: Histogram,
}

/// What a [`Summary`] serializes to.
#[derive(Serialize)]
struct SummaryFigures {
    count: u64,
    min_us: f64,
    max_us: f64,
    mean_us: f64,
    rms_us: f64,
    p50_us: f64,
    p99_us: f64,
}

impl From<Summary> for SummaryFigures {
    fn from(s: Summary) -> Self {
        SummaryFigures {
            count: s.count,
            min_us: s.min_us,
            max_us: s.max_us,
            mean_us: s.mean_us,
            rms_us: s.rms_us,
            p50_us: s.p50_us(),
            p99_us: s.p99_us(),
        }
    }
}

impl Summary {
    /// Add a sample in µs.
    pub fn add_us(&mut self, x: f64) {
        if !x.is_finite() {
            return;
        }
        self.count += 1;
        let n = self.count as f64;
        if self.count == 1 {
            self.min_us = x;
            self.max_us = x;
        } else {
            self.min_us = self.min_us.min(x);
            self.max_us = self.max_us.max(x);
        }
        // Incremental means: no sums that grow without bound.
        self.mean_us += (x - self.mean_us) / n;
        let ms = self.rms_us * self.rms_us;
        self.rms_us = (ms + (x * x - ms) / n).sqrt();
        self.histogram.add(x);
    }

    /// Add a duration.
    pub fn add(&mut self, d: Duration) {
        self.add_us(d.as_secs_f64() * 1e6);
    }

    /// The `q`-quantile (0–1) of the samples, µs, to the histogram's ~1 % (within the
    /// extremes seen); 0 without samples.
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        self.histogram.quantile(q).clamp(self.min_us, self.max_us)
    }

    /// Median, µs.
    pub fn p50_us(&self) -> f64 {
        self.quantile_us(0.5)
    }

    /// 99th percentile, µs.
    pub fn p99_us(&self) -> f64 {
        self.quantile_us(0.99)
    }
}

/// Log-spaced bins for |x| from [`Histogram::SMALLEST_US`] up, [`Histogram::PER_OCTAVE`] to
/// a doubling (~1.1 % wide), each sign its own; smaller magnitudes share one bin at zero,
/// larger ones the last bin. Allocated on the first sample.
#[derive(Clone, Debug, Default, PartialEq)]
struct Histogram {
    /// Negative bins (most negative first), zero, positive bins.
    bins: Vec<u32>,
}

impl Histogram {
    const SMALLEST_US: f64 = 0.0625;
    const PER_OCTAVE: usize = 64;
    /// 0.0625 µs · 2^30 ≈ 67 s.
    const OCTAVES: usize = 30;
    const SIDE: usize = Self::PER_OCTAVE * Self::OCTAVES;

    /// Bin of |x| on one side, 0-based; None below the smallest.
    fn side_bin(m: f64) -> Option<usize> {
        if m < Self::SMALLEST_US {
            return None;
        }
        let b = ((m / Self::SMALLEST_US).log2() * Self::PER_OCTAVE as f64) as usize;
        Some(b.min(Self::SIDE - 1))
    }

    /// The middle of side bin `b` (geometric), µs.
    fn side_value(b: usize) -> f64 {
        Self::SMALLEST_US * ((b as f64 + 0.5) / Self::PER_OCTAVE as f64).exp2()
    }

    fn add(&mut self, x: f64) {
        if self.bins.is_empty() {
            self.bins = vec![0; 2 * Self::SIDE + 1];
        }
        let i = match Self::side_bin(x.abs()) {
            None => Self::SIDE,
            Some(b) if x < 0.0 => Self::SIDE - 1 - b,
            Some(b) => Self::SIDE + 1 + b,
        };
        self.bins[i] = self.bins[i].saturating_add(1);
    }

    fn value(i: usize) -> f64 {
        match i.cmp(&Self::SIDE) {
            core::cmp::Ordering::Less => -Self::side_value(Self::SIDE - 1 - i),
            core::cmp::Ordering::Equal => 0.0,
            core::cmp::Ordering::Greater => Self::side_value(i - Self::SIDE - 1),
        }
    }

    /// The value below which a fraction `q` of the samples lie (the nearest rank).
    fn quantile(&self, q: f64) -> f64 {
        let total: u64 = self.bins.iter().map(|&c| u64::from(c)).sum();
        if total == 0 {
            return 0.0;
        }
        let rank = ((q.clamp(0.0, 1.0) * total as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, &c) in self.bins.iter().enumerate() {
            seen += u64::from(c);
            if seen >= rank {
                return Self::value(i);
            }
        }
        Self::value(self.bins.len() - 1)
    }
}

/// What a rig measured about its own timing (host side).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct TimingStats {
    /// The bus.
    pub bus: String,
    /// "lock_step" or "real_time".
    pub pacing: String,
    /// Cycle period, µs.
    pub period_us: u32,
    /// Cycles run.
    pub cycles: u64,
    /// Real time: SYNC send time minus its deadline t0 + k·period, µs.
    pub period_jitter: Summary,
    /// Last feedback frame in → first frame of the next cycle out (controller plus host
    /// stack time; in real time less the wait for the deadline), µs.
    pub turnaround: Summary,
    /// SYNC out → last feedback frame in, µs (lock-step: includes the simulator's step).
    pub feedback_latency: Summary,
    /// Whole `cycle()` call, µs of wall clock (real time: mostly the wait for the deadline).
    pub cycle_time: Summary,
    /// Real time: SYNCs sent more than half a period after their deadline.
    pub deadline_misses: u64,
    /// Real time: cycles skipped because the controller came a whole period late or more.
    pub skipped_cycles: u64,
    /// Axis-cycles whose feedback did not arrive in its cycle.
    pub missing_feedback: u64,
    /// The same, per axis.
    pub missing_per_axis: Vec<u64>,
    /// Bus error frames seen (a bus-off among them also ends the cycle with an error).
    pub bus_errors: u64,
    /// Frames the transport refused for the moment (full transmit queue): lost, counted.
    pub send_failures: u64,
    /// Bring-up SDO transfers sent again after a timeout (a request or its answer lost).
    pub sdo_retries: u64,
    /// The same, per axis.
    pub sdo_retries_per_axis: Vec<u64>,
    /// Bring-up NMT commands sent again (reset communication to nodes whose boot-up was
    /// not heard, start to nodes whose feedback did not come).
    pub nmt_retries: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_tracks_extremes_mean_and_rms() {
        let mut s = Summary::default();
        for x in [3.0, -1.0, 4.0, -2.0] {
            s.add_us(x);
        }
        assert_eq!((s.count, s.min_us, s.max_us), (4, -2.0, 4.0));
        assert!((s.mean_us - 1.0).abs() < 1e-12);
        assert!((s.rms_us - (30.0f64 / 4.0).sqrt()).abs() < 1e-12);
        let json = serde_json::to_string(&s).unwrap();
        assert!(json.contains("\"max_us\":4.0"), "{json}");
        assert!(
            json.contains("\"p50_us\":") && json.contains("\"p99_us\":"),
            "{json}"
        );
    }

    #[test]
    fn percentiles_come_within_the_histograms_resolution() {
        let mut s = Summary::default();
        assert_eq!((s.p50_us(), s.p99_us()), (0.0, 0.0));
        // 1..=1000 µs, and ten samples far out: p50 ≈ 505, p99 ≈ 1000.
        for k in 1..=1000 {
            s.add_us(f64::from(k));
        }
        for _ in 0..10 {
            s.add_us(50_000.0);
        }
        let near = |got: f64, want: f64| (got / want - 1.0).abs() < 0.012;
        assert!(near(s.p50_us(), 505.0), "{}", s.p50_us());
        assert!(near(s.p99_us(), 1000.0), "{}", s.p99_us());
        assert_eq!(s.quantile_us(1.0), 50_000.0, "clamped to the largest seen");
        // Signed: early and late.
        let mut j = Summary::default();
        for x in [-30.0, -20.0, -10.0, 0.0, 10.0] {
            j.add_us(x);
        }
        assert!(near(j.p50_us(), -10.0), "{}", j.p50_us());
        assert_eq!(j.quantile_us(0.0), -30.0);
        j.add_us(f64::NAN);
        assert_eq!(j.count, 5, "a NaN is no sample");
    }
}
