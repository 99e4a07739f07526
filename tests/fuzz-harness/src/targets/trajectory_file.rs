//! Leader trajectory files (`run.trajectory = { kind = "file" }`, docs/trajectories.md) from
//! arbitrary text.
//!
//! Invariants: a typed `TrajectoryError` naming the file and a line of the text, or a
//! trajectory whose every sample, between the file's samples too (PCHIP does not
//! overshoot) and after its end, is a finite pose inside the workspace box with a finite
//! rate.

use tether_host::teleop::trajectory::{FileTrajectory, TrajectoryLimits};
use tether_models::stewart::{Geometry, LeaderRig, Workspace};

/// One fuzz input through the target (panics on a broken invariant).
pub fn run(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let r = LeaderRig::paper();
    let limits = TrajectoryLimits {
        workspace: Workspace::new(&r.workspace),
        geometry: Geometry::new(&r.geometry),
        max_leg_speed_m_s: 0.04,
    };
    match FileTrajectory::parse(text, "fuzzed.csv", &limits) {
        Ok(t) => {
            let end = t.duration_s();
            assert!(end.is_finite() && end > 0.0, "duration {end}");
            for k in 0..=64 {
                let at = end * 1.1 * f64::from(k) / 64.0;
                let (pose, rate) = t.sample(at);
                assert!(pose.iter().chain(rate.iter()).all(|x| x.is_finite()));
                assert!(
                    limits.workspace.contains(&pose),
                    "t = {at}: {pose:?} leaves the box"
                );
            }
        }
        Err(e) => {
            assert_eq!(e.file, "fuzzed.csv");
            let lines = text.lines().count().max(1);
            assert!(
                e.line >= 1 && e.line <= lines + 1,
                "line {} of {lines}",
                e.line
            );
            assert!(e.to_string().starts_with("fuzzed.csv: line "), "{e}");
        }
    }
}
