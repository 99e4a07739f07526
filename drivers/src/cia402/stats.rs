//! Timing statistics of a rig: period jitter, turnaround, feedback latency, deadline
//! misses, missing feedback and bring-up SDO retries, serde-serializable for reports.

use std::time::Duration;

use serde::Serialize;

/// Running summary of a duration-valued quantity, in µs (signed: jitter can be early).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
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
}

impl Summary {
    /// Add a sample in µs.
    pub fn add_us(&mut self, x: f64) {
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
    }

    /// Add a duration.
    pub fn add(&mut self, d: Duration) {
        self.add_us(d.as_secs_f64() * 1e6);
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
    /// stack time), µs.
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
    }
}
