//! Bad input to `tether`: every broken configuration, rig file or argument is refused with
//! exit code 2 and a message naming the file and the key (or the argument) and what was
//! expected — and nothing is half-started: no output folder, no bus log, no frame sent.

mod support;

use std::path::Path;
use std::process::Output;

use support::{run_tether, Setup};

/// Exit 2, a message containing every one of `needles`, and no output folder.
fn refused(out: &Output, setup: &Setup, needles: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "exit code; stderr: {err}");
    for n in needles {
        assert!(err.contains(n), "the message names `{n}`: {err}");
    }
    assert!(
        !setup.out.exists(),
        "nothing half-started: {} exists",
        setup.out.display()
    );
    eprintln!("refused as expected: {}", err.trim());
}

fn demo(setup: &Setup) -> Output {
    run_tether(&setup.demo_args())
}

#[test]
fn an_unknown_key_names_the_file_the_line_and_the_key() {
    let s = Setup::new(|c| {
        c.replace(
            "pacing = \"lock-step\"",
            "pacing = \"lock-step\"\nperod_us = 3",
        )
    });
    refused(
        &demo(&s),
        &s,
        &["run.toml", "line 13", "unknown field `perod_us`"],
    );
}

#[test]
fn a_wrong_type_names_the_key_and_the_type_expected() {
    let s = Setup::new(|c| c.replace("period_us = 2000", "period_us = \"fast\""));
    refused(
        &demo(&s),
        &s,
        &["run.toml", "period_us = \"fast\"", "expected u32"],
    );
}

#[test]
fn out_of_range_numbers_name_the_key_and_the_range() {
    let s = Setup::new(|c| c.replace("period_us = 2000", "period_us = 20"));
    refused(
        &demo(&s),
        &s,
        &["run.toml", "run.period_us", "500..=100000"],
    );
    let s = Setup::new(|c| c.replacen("max_step = 0.001", "max_step = -1.0", 1));
    refused(&demo(&s), &s, &["run.toml", "leader.max_step", "found -1"]);
    let s = Setup::new(|c| c.replace("phase_duration_s = 5.0", "phase_duration_s = 0.5"));
    refused(&demo(&s), &s, &["run.phase_duration_s", "> 1 s"]);
    // With (80), phase 1 must end at the neutral pose phase 2 starts from.
    let s = Setup::new(|c| c.replace("phase_duration_s = 5.0", "phase_duration_s = 7.0"));
    refused(
        &demo(&s),
        &s,
        &[
            "run.phase_duration_s",
            "whole periods of trajectory (80)",
            "found 7",
        ],
    );
}

#[test]
fn a_sync_period_between_two_physics_steps_names_the_key_and_the_step() {
    // 2050 µs is in range but not a whole number of the drives' 100 µs loop steps: the
    // drives would refuse it at bring-up (0x1006); in-process it is refused before that.
    let s = Setup::new(|c| c.replace("period_us = 2000", "period_us = 2050"));
    refused(
        &demo(&s),
        &s,
        &[
            "run.toml",
            "key `run.period_us`",
            "`leader.sim`'s physics steps (100 µs)",
            "found 2050 µs",
        ],
    );
}

#[test]
fn a_cycle_the_bus_cannot_carry_is_refused_naming_the_key_and_the_load() {
    // 1 ms: one cycle's 1435 bits take 1.435 ms of the bus at 1 Mbit/s.
    let s = Setup::new(|c| c.replace("period_us = 2000", "period_us = 1000"));
    refused(
        &demo(&s),
        &s,
        &[
            "run.toml",
            "key `run.period_us`",
            "the leader bus needs",
            "1.357 ms on the wire of every 1.0 ms SYNC period at 1000 kbit/s: 135.7 % of the bus",
            "more than run.max_bus_load_percent = 100 %",
        ],
    );
    // A lower ceiling refuses the default period too, and a ceiling over 100 % is no ceiling.
    let s = Setup::new(|c| c.replace("pacing = ", "max_bus_load_percent = 50.0\npacing = "));
    refused(
        &demo(&s),
        &s,
        &[
            "key `run.period_us`",
            "more than run.max_bus_load_percent = 50 %",
        ],
    );
    let s = Setup::new(|c| c.replace("pacing = ", "max_bus_load_percent = 150.0\npacing = "));
    refused(
        &demo(&s),
        &s,
        &["key `run.max_bus_load_percent`", "(0, 100] %"],
    );
}

#[test]
fn a_missing_rig_file_names_the_key_that_names_it() {
    let s = Setup::new(|c| c.replace("leader-sim.toml", "no-such-sim.toml"));
    refused(
        &demo(&s),
        &s,
        &[
            "run.toml",
            "key `leader.sim`",
            "no-such-sim.toml",
            "cannot read",
        ],
    );
}

