//! `tether demo` end to end, as a user runs it: both rigs simulated in-process, lock-step,
//! both phases; the criteria checked on what it writes.

use std::path::Path;
use std::process::Command;

fn demo(out: &Path, extra: &[&str]) -> serde_json::Value {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let status = Command::new(env!("CARGO_BIN_EXE_tether"))
        .current_dir(&root)
        .args(["demo", "--quiet"])
        .args(extra)
        .arg("--out")
        .arg(out)
        .status()
        .expect("tether runs");
    assert!(status.success(), "tether demo failed: {status}");
    let text = std::fs::read_to_string(out.join("metrics.json")).expect("metrics.json");
    serde_json::from_str(&text).expect("valid JSON")
}

#[test]
fn demo_tracks_within_five_percent_and_is_deterministic() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    // An earlier run's files in the folder go before the run writes (a folder holds one
    // run); a file of the user's stays.
    let stale = [
        "fig7-phase2-9-old.png",
        "telemetry-phase9.csv",
        "bus-x.log",
        "summary.json",
    ];
    for f in stale {
        std::fs::write(a.path().join(f), "stale").unwrap();
    }
    std::fs::write(a.path().join("notes.txt"), "mine").unwrap();
    // Two runs, each a process of its own, the second with the follower's physics on a
    // thread of its own every period: nothing may depend on the wall clock, the scheduler, the thread
    // that ran the physics or the folder.
    let ma = demo(a.path(), &["--physics-thread", "off"]);
    let mb = demo(b.path(), &["--physics-thread", "on"]);
    assert_eq!(ma, mb, "two lock-step runs must give the same metrics.json");
    // The telemetry and the bus logs are identical too, byte for byte: the physics is
    // repeatable, and so is every frame, its time stamp and its place on the bus.
    for f in [
        "telemetry-phase2-2-adaptive.csv",
        "bus-leader.log",
        "bus-follower.log",
    ] {
        let same =
            std::fs::read(a.path().join(f)).unwrap() == std::fs::read(b.path().join(f)).unwrap();
        assert!(same, "{f} differs between --physics-thread off and on");
    }
    assert!(
        a.path().join("timing.json").exists(),
        "wall-clock timing is reported apart"
    );
    for f in &stale[..3] {
        assert!(
            !a.path().join(f).exists(),
            "{f} of an earlier run is still there"
        );
    }
    let summary = std::fs::read_to_string(a.path().join("summary.json")).unwrap();
    assert!(
        summary.contains("\"completed\""),
        "summary.json is this run's"
    );
    assert_eq!(
        std::fs::read_to_string(a.path().join("notes.txt")).unwrap(),
        "mine",
        "a file that is not a run's output is left alone"
    );
    let runs = ma["experiment"]["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 2, "fixed and adaptive λ");
    for r in runs {
        let worst = r["worst_percent"].as_f64().unwrap();
        assert!(worst <= 5.0, "{}: worst axis {worst} % > 5 %", r["damping"]);
        for f in r["files"].as_array().unwrap() {
            let p = a.path().join(f.as_str().unwrap());
            assert!(
                p.metadata().map(|m| m.len() > 1000).unwrap_or(false),
                "{} missing or empty",
                p.display()
            );
        }
        assert_eq!(
            r["telemetry"]["dropped"].as_u64(),
            Some(0),
            "telemetry lines dropped"
        );
    }
    // The limits the run reaches are said: trajectory (80) needs about twice the leader
    // motors' rated speed, and the leader's current loop meets the 24 V supply at peak speed.
    let sims = ma["simulators"].as_array().expect("simulators");
    let leader = &sims
        .iter()
        .find(|s| s[0] == "leader")
        .expect("leader figures")[1]["limits"];
    let reached: Vec<&str> = leader["reached"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r.as_str().unwrap())
        .collect();
    assert!(
        reached.iter().any(|r| r.starts_with("above rated speed")),
        "{reached:?}"
    );
    assert!(
        reached
            .iter()
            .any(|r| r.starts_with("voltage limit reached")),
        "{reached:?}"
    );
    // Legs 1, 2, 4 and 6 run above 8200 rpm for seconds of the 15 s (leg 3 peaks just
    // below it); every leg meets its current limit in the start transients.
    let axes = leader["axes"].as_array().unwrap();
    let above: Vec<f64> = axes
        .iter()
        .map(|a| a["above_rated_speed_s"].as_f64().unwrap())
        .collect();
    assert!(above.iter().filter(|s| **s > 1.0).count() >= 4, "{above:?}");
    assert!(
        axes.iter()
            .all(|a| a["current_limited_s"].as_f64().unwrap() > 0.0),
        "{axes:?}"
    );
    for bus in ["bus-leader.log", "bus-follower.log"] {
        let log = std::fs::read_to_string(a.path().join(bus)).unwrap();
        assert!(log.lines().count() > 10_000, "{bus} too short");
        assert!(
            log.starts_with("(0.000000) vcan"),
            "{bus} is candump -l format"
        );
    }
}

#[test]
fn bad_config_is_exit_2_naming_the_file_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("bad.toml");
    let good =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/demo.toml"))
            .unwrap();
    std::fs::write(&cfg, good.replace("period_us = 2000", "period_us = 20")).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_tether"))
        .args(["demo", "--quiet", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml") && err.contains("run.period_us"),
        "{err}"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_tether"))
        .args(["demo", "--config", "/nonexistent.toml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent.toml"));
}

#[test]
fn bus_load_states_bits_per_cycle_and_load() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = Command::new(env!("CARGO_BIN_EXE_tether"))
        .current_dir(&root)
        .args(["bus-load", "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for bus in v.as_array().unwrap() {
        let load = bus["steady"]["load"].as_f64().unwrap();
        let bits = bus["steady"]["nominal_bits"].as_f64().unwrap();
        // SYNC + 3 packed target frames + 6 feedback frames is at least 1270 bits.
        assert!(bits >= 1270.0, "{bits}");
        assert!(load > 0.5 && load < 1.0, "2 ms on 1 Mbit/s: {load}");
    }
}
