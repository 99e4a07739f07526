//! The follower's tuning (rigs/follower-sim.toml) through the drive firmware and CANopen:
//! CSP holds the rest pose against gravity, CSP tracks smooth joint trajectories, CSV
//! velocity steps settle within the stated times.

mod support;

use support::{follower, Bench};
use tether_hal::time::Duration;
use tether_models::plant::Plant;
use tether_models::puma::FollowerPlant;

fn sci(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x:.2e}")).collect();
    format!("[{}]", parts.join(", "))
}

const PERIOD: Duration = Duration::from_millis(1);

fn counts_per_motor_rad(b: &Bench<FollowerPlant>) -> f64 {
    f64::from(b.rig.settings().counts_per_revolution) / std::f64::consts::TAU
}

fn enabled_bench() -> Bench<FollowerPlant> {
    let mut b = Bench::new(follower());
    for id in 1..=6 {
        b.write_ok(id, 0x1006, 0, &1000u32.to_le_bytes());
    }
    b.nmt_start_all();
    b
}

/// Joint 2 may move at most this far from the rest pose while CSP holds it (rad): about
/// 2 encoder counts at the motor (16 384 counts/rev, gear 107.8).
const HOLD_PEAK_RAD: f64 = 1e-4;
/// ... and must end within this of it after 2 s (rad).
const HOLD_FINAL_RAD: f64 = 2e-5;

#[test]
fn csp_holds_the_rest_pose_against_gravity_for_two_seconds() {
    let mut b = enabled_bench();
    let rest = *b.rig.plant().joint_angles();
    // The brakes held the arm while the drives were disabled.
    assert_eq!(b.rig.brakes(), 0x3F);
    for id in 1..=6 {
        b.enable(id);
    }
    assert_eq!(b.rig.brakes(), 0, "enabled drives release their brakes");
    let mut peak = [0.0f64; 6];
    for _ in 0..2000 {
        b.run_for(PERIOD, Some(PERIOD));
        for (j, p) in peak.iter_mut().enumerate() {
            *p = p.max((b.rig.plant().joint_angles()[j] - rest[j]).abs());
        }
    }
    let end: Vec<f64> = (0..6)
        .map(|j| b.rig.plant().joint_angles()[j] - rest[j])
        .collect();
    eprintln!(
        "CSP hold 2 s: peak |q − q_rest| per joint {} rad, final {} rad",
        sci(&peak),
        sci(&end)
    );
    eprintln!("stats {:?}", b.rig.stats());
    assert!(peak[1] < HOLD_PEAK_RAD, "joint 2 peak {:.3e} rad", peak[1]);
    assert!(
        end[1].abs() < HOLD_FINAL_RAD,
        "joint 2 final {:.3e} rad",
        end[1]
    );
    for (j, p) in peak.iter().enumerate() {
        assert!(*p < 1e-3, "joint {} peak {p:.3e} rad", j + 1);
    }
}

#[test]
fn csp_tracks_smooth_joint_sines_on_all_six_axes() {
    let mut b = enabled_bench();
    for id in 1..=6 {
        b.enable(id);
    }
    let cpr = counts_per_motor_rad(&b);
    let start: Vec<i64> = b.rig.drives().iter().map(|d| d.position_counts()).collect();
    let q0 = *b.rig.plant().joint_angles();
    // q0 + A (1 − cos ωt), A = 0.15 rad at 0.25 Hz on every joint: starts at rest, swings
    // 0.3 rad, up to 0.24 rad/s and 0.37 rad/s² at the joint.
    let (amp, w) = (0.15f64, std::f64::consts::TAU * 0.25);
    let gear: Vec<f64> = (0..6)
        .map(|j| 1.0 / b.rig.plant().axis_per_motor_rad(j))
        .collect();
    let mut worst = [0.0f64; 6];
    let dt = PERIOD.as_secs_f64();
    for k in 0..4000 {
        let t = k as f64 * dt;
        let targets: Vec<(u8, i32)> = (0..6)
            .map(|j| {
                let motor = gear[j] * amp * (1.0 - (w * t).cos());
                (
                    (j + 1) as u8,
                    (start[j] as f64 + motor * cpr).round() as i32,
                )
            })
            .collect();
        b.csp_cycle(&targets, PERIOD);
        // The drive reaches a target one period after its SYNC (interpolation delay).
        if t > 0.0 {
            for j in 0..6 {
                let want = q0[j] + amp * (1.0 - (w * t).cos());
                let e = (b.rig.plant().joint_angles()[j] - want).abs();
                worst[j] = worst[j].max(e);
            }
        }
    }
    eprintln!(
        "CSP 1 − cos, 0.3 rad @ 0.25 Hz: worst joint error {} rad",
        sci(&worst)
    );
    let stats = b.rig.stats();
    assert_eq!(stats.voltage_clipped_steps, 0);
    eprintln!("stats {:?}", b.rig.stats());
    for (j, e) in worst.iter().enumerate() {
        assert!(*e < 5e-4, "joint {} error {e:.3e} rad", j + 1);
    }
}

/// Motor speed step in CSV on `id`; returns when it is within ±2 % for good, ms.
fn csv_settle_ms(id: u8, target_rad_s: f64) -> u32 {
    let mut b = enabled_bench();
    b.write_ok(id, 0x6060, 0, &[9]);
    b.enable(id);
    let inc_s = (target_rad_s * counts_per_motor_rad(&b)).round() as i32;
    b.write_ok(id, 0x60FF, 0, &inc_s.to_le_bytes());
    let axis = usize::from(id - 1);
    let mut settled = None;
    for ms in 1..=150 {
        b.run_for(PERIOD, Some(PERIOD));
        let v = b.rig.plant().motor_speed_rad_s(axis);
        if (v - target_rad_s).abs() < 0.02 * target_rad_s {
            settled.get_or_insert(ms);
        } else {
            settled = None;
        }
    }
    settled.unwrap_or_else(|| panic!("node {id} did not settle within 150 ms"))
}

/// Stated settle times (±2 %): waist 50 rad/s (0.8 rad/s at the joint) and wrist roll
/// 200 rad/s (2.6 rad/s), both limited by the current limit's acceleration.
const WAIST_SETTLE_MS: u32 = 60;
const WRIST_SETTLE_MS: u32 = 35;

#[test]
fn csv_velocity_steps_settle_within_the_stated_times() {
    let waist = csv_settle_ms(1, 50.0);
    let wrist = csv_settle_ms(4, 200.0);
    eprintln!("CSV steps: waist 50 rad/s in {waist} ms, wrist roll 200 rad/s in {wrist} ms");
    assert!(waist <= WAIST_SETTLE_MS, "waist {waist} ms");
    assert!(wrist <= WRIST_SETTLE_MS, "wrist {wrist} ms");
}
