//! The host's timing figures of a `tether run`, printed at its end: what `timing.json`
//! holds per rig, in the words of the real-time HIL (issue 16): deadline misses and
//! skipped SYNC periods, SYNC jitter, host turnaround (last TPDO in → RPDOs out, less the
//! wait for the deadline), feedback latency (SYNC out → last TPDO in: the simulator's or
//! the drives' answer, with the transport), and in lock-step the speed the cycles ran at.
//! `tools/bench/hil-realtime.sh` reads these lines.

use tether_drivers::cia402::{Summary, TimingStats};

/// µs as text: µs below 10 ms, ms above.
fn us(x: f64) -> String {
    if x.abs() >= 10_000.0 {
        format!("{:.1} ms", x / 1e3)
    } else {
        format!("{x:.0} µs")
    }
}

fn spread(s: &Summary) -> String {
    format!(
        "p50 {}, p99 {}, max {}",
        us(s.p50_us()),
        us(s.p99_us()),
        us(s.max_us)
    )
}

/// Lock-step: simulated time over the wall time spent in the cycles and between them
/// (the cycle call, plus the turnaround that precedes each: together one SYNC period's
/// worth of work). Bring-up is not in it. None without cycles.
pub fn lockstep_speed(t: &TimingStats) -> Option<f64> {
    let wall_us = t.cycle_time.mean_us * t.cycle_time.count as f64
        + t.turnaround.mean_us * t.turnaround.count as f64;
    (t.cycles > 0 && wall_us > 0.0).then(|| t.cycles as f64 * f64::from(t.period_us) / wall_us)
}

/// The lines [`print`] writes, one per rig.
pub fn lines(timing: &[(String, TimingStats)]) -> Vec<String> {
    timing
        .iter()
        .map(|(rig, t)| {
            let mut line = format!("timing {rig}: {} cycles {}", t.cycles, t.pacing);
            if t.pacing == "real_time" {
                let share = 100.0 * t.deadline_misses as f64 / (t.cycles.max(1) as f64);
                line += &format!(
                    ", deadline misses {} ({share:.2} %), skipped periods {}; SYNC jitter {}",
                    t.deadline_misses,
                    t.skipped_cycles,
                    spread(&t.period_jitter)
                );
            }
            line += &format!(
                "; turnaround {}; feedback latency {}; missing feedback {} axis-cycles, send failures {}",
                spread(&t.turnaround),
                spread(&t.feedback_latency),
                t.missing_feedback,
                t.send_failures
            );
            if t.pacing == "lock_step" {
                if let Some(x) = lockstep_speed(t) {
                    line += &format!("; {x:.1}x real time");
                }
            }
            line
        })
        .collect()
}

/// Print the timing lines (stdout, after the tracking table).
pub fn print(timing: &[(String, TimingStats)]) {
    for line in lines(timing) {
        println!("{line}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(pacing: &str) -> TimingStats {
        let mut t = TimingStats {
            bus: "leader".into(),
            pacing: pacing.into(),
            period_us: 2000,
            cycles: 1000,
            deadline_misses: 5,
            skipped_cycles: 2,
            ..TimingStats::default()
        };
        for k in 0..1000 {
            t.period_jitter.add_us(f64::from(k % 100));
            t.turnaround.add_us(50.0);
            t.feedback_latency
                .add_us(if k == 0 { 20_000.0 } else { 300.0 });
            t.cycle_time.add_us(450.0);
        }
        t
    }

    #[test]
    fn real_time_lines_give_misses_jitter_and_turnaround() {
        let l = lines(&[("leader".into(), stats("real_time"))]);
        assert_eq!(l.len(), 1);
        let l = &l[0];
        assert!(l.starts_with("timing leader: 1000 cycles real_time"), "{l}");
        assert!(
            l.contains("deadline misses 5 (0.50 %), skipped periods 2"),
            "{l}"
        );
        assert!(
            l.contains("SYNC jitter p50 49 µs, p99 98 µs, max 99 µs"),
            "{l}"
        );
        assert!(
            l.contains("turnaround p50 50 µs, p99 50 µs, max 50 µs"),
            "{l}"
        );
        assert!(
            l.contains("feedback latency p50 300 µs, p99 300 µs, max 20.0 ms"),
            "{l}"
        );
        assert!(
            !l.contains("real time;") && !l.contains("x real time"),
            "{l}"
        );
    }

    #[test]
    fn lock_step_lines_give_the_speed() {
        let t = stats("lock_step");
        // 1000 cycles of 2 ms in 1000 × (450 + 50) µs: 4x.
        assert!((lockstep_speed(&t).unwrap() - 4.0).abs() < 1e-9);
        let l = &lines(&[("follower".into(), t)])[0];
        assert!(l.ends_with("; 4.0x real time"), "{l}");
        assert!(!l.contains("deadline"), "{l}");
        assert_eq!(lockstep_speed(&TimingStats::default()), None);
    }
}