#[test]
fn a_bad_sim_file_names_the_sim_file_and_its_key() {
    let s = Setup::new(|c| c.to_string())
        .with_leader_sim(|t| t.replace("supply_v = 24.0", "supply_v = -24.0"));
    refused(&demo(&s), &s, &["leader-sim.toml", "key `supply_v`", "> 0"]);
    let s = Setup::new(|c| c.to_string())
        .with_leader_sim(|t| t.replace("[faults]", "[faults]\ndrop_rate = 2.0"));
    refused(
        &demo(&s),
        &s,
        &["leader-sim.toml", "faults.drop_rate", "0–1"],
    );
    let s = Setup::new(|c| c.to_string())
        .with_leader_sim(|t| t.replace("[faults]", "[faults]\nsilent = [{ node = 9 }]"));
    refused(
        &demo(&s),
        &s,
        &["leader-sim.toml", "faults.silent[0].node", "found 9"],
    );
    let s = Setup::new(|c| c.to_string()).with_leader_sim(|t| {
        t.replace(
            "node_ids = [1, 2, 3, 4, 5, 6]",
            "node_ids = [1, 2, 3, 4, 5, 200]",
        )
    });
    refused(&demo(&s), &s, &["leader-sim.toml", "node_ids[5]", "1–127"]);
}

#[test]
fn host_settings_of_a_rig_file_name_the_file_and_the_key() {
    // A margin that leaves a leg no travel between its soft limits.
    let s = Setup::new(|c| c.to_string())
        .with_leader_sim(|t| t.replace("soft_limit_margin_m = 0.001", "soft_limit_margin_m = 0.2"));
    refused(
        &demo(&s),
        &s,
        &[
            "leader-sim.toml",
            "key `host.soft_limit_margin_m`",
            "axis 1",
        ],
    );
    // The follower's margin is in degrees; a length there is the wrong rig's key.
    let s = Setup::new(|c| c.to_string()).with_follower_sim(|t| {
        t.replace("soft_limit_margin_deg = 2.0", "soft_limit_margin_m = 0.001")
    });
    refused(
        &demo(&s),
        &s,
        &[
            "follower-sim.toml",
            "host.soft_limit_margin_m",
            "soft_limit_margin_deg",
        ],
    );
    let s = Setup::new(|c| c.to_string())
        .with_leader_sim(|t| t.replace("enable_timeout_s = 1.0", "enable_timeout_s = 0.0"));
    refused(
        &demo(&s),
        &s,
        &["leader-sim.toml", "host.enable_timeout_s", "> 0"],
    );
}

#[test]
fn a_node_id_the_bus_cannot_have_is_refused_before_any_frame() {
    // 127 is the host's heartbeat id: only the rig bus check can see it, and it runs
    // before the simulators start.
    let s = Setup::new(|c| c.to_string()).with_leader_sim(|t| {
        t.replace(
            "node_ids = [1, 2, 3, 4, 5, 6]",
            "node_ids = [1, 2, 3, 4, 5, 127]",
        )
    });
    refused(
        &demo(&s),
        &s,
        &[
            "leader-sim.toml",
            "axes[5].node_id",
            "host's own heartbeat id",
        ],
    );
}

#[test]
fn a_bad_plant_file_names_the_plant_file_and_its_key() {
    let s = Setup::new(|c| c.to_string())
        .with_leader_plant(|t| t.replace("min_length_m = 0.185", "min_length_m = \"short\""));
    refused(
        &demo(&s),
        &s,
        &["leader.toml", "min_length_m", "key `plant`"],
    );
}

#[test]
fn the_wrong_transport_for_the_command_names_the_key() {
    let s = Setup::new(|c| {
        c.replacen(
            "{ kind = \"in-process\" }",
            "{ kind = \"socketcan\", interface = \"vcan0\" }",
            1,
        )
    });
    refused(
        &demo(&s),
        &s,
        &["run.toml", "key `leader.transport`", "tether run"],
    );
    let s = Setup::new(|c| c.to_string());
    let out = run_tether(&[
        "run",
        "--quiet",
        "--config",
        s.config_str(),
        "--out",
        s.out_str(),
    ]);
    refused(&out, &s, &["key `leader.transport`", "tether demo"]);
}

#[test]
fn a_missing_can_interface_is_refused_before_the_output_folder() {
    let s = Setup::new(|c| {
        c.replace(
            "{ kind = \"in-process\" }",
            "{ kind = \"socketcan\", interface = \"tethercan9\" }",
        )
    });
    let out = run_tether(&[
        "run",
        "--quiet",
        "--config",
        s.config_str(),
        "--out",
        s.out_str(),
    ]);
    refused(&out, &s, &["tethercan9"]);
}

