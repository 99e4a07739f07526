//! What a simulated rig's motors and drives went through, said plainly: how long each
//! axis' drive limited its own output (current limit, voltage limit), how long each motor
//! ran above its rated current and rated speed, and one sentence per limit reached. The
//! counts come from [`RigStats`]; a counted step stands for one physics step of time.

use serde::Serialize;
use tether_models::plant::Plant;

use super::rig::{RigStats, SimRig};

/// One axis' time at its limits.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AxisLimits {
    /// Axis number, from 1 (leg or joint).
    pub axis: usize,
    /// Time the drive held its current reference at the current limit, s.
    pub current_limited_s: f64,
    /// Time the drive's current loop asked for more voltage than it may apply, s.
    pub voltage_limited_s: f64,
    /// The motor's rated current, A.
    pub rated_current_a: f64,
    /// Time above it, s.
    pub above_rated_current_s: f64,
    /// The motor's rated speed, rpm (`None`: the drive parameters give none).
    pub rated_speed_rpm: Option<f64>,
    /// Time above it, s (`None` without a rated speed).
    pub above_rated_speed_s: Option<f64>,
    /// Largest |motor speed|, rpm.
    pub peak_motor_speed_rpm: f64,
    /// Largest |current|, A.
    pub peak_current_a: f64,
}

/// A rig's limits, per axis, and what a person should be told of them.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LimitReport {
    /// The time one counted step stands for, s.
    pub physics_step_s: f64,
    /// Axes in order.
    pub axes: Vec<AxisLimits>,
    /// One sentence per limit some axis reached; empty when none was.
    pub reached: Vec<String>,
}

const RPM_PER_RAD_S: f64 = 60.0 / core::f64::consts::TAU;

impl LimitReport {
    /// The report of `rig` so far.
    pub fn of<P: Plant>(rig: &SimRig<P>) -> Self {
        let ratings: Vec<(f64, Option<f64>)> = rig
            .drives()
            .iter()
            .map(|d| {
                let m = &d.params().motor;
                (
                    f64::from(m.rated_current_a),
                    m.rated_speed_rpm.map(f64::from),
                )
            })
            .collect();
        Self::from_stats(&rig.stats(), rig.physics_step().as_secs_f64(), &ratings)
    }

    /// The report of `stats` counted in steps of `step_s`, with each axis' rated current
    /// (A) and rated speed (rpm, if known).
    pub fn from_stats(stats: &RigStats, step_s: f64, ratings: &[(f64, Option<f64>)]) -> Self {
        // To the microsecond: a count of 0.1 ms steps, without the float noise of the product.
        let secs = |steps: u64| (steps as f64 * step_s * 1e6).round() / 1e6;
        let axes: Vec<AxisLimits> = ratings
            .iter()
            .enumerate()
            .take(6)
            .map(|(i, &(rated_current_a, rated_speed_rpm))| AxisLimits {
                axis: i + 1,
                current_limited_s: secs(stats.current_limited_steps[i]),
                voltage_limited_s: secs(stats.voltage_limited_steps[i]),
                rated_current_a,
                above_rated_current_s: secs(stats.above_rated_current_steps[i]),
                rated_speed_rpm,
                above_rated_speed_s: rated_speed_rpm
                    .map(|_| secs(stats.above_rated_speed_steps[i])),
                peak_motor_speed_rpm: stats.peak_axis_speed_rad_s[i] * RPM_PER_RAD_S,
                peak_current_a: stats.peak_axis_current_a[i],
            })
            .collect();
        let mut reached = Vec::new();
        let mut say =
            |what: &str, time: &dyn Fn(&AxisLimits) -> f64, extra: &dyn Fn() -> String| {
                let hit: Vec<&AxisLimits> = axes.iter().filter(|a| time(a) > 0.0).collect();
                if hit.is_empty() {
                    return;
                }
                let names: Vec<String> = hit.iter().map(|a| a.axis.to_string()).collect();
                let longest = hit.iter().map(|a| time(a)).fold(0.0, f64::max);
                reached.push(format!(
                    "{what} on axis {} for up to {longest:.3} s{}",
                    names.join(", "),
                    extra()
                ));
            };
        say("current limit held", &|a| a.current_limited_s, &|| {
            String::new()
        });
        say(
            "voltage limit reached (the current loop asked for more than the bridge gives)",
            &|a| a.voltage_limited_s,
            &|| String::new(),
        );
        say("above rated current", &|a| a.above_rated_current_s, &|| {
            let peak = axes.iter().map(|a| a.peak_current_a).fold(0.0, f64::max);
            format!(" (peak {peak:.2} A)")
        });
        say(
            "above rated speed",
            &|a| a.above_rated_speed_s.unwrap_or(0.0),
            &|| {
                let worst = axes
                    .iter()
                    .filter_map(|a| a.rated_speed_rpm.map(|r| (a.peak_motor_speed_rpm, r)))
                    .fold((0.0, 1.0), |best, x| {
                        if x.0 / x.1 > best.0 / best.1 {
                            x
                        } else {
                            best
                        }
                    });
                format!(
                    " (peak {:.0} rpm, {:.2}× the rated {:.0} rpm)",
                    worst.0,
                    worst.0 / worst.1,
                    worst.1
                )
            },
        );
        if stats.voltage_clipped_steps > 0 {
            reached.push(format!(
                "the plant clipped the terminal voltage to the supply for {:.3} s",
                secs(stats.voltage_clipped_steps)
            ));
        }
        LimitReport {
            physics_step_s: step_s,
            axes,
            reached,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_limit_reached_is_said_with_its_axes_and_time() {
        let mut s = RigStats::default();
        s.current_limited_steps[0] = 200;
        s.current_limited_steps[4] = 50;
        s.above_rated_speed_steps[2] = 10_000;
        s.peak_axis_speed_rad_s[2] = 1800.0;
        s.peak_axis_current_a = [3.45, 1.0, 1.0, 1.0, 3.0, 1.0];
        s.above_rated_current_steps[0] = 30;
        let ratings = [(3.4, Some(8200.0)); 6];
        let r = LimitReport::from_stats(&s, 1e-4, &ratings);
        assert_eq!(r.axes.len(), 6);
        assert!((r.axes[0].current_limited_s - 0.02).abs() < 1e-12);
        assert_eq!(r.axes[2].above_rated_speed_s, Some(1.0));
        assert_eq!(
            r.reached,
            [
                "current limit held on axis 1, 5 for up to 0.020 s",
                "above rated current on axis 1 for up to 0.003 s (peak 3.45 A)",
                "above rated speed on axis 3 for up to 1.000 s (peak 17189 rpm, 2.10× the rated 8200 rpm)",
            ]
        );
    }

    #[test]
    fn nothing_reached_says_nothing_and_no_rating_is_no_figure() {
        let s = RigStats::default();
        let r = LimitReport::from_stats(&s, 1e-4, &[(6.0, None); 6]);
        assert!(r.reached.is_empty());
        assert!(r.axes.iter().all(|a| a.above_rated_speed_s.is_none()));
    }
}
