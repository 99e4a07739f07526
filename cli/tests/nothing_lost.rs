//! Nothing lost: `tether demo` interrupted by SIGINT or SIGTERM, stopped by a fault, or
//! with a worker (a simulator) panicking, leaves complete telemetry lines and parseable bus
//! logs whose counts match `summary.json`, which says how the run ended; the exit code
//! tells a fault stop (1) from an interrupt (128 + the signal: 130 SIGINT, 143 SIGTERM).

mod support;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use support::{root, run_tether, Setup};

fn summary(out: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(out.join("summary.json")).expect("summary.json written");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

/// `summary.json`'s counts match the files, every line of which is complete.
fn outputs_are_complete(out: &Path, s: &serde_json::Value) {
    let telemetry = s["telemetry"].as_array().expect("telemetry list");
    assert!(!telemetry.is_empty(), "{s}");
    for t in telemetry {
        let name = t["file"].as_str().unwrap();
        let text = std::fs::read_to_string(out.join(name)).expect("telemetry file");
        assert!(text.ends_with('\n'), "{name}: the last line is cut");
        let mut lines = text.lines();
        let columns = lines.next().expect("header").split(',').count();
        let mut n = 0;
        for (k, line) in lines.enumerate() {
            assert_eq!(line.split(',').count(), columns, "{name} line {}", k + 2);
            n += 1;
        }
        assert_eq!(Some(n), t["lines"]["written"].as_u64(), "{name}");
        assert_eq!(t["lines"]["dropped"].as_u64(), Some(0), "{name}");
    }
    let logs = s["bus_logs"].as_array().expect("bus log list");
    assert_eq!(logs.len(), 2, "{s}");
    for l in logs {
        let name = l["file"].as_str().unwrap();
        let text = std::fs::read_to_string(out.join(name)).expect("bus log");
        assert!(text.ends_with('\n'), "{name}: the last line is cut");
        let mut n = 0u64;
        for line in text.lines() {
            assert!(candump_line(line), "{name}: `{line}` is not candump -l");
            n += 1;
        }
        assert!(n > 100, "{name}: {n} frames");
        assert_eq!(Some(n), l["lines"]["written"].as_u64(), "{name}");
    }
}

/// `(SECONDS.MICROS) vcanN ID#HEXDATA`.
fn candump_line(line: &str) -> bool {
    let Some((stamp, rest)) = line.split_once(' ') else {
        return false;
    };
    let stamp_ok = stamp.starts_with('(')
        && stamp.ends_with(')')
        && stamp[1..stamp.len() - 1]
            .split_once('.')
            .is_some_and(|(s, us)| s.parse::<u64>().is_ok() && us.len() == 6);
    let Some((iface, frame)) = rest.split_once(' ') else {
        return false;
    };
    let Some((id, data)) = frame.split_once('#') else {
        return false;
    };
    let hex = |s: &str| s.chars().all(|c| c.is_ascii_hexdigit());
    stamp_ok
        && iface.starts_with("vcan")
        && id.len() == 3
        && hex(id)
        && data.len() % 2 == 0
        && data.len() <= 16
        && hex(data)
}

fn interrupt_with(signal: &str, code: i32) {
    // Long phases: the signal surely comes mid-run.
    let s = Setup::new(|c| c.replace("phase_duration_s = 5.0", "phase_duration_s = 30.0"));
    let child = Command::new(env!("CARGO_BIN_EXE_tether"))
        .current_dir(root())
        .args(s.demo_args())
        .stderr(Stdio::piped())
        .spawn()
        .expect("tether starts");
    std::thread::sleep(Duration::from_millis(500));
    let sent = Command::new("kill")
        .args([&format!("-{signal}"), &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(sent.success());
    let t0 = Instant::now();
    let out = child.wait_with_output().expect("tether ends");
    let err = String::from_utf8_lossy(&out.stderr);
    eprintln!(
        "{signal}: ended {:?} after the signal: {}",
        t0.elapsed(),
        err.trim()
    );
    assert_eq!(out.status.code(), Some(code), "{err}");
    assert!(err.contains("interrupted"), "{err}");
    let sum = summary(&s.out);
    assert_eq!(sum["outcome"], "interrupted", "{sum}");
    assert_eq!(sum["exit_code"], code);
    // Both rigs were brought to rest and disabled.
    assert!(
        sum["safe_stop"]["at_rest_after"].as_u64().is_some(),
        "{sum}"
    );
    assert!(
        !s.out.join("metrics.json").exists(),
        "no metrics for a run that did not end"
    );
    outputs_are_complete(&s.out, &sum);
}

#[test]
fn sigint_leaves_complete_outputs_and_exit_130() {
    interrupt_with("INT", 130);
}

#[test]
fn sigterm_leaves_complete_outputs_and_exit_143() {
    interrupt_with("TERM", 143);
}

#[test]
fn a_fault_stop_is_exit_1_naming_bus_and_node_with_outputs_flushed() {
    // Leader node 3 stops answering 1 s into phase 1 (sim file `[faults]`).
    let s = Setup::new(|c| c.to_string()).with_leader_sim(|t| {
        t.replace("[faults]", "[faults]\nsilent = [{ node = 3, at_s = 1.0 }]")
    });
    let out = run_tether(&s.demo_args());
    let err = String::from_utf8_lossy(&out.stderr);
    eprintln!("{}", err.trim());
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("leader rig on bus `leader/host`, node 3: not answering"),
        "names the bus and the node: {err}"
    );
    let sum = summary(&s.out);
    assert_eq!(sum["outcome"], "stopped", "{sum}");
    assert_eq!(sum["exit_code"], 1);
    assert!(sum["error"].as_str().unwrap().contains("node 3"), "{sum}");
    let lost = &sum["host"][0]["lost"];
    assert_eq!(lost, &serde_json::json!([[3, "NoFeedback"]]), "{sum}");
    assert!(
        sum["safe_stop"]["quick_stopped_after"].as_u64().is_some(),
        "{sum}"
    );
    assert!(!s.out.join("metrics.json").exists());
    outputs_are_complete(&s.out, &sum);
}

#[test]
fn a_panicking_follower_simulator_is_caught_too() {
    let s = Setup::new(|c| c.to_string());
    let mut args = s.demo_args();
    args.extend(["--inject-panic", "follower-sim@0.5"]);
    let out = run_tether(&args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("the follower simulator panicked"), "{err}");
    let sum = summary(&s.out);
    assert_eq!(sum["outcome"], "stopped", "{sum}");
    assert!(
        sum["simulators"][1]["error"]
            .as_str()
            .is_some_and(|e| e.contains("panicked")),
        "{sum}"
    );
    assert_eq!(sum["safe_stop"]["unreachable"][0][0], "follower", "{sum}");
    outputs_are_complete(&s.out, &sum);
}

#[test]
fn a_panicking_simulator_is_exit_1_with_outputs_flushed() {
    let s = Setup::new(|c| c.to_string());
    let mut args = s.demo_args();
    args.extend(["--inject-panic", "leader-sim@0.5"]);
    let out = run_tether(&args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("the leader simulator panicked"), "{err}");
    let sum = summary(&s.out);
    assert_eq!(sum["outcome"], "stopped", "{sum}");
    assert!(
        sum["simulators"][0]["error"]
            .as_str()
            .is_some_and(|e| e.contains("panicked")),
        "{sum}"
    );
    // The follower was still reachable: it was quick-stopped; the leader's bus was not.
    let stop = &sum["safe_stop"];
    assert_eq!(stop["unreachable"][0][0], "leader", "{sum}");
    assert!(stop["quick_stopped_after"].as_u64().is_some(), "{sum}");
    outputs_are_complete(&s.out, &sum);
}

#[test]
fn frame_loss_in_process_retries_bring_up_and_stops_at_the_first_lost_sync() {
    // 1 % of the leader's frames lost each way from boot on. Bring-up must retry its SDO
    // transfers (on the stepped bus a lost answer leaves the bus settled at once, and that
    // wait counts as the time-out having passed: it once spun for ever instead). The
    // figures are those of tether-sim across processes with the same seed and rate
    // (docs/fault-matrix.md): the stepper and the runner drop the same frames.
    let s = Setup::new(|c| c.to_string())
        .with_leader_sim(|t| t.replace("[faults]", "[faults]\ndrop_rate = 0.01"));
    let started = Instant::now();
    let out = run_tether(&s.demo_args());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        started.elapsed() < Duration::from_secs(60),
        "no wait is waited out"
    );
    assert!(
        err.contains("no drive answered SYNC 106 and none will"),
        "{err}"
    );
    let sum = summary(&s.out);
    assert_eq!(sum["outcome"], "stopped", "{sum}");
    assert_eq!(sum["host"][0]["sdo_retries"], 4, "{sum}");
    assert_eq!(sum["host"][1]["sdo_retries"], 0, "{sum}");
    assert_eq!(sum["simulators"][0]["dropped_in"], 10, "{sum}");
    assert_eq!(sum["simulators"][0]["dropped_out"], 19, "{sum}");
    assert!(
        sum["safe_stop"]["at_rest_after"].as_u64().is_some(),
        "{sum}"
    );
    outputs_are_complete(&s.out, &sum);
}
