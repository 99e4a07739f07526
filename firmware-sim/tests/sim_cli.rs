//! The `tether-sim` binary's answers to bad input: exit code 2 and a message that names
//! what is wrong (the interface, the file and key, the flag).

use std::process::{Command, Output};

fn tether_sim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tether-sim"))
        .args(args)
        .output()
        .expect("tether-sim runs")
}

fn fails_with(args: &[&str], code: i32, needles: &[&str]) {
    let out = tether_sim(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "{args:?}: {stderr}");
    for n in needles {
        assert!(stderr.contains(n), "{args:?}: `{n}` not in: {stderr}");
    }
    assert!(out.stdout.is_empty(), "nothing claims to be ready");
}

#[test]
fn a_missing_interface_exits_2_and_names_it() {
    fails_with(&["--rig", "leader", "--bus", "nosuch0"], 2, &["`nosuch0`"]);
    fails_with(
        &["--follower-bus", "nosuch1"],
        2,
        &["`nosuch1`", "follower"],
    );
}

#[test]
fn a_bad_rig_file_exits_2_and_names_the_file_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let builtin = include_str!("../../rigs/leader-sim.toml");
    std::fs::write(
        dir.path().join("leader.toml"),
        include_str!("../../rigs/leader.toml"),
    )
    .unwrap();

    let path = dir.path().join("bad-value.toml");
    let text = builtin.replace("physics_step_s = 100e-6", "physics_step_s = -1.0");
    std::fs::write(&path, text).unwrap();
    let p = path.to_str().unwrap();
    fails_with(
        &["--rig-file", p, "--bus", "vcan0"],
        2,
        &["bad-value.toml", "`physics_step_s`"],
    );

    let path = dir.path().join("unknown-key.toml");
    let text = builtin.replace("kp = 100.0", "kpp = 100.0");
    std::fs::write(&path, text).unwrap();
    let p = path.to_str().unwrap();
    fails_with(
        &["--rig-file", p, "--bus", "vcan0"],
        2,
        &["unknown-key.toml", "unknown field `kpp`"],
    );

    let path = dir.path().join("no-plant.toml");
    let text = builtin.replace("plant = \"leader.toml\"", "plant = \"missing.toml\"");
    std::fs::write(&path, text).unwrap();
    let p = path.to_str().unwrap();
    fails_with(
        &["--rig-file", p, "--bus", "vcan0"],
        2,
        &["no-plant.toml", "key `plant`", "missing.toml"],
    );
}

#[test]
fn bad_flags_exit_2_and_say_which() {
    fails_with(&["--rig", "leader"], 2, &["no bus for the leader rig"]);
    fails_with(
        &["--rig", "stewart", "--bus", "vcan0"],
        2,
        &["unknown rig `stewart`"],
    );
    fails_with(&[], 2, &["no rig to simulate"]);
    fails_with(
        &["--rig", "leader", "--bus", "vcan0", "--silent-node", "9"],
        2,
        &["faults.silent[0].node"],
    );
    fails_with(
        &[
            "--rig",
            "leader",
            "--bus",
            "vcan0",
            "--over-current",
            "2@soon",
        ],
        2,
        &["2@soon"],
    );
    fails_with(
        &["--rig", "leader", "--bus", "vcan0", "--period-ms", "0"],
        2,
        &["--period-ms"],
    );
    // The drives step in 0.1 ms; 2.05 ms would run each cycle short (before any bus opens).
    fails_with(
        &["--rig", "leader", "--bus", "vcan0", "--period-ms", "2.05"],
        2,
        &[
            "--period-ms 2.05",
            "leader rig's physics steps (0.1 ms",
            "20.500 steps",
        ],
    );
    fails_with(&["--mode", "fast", "--rig", "leader"], 2, &["fast"]);
}
