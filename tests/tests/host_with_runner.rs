//! The CiA 402 driver against tether-sim's lock-step runner as a simulator process serves
//! it: the committed leader description on `tether_firmware_sim::sim::inprocess` (its own
//! thread, the runner over the virtual bus), the host on a multi-threaded runtime in
//! wall-clock time. The hand-offs between threads are the point: `tether demo` and the
//! other host tests step their simulators on the host's thread (`sim::stepped`).

use std::f64::consts::TAU;
use std::sync::Arc;

use tether_drivers::cia402::bring_up;
use tether_drivers::{MonotonicClock, VirtualBus};
use tether_firmware_sim::sim::config::{BuiltRig, RigKind, SimRigConfig};
use tether_firmware_sim::sim::inprocess;
use tether_firmware_sim::sim::runner::{Mode, RunOptions};
use tether_hal::axis::{Command, Encoder, MotorDrive};
use tether_hal::cycle::ControlCycle;
use tether_tests::sim::leader_config;

#[tokio::test(flavor = "multi_thread", worker_threads = 1)]
async fn bring_up_and_csp_through_the_in_process_runner() {
    let BuiltRig::Leader(sim_rig) = SimRigConfig::builtin(RigKind::Leader)
        .unwrap()
        .build()
        .unwrap()
    else {
        panic!("the leader description builds a leader");
    };
    let mut config = leader_config(sim_rig.plant());
    // Wall clock: wait up to 1 s for a cycle's TPDOs, not the default 20 ms, so a simulator
    // thread preempted on a loaded machine does not cut a cycle short.
    config.cycle.lockstep_settle_us = 1_000_000;
    let bus = VirtualBus::new("leader");
    let host = bus.endpoint("host");
    let sim = inprocess::spawn(
        sim_rig,
        bus.endpoint("sim"),
        RunOptions::new(Mode::LockStep),
    )
    .expect("sim thread");
    let mut rig = bring_up(host, config, Arc::new(MonotonicClock))
        .await
        .expect("bring-up");
    rig.enable_all().await.expect("enable");
    let start: Vec<f64> = rig.axes().iter().map(|a| a.position().unwrap()).collect();
    let (amp_m, w, period) = (0.002, TAU * 1.0, 0.002);
    let mut prev = start.clone();
    let (mut sum_sq, mut n) = (0.0, 0);
    for k in 0..1000 {
        let t = k as f64 * period;
        let mut cmd = Vec::new();
        for (a, x0) in rig.axes().iter_mut().zip(&start) {
            let x = x0 + amp_m * (w * t).sin();
            a.set_command(Command::Position {
                position: x,
                velocity_ff: 0.0,
            })
            .unwrap();
            cmd.push(x);
        }
        let r = rig.cycle().await.unwrap();
        assert_eq!(r.missing_feedback, 0, "cycle {}", r.index);
        if t > 0.5 {
            for (a, c) in rig.axis_list().iter().zip(&prev) {
                let e = a.position().unwrap() - c;
                sum_sq += e * e;
                n += 1;
            }
        }
        prev = cmd;
    }
    let rms = (sum_sq / n as f64).sqrt();
    let st = rig.stats();
    eprintln!(
        "through the runner: 2 mm at 1 Hz, RMS error {:.2} µm; host wall time per cycle mean \
         {:.0} µs (feedback latency {:.0} µs, turnaround {:.0} µs)",
        rms * 1e6,
        st.cycle_time.mean_us,
        st.feedback_latency.mean_us,
        st.turnaround.mean_us
    );
    assert!(rms < 5e-6, "RMS {rms}");
    let report = sim.stop().expect("runner ran cleanly");
    assert!(
        report.rig.steps >= 1000 * 20,
        "{} physics steps",
        report.rig.steps
    );
}
