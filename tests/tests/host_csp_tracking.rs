//! CSP through the HAL: the host controller's view (`ControlCycle`, `MotorDrive`,
//! `Encoder`) of six Stewart legs following a slow sine (a heave of the platform), the
//! drives interpolating between 2 ms SYNCs over 0x1006.

use std::f64::consts::TAU;
use tether_drivers::cia402::bring_up;
use tether_hal::axis::{Command, DriveState, Encoder, MotorDrive};
use tether_hal::cycle::ControlCycle;
use tether_models::plant::Plant;
use tether_tests::sim::{leader_config, leader_sim, stepped, stepped_clock, with_rig};

#[tokio::test(start_paused = true)]
async fn csp_tracks_a_slow_sine_on_all_six_legs() {
    let sim_rig = leader_sim();
    let config = leader_config(sim_rig.plant());
    let bus = stepped(sim_rig);
    let mut rig = bring_up(&*bus, config, stepped_clock(&bus))
        .await
        .expect("bring-up");
    rig.enable_all().await.expect("enable");
    for a in rig.axes() {
        assert_eq!(a.status().state, DriveState::Enabled);
    }
    let start: Vec<f64> = rig.axes().iter().map(|a| a.position().unwrap()).collect();

    // 4 mm amplitude at 0.5 Hz: 12.6 mm/s peak leg speed, 25 µm per cycle.
    let (amp_m, w) = (0.004, TAU * 0.5);
    let period = 0.002;
    let cycles = 3000;
    let mut prev_cmd = start.clone();
    let (mut sum_sq, mut n, mut max_err) = (0.0f64, 0usize, 0.0f64);
    let mut peak_current_a = 0.0f64;
    for k in 0..cycles {
        let t = k as f64 * period;
        let mut cmd = Vec::with_capacity(6);
        for (a, x0) in rig.axes().iter_mut().zip(&start) {
            let x = x0 + amp_m * (w * t).sin();
            a.set_command(Command::Position {
                position: x,
                velocity_ff: amp_m * w * (w * t).cos(),
            })
            .expect("in limits");
            cmd.push(x);
        }
        let report = rig.cycle().await.expect("cycle");
        assert_eq!(report.missing_feedback, 0, "cycle {k}");
        // This cycle's sample was taken at its SYNC, when the drive had just reached the
        // target sent one cycle earlier.
        if t > 0.5 {
            for (a, c) in rig.axes().iter().zip(&prev_cmd) {
                let e = a.position().unwrap() - c;
                sum_sq += e * e;
                n += 1;
                max_err = max_err.max(e.abs());
                peak_current_a = peak_current_a.max(a.status().current_a.abs());
            }
        }
        prev_cmd = cmd;
    }
    let rms = (sum_sq / n as f64).sqrt();
    eprintln!(
        "CSP sine {:.0} mm at 0.5 Hz, 6 legs, 2 ms lock-step: position error vs the target \
         one cycle earlier RMS {:.2} µm, max {:.2} µm (one count = {:.3} µm); peak current {:.2} A",
        amp_m * 1e3,
        rms * 1e6,
        max_err * 1e6,
        rig.axis_list()[0].scaling().position(1) * 1e6
            - rig.axis_list()[0].scaling().position(0) * 1e6,
        peak_current_a,
    );
    // A one-cycle timing slip alone would show as 25 µm.
    assert!(rms < 5e-6, "RMS {rms}");
    assert!(max_err < 10e-6, "max {max_err}");

    // Hold the last targets (not the last samples: re-commanding what was measured creeps
    // under load), then the host's reading agrees with the plant's leg lengths.
    for _ in 0..250 {
        for (a, c) in rig.axes().iter_mut().zip(&prev_cmd) {
            a.set_command(Command::Position {
                position: *c,
                velocity_ff: 0.0,
            })
            .unwrap();
        }
        rig.cycle().await.unwrap();
    }
    for (i, a) in rig.axis_list().iter().enumerate() {
        let host = a.sample().unwrap().position;
        let truth = with_rig(&bus, |s| s.plant().axis_position(i));
        assert!(
            (host - truth).abs() < 0.1e-6, // about 3 counts
            "axis {i}: host {host} m, plant {truth} m"
        );
    }
    assert_eq!(rig.stats().missing_feedback, 0);
}
