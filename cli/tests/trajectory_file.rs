//! Leader trajectories from files: the shipped example is what its generator writes and
//! loads against the paper rig, and `tether demo` follows a file end to end.
//!
//! `config/trajectories/circle.csv` is written by this test:
//! `TETHER_WRITE_TRAJECTORIES=1 cargo test -p tether-cli --test trajectory_file`.

mod support;

use std::f64::consts::PI;

use support::{root, run_tether, Setup};
use tether_host::teleop::{FileTrajectory, TrajectoryLimits};
use tether_models::stewart::{Geometry, LeaderRig, Legs, Workspace};

const CIRCLE: &str = "config/trajectories/circle.csv";

/// The shipped example: a slow circle of radius 8 mm through the neutral pose, in a plane
/// tilted 30° about x (so x, y and z all move), with a ±0.1 rad yaw in step; one turn in
/// 10 s, a sample every 20 ms.
fn circle_text() -> String {
    circle(0.008, 10.0, 0.1, 0.02)
}

/// One turn of that circle: radius, period, yaw amplitude, sample step.
fn circle(r_m: f64, period_s: f64, yaw_rad: f64, step_s: f64) -> String {
    let tilt = 30f64.to_radians();
    let mut s = format!(
        "# A slow 3-axis circle for the leader (docs/trajectories.md): radius {} mm through\n\
         # the neutral pose, in a plane tilted 30 deg about x, yaw +-{yaw_rad} rad in step; one\n\
         # turn in {period_s} s, a sample every {} ms. Written by cli/tests/trajectory_file.rs.\n\
         t_s,x_m,y_m,z_m,phi_rad,theta_rad,psi_rad\n",
        r_m * 1e3,
        step_s * 1e3
    );
    let n = (period_s / step_s).round() as usize;
    for k in 0..=n {
        let t = k as f64 * step_s;
        let (sn, cs) = (2.0 * PI * t / period_s).sin_cos();
        let (x, d) = (r_m * sn, r_m * (1.0 - cs));
        let (y, z, psi) = (d * tilt.cos(), d * tilt.sin(), yaw_rad * sn);
        s += &format!("{t:.3},{x:.9},{y:.9},{z:.9},0,0,{psi:.9}\n");
    }
    s
}

fn paper_limits() -> TrajectoryLimits {
    let r = LeaderRig::paper();
    TrajectoryLimits {
        workspace: Workspace::new(&r.workspace),
        geometry: Geometry::new(&r.geometry),
        // The demo's bound: the legs' no-load speed at 24 V (leader.max_step allows more).
        max_leg_speed_m_s: 24.0 / r.motor.back_emf_v_s_per_rad * r.leg_m_per_motor_rad(),
    }
}

fn numbers(text: &str) -> Vec<Vec<f64>> {
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("t_s"))
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

#[test]
fn the_shipped_circle_is_what_its_generator_writes_and_it_loads() {
    let path = root().join(CIRCLE);
    let generated = circle_text();
    if std::env::var_os("TETHER_WRITE_TRAJECTORIES").is_some() {
        std::fs::write(&path, &generated).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap();
    // Compared as numbers: another libm may round a last digit differently.
    let (a, b) = (numbers(&committed), numbers(&generated));
    assert_eq!(a.len(), 501);
    assert_eq!(a.len(), b.len());
    for (ra, rb) in a.iter().zip(&b) {
        for (x, y) in ra.iter().zip(rb) {
            assert!((x - y).abs() <= 2e-9, "{ra:?} vs {rb:?}");
        }
    }
    let f = FileTrajectory::parse(&committed, CIRCLE, &paper_limits()).unwrap();
    assert_eq!((f.len(), f.duration_s()), (501, 10.0));
}

#[test]
fn demo_follows_a_file_trajectory_and_holds_its_end() {
    let s = Setup::new(|c| {
        c.replace("phase_duration_s = 5.0", "phase_duration_s = 1.5")
            .replace(
                "pacing = \"lock-step\"",
                "pacing = \"lock-step\"\ntrajectory = { kind = \"file\", path = \"short.csv\" }",
            )
            .replace("  { kind = \"fixed\", lambda = 0.05 },\n", "")
    });
    // A 1 s turn of a smaller circle, then its end (neutral) held for half a second.
    let short = circle(0.002, 1.0, 0.02, 0.01);
    std::fs::write(s.dir.path().join("short.csv"), &short).unwrap();
    let out = run_tether(&s.demo_args());
    assert!(
        out.status.success(),
        "tether demo: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(s.out.join("metrics.json")).unwrap())
            .unwrap();
    let runs = metrics["experiment"]["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 1, "one λ policy");
    assert_eq!(runs[0]["workspace_violations"].as_u64(), Some(0));

    // Phase 1 commanded the legs of the file's pose one period ahead, every cycle.
    let f = FileTrajectory::parse(&short, "short.csv", &paper_limits()).unwrap();
    let geometry = Geometry::new(
        &LeaderRig::load(&root().join("rigs/leader.toml"))
            .unwrap()
            .geometry,
    );
    let csv = std::fs::read_to_string(s.out.join("telemetry-phase1-record.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let cmd: Vec<usize> = (1..=6)
        .map(|i| {
            header
                .iter()
                .position(|c| *c == format!("leader{i}_cmd_m"))
                .unwrap()
        })
        .collect();
    let mut rows = 0;
    for (k, line) in lines.enumerate() {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        let (pose, _) = f.sample(k as f64 * 0.002 + 0.002);
        let legs = Legs::new(&geometry, &pose).lengths_m;
        for i in 0..6 {
            assert!(
                (v[cmd[i]] - legs[i]).abs() < 1e-9,
                "cycle {k}, leg {}: sent {} for {}",
                i + 1,
                v[cmd[i]],
                legs[i]
            );
        }
        rows += 1;
    }
    assert_eq!(rows, 750, "1.5 s at 2 ms");
}