#[test]
fn bad_arguments_name_the_argument_and_what_it_takes() {
    let s = Setup::new(|c| c.to_string());
    let mut args = s.demo_args();
    args.extend(["--overrun", "sometimes"]);
    refused(&run_tether(&args), &s, &["--overrun", "`skip` or `stop`"]);
    let mut args = s.demo_args();
    args.extend(["--inject-panic", "the-host"]);
    refused(
        &run_tether(&args),
        &s,
        &["--inject-panic", "leader-sim@SECONDS"],
    );
    let out = run_tether(&["demo", "--config", s.config_str(), "--frobnicate"]);
    refused(&out, &s, &["--frobnicate"]);
    let out = run_tether(&["drive", "--bus", "vcan0", "200", "status"]);
    refused(&out, &s, &["200", "<NODE>"]);
    let out = run_tether(&["sdo", "--bus", "vcan0", "3", "read", "0x1FFFF"]);
    refused(&out, &s, &["0x1FFFF"]);
    let out = run_tether(&["bus-load", "--config", "/nonexistent/run.toml"]);
    refused(&out, &s, &["/nonexistent/run.toml", "cannot read"]);
}

#[test]
fn an_output_folder_that_cannot_be_made_is_bad_input() {
    let s = Setup::new(|c| c.to_string());
    let file = s.dir.path().join("a-file");
    std::fs::write(&file, "not a folder").unwrap();
    let out = run_tether(&[
        "demo",
        "--quiet",
        "--config",
        s.config_str(),
        "--out",
        file.join("out").to_str().unwrap(),
    ]);
    refused(&out, &s, &["cannot create the output folder", "a-file/out"]);
    assert!(Path::new(&file).is_file());
}

/// The demo configuration with `run.trajectory` naming `traj.csv`, written with `csv`.
fn with_trajectory(csv: &str) -> Setup {
    let s = Setup::new(|c| {
        c.replace(
            "pacing = \"lock-step\"",
            "pacing = \"lock-step\"\ntrajectory = { kind = \"file\", path = \"traj.csv\" }",
        )
    });
    std::fs::write(s.dir.path().join("traj.csv"), csv).expect("write traj.csv");
    s
}

const TRAJ_HEADER: &str = "t_s,x_m,y_m,z_m,phi_rad,theta_rad,psi_rad\n";

#[test]
fn a_trajectory_file_with_a_bad_header_names_file_line_and_column() {
    let s = with_trajectory(
        "# leader path\nt_s,x_m,y_m,z_mm,phi_rad,theta_rad,psi_rad\n0,0,0,0,0,0,0\n",
    );
    refused(
        &demo(&s),
        &s,
        &[
            "run.toml: key `run.trajectory.path`",
            "traj.csv: line 2",
            "header column 4: expected `z_m`",
            "found `z_mm`",
        ],
    );
}

#[test]
fn a_trajectory_time_going_back_names_file_line_and_column() {
    let s = with_trajectory(&format!(
        "{TRAJ_HEADER}0,0,0,0,0,0,0\n1,0.001,0,0,0,0,0\n0.5,0.001,0,0,0,0,0\n2,0,0,0,0,0,0\n"
    ));
    refused(
        &demo(&s),
        &s,
        &[
            "traj.csv: line 4",
            "column `t_s`",
            "after the previous sample's 1 s, found 0.5 s",
        ],
    );
}

#[test]
fn a_trajectory_sample_outside_the_workspace_names_file_line_and_column() {
    let s = with_trajectory(&format!(
        "{TRAJ_HEADER}0,0,0,0,0,0,0\n2,0,0,0,0,0,0.3\n4,0,0,0,0,0,0.4\n6,0,0,0,0,0,0\n"
    ));
    refused(
        &demo(&s),
        &s,
        &[
            "traj.csv: line 4",
            "column `psi_rad`",
            "outside the leader workspace",
            "found 0.4 rad (22.92°)",
        ],
    );
}

#[test]
fn a_trajectory_the_config_cannot_use_names_the_key() {
    // Missing file.
    let s = Setup::new(|c| {
        c.replace(
            "pacing = \"lock-step\"",
            "pacing = \"lock-step\"\ntrajectory = { kind = \"file\", path = \"none.csv\" }",
        )
    });
    refused(
        &demo(&s),
        &s,
        &["key `run.trajectory.path`", "none.csv", "cannot read"],
    );
    // Unknown kind.
    let s = Setup::new(|c| {
        c.replace(
            "pacing = \"lock-step\"",
            "pacing = \"lock-step\"\ntrajectory = { kind = \"spline\" }",
        )
    });
    refused(&demo(&s), &s, &["run.toml", "unknown variant `spline`"]);
    // Longer than the phase: phase 2 would not start at neutral.
    let s = with_trajectory(&format!(
        "{TRAJ_HEADER}0,0,0,0,0,0,0\n3,0.001,0,0,0,0,0\n6,0,0,0,0,0,0\n"
    ));
    refused(
        &demo(&s),
        &s,
        &["key `run.phase_duration_s`", "traj.csv, 6 s", "found 5"],
    );
    // Too fast for the legs: the limit and where it comes from.
    let s = with_trajectory(&format!(
        "{TRAJ_HEADER}0,0,0,0,0,0,0\n1,0,0,0,0,0,0\n1.1,0.015,0,0,0,0,0\n3,0,0,0,0,0,0\n"
    ));
    refused(
        &demo(&s),
        &s,
        &["traj.csv: line 4", "leg", "no-load speed at 24 V"],
    );
}
