//! Limits that hold whatever the input (docs/fault-matrix.md, "Limits"): the follower's
//! soft limits and the set-point step bound in the host (the leader's are in
//! host_faults.rs), the drives' own position limits 0x607D as a second line, the drives'
//! current and speed limits under an impossible demand, and a desired trajectory that
//! drags the leader out of its workspace box (counted; the legs' soft limits hold). The
//! plants' hard stops are models/tests/{puma,stewart}_plant.rs.

mod fault_bench;

use fault_bench::{hold, none_enabled, Bench, Options, Watch, PERIOD_S};
use tether_drivers::cia402::AxisError;
use tether_hal::axis::{Command, DriveState, Encoder, Error, ErrorKind, FaultCause, MotorDrive};
use tether_hal::cycle::ControlCycle;
use tether_host::run::{run_phase, stop_safely};
use tether_host::teleop::Teleop;

fn position(x: f64) -> Command {
    Command::Position {
        position: x,
        velocity_ff: 0.0,
    }
}

#[tokio::test(start_paused = true)]
async fn follower_soft_limits_and_steps_are_refused_and_nothing_moves() {
    let mut b = Bench::enabled(Options::default()).await;
    let before: Vec<f64> = b
        .follower
        .axes()
        .iter()
        .map(|a| a.position().unwrap())
        .collect();
    for (axis, &x0) in before.iter().enumerate() {
        let l = b.follower.config().axes[axis].soft_limits;
        let node = b.node("follower", axis);
        // Beyond the soft limit, 2° inside Table IV's hard stop: refused, typed, named.
        let a = &mut b.follower.axes()[axis];
        let e = a.set_command(position(l.max + 1e-3)).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Limit);
        assert!(
            matches!(e, AxisError::SoftLimit { node: n, .. } if n == node),
            "{e:?}"
        );
        let e = a.set_command(position(l.min - 1e-3)).unwrap_err();
        assert!(matches!(e, AxisError::SoftLimit { .. }), "{e:?}");
        // A jump larger than max_step (0.02 rad): refused.
        let e = a.set_command(position(x0 + 0.03)).unwrap_err();
        assert!(matches!(e, AxisError::Step { .. }), "{e:?}");
    }
    for _ in 0..100 {
        let _ = tokio::join!(b.leader.cycle(), b.follower.cycle());
    }
    for (a, x) in b.follower.axis_list().iter().zip(&before) {
        let drift = (a.position().unwrap() - x).abs();
        eprintln!("node {}: {drift:.2e} rad", a.node().raw());
        assert!(drift < 1e-4, "the follower moved {drift} rad");
    }
}

#[tokio::test(start_paused = true)]
async fn the_drive_clamps_its_target_to_its_own_position_limits() {
    let mut b = Bench::enabled(Options::default()).await;
    let c0 = b.leader.axis_list()[0].position_counts().unwrap();
    // A window of ±0.5 mm of leg (16 384 counts) in the drive, inside the host's limits.
    const HALF: i32 = 16_384;
    b.leader
        .sdo_write(0, 0x607D, 1, &(c0 - HALF).to_le_bytes())
        .await
        .unwrap();
    b.leader
        .sdo_write(0, 0x607D, 2, &(c0 + HALF).to_le_bytes())
        .await
        .unwrap();
    // The host asks for 3 mm either way, at 10 mm/s: the drive stops at its limit.
    let x0 = b.leader.axes()[0].position().unwrap();
    let mut x = x0;
    let mut reached = Vec::new();
    for dir in [1.0, -1.0] {
        let goal = x0 + dir * 3e-3;
        for _ in 0..400 {
            x += (goal - x).clamp(-20e-6, 20e-6);
            b.leader.axes()[0].set_command(position(x)).unwrap();
            hold_others(&mut b.leader);
            b.leader.cycle().await.unwrap();
        }
        let c = b.leader.axis_list()[0].position_counts().unwrap();
        eprintln!(
            "asked {:+.1} mm: at {} counts from the start",
            dir * 3.0,
            c - c0
        );
        reached.push(c - c0);
    }
    for r in reached {
        assert!(
            (HALF - 400..=HALF + 400).contains(&r.abs()),
            "held at the drive's limit: {r} counts"
        );
    }
    assert!(b.leader.axis_list()[0].is_enabled(), "clamped, not faulted");
}

/// Hold axes 1–5 where they are.
fn hold_others<G: ControlCycle>(g: &mut G) {
    for a in g.axes().iter_mut().skip(1) {
        if let Ok(x) = a.position() {
            let _ = a.set_command(position(x));
        }
    }
}

#[tokio::test(start_paused = true)]
async fn current_and_speed_limits_hold_under_an_impossible_demand() {
    let mut b = Bench::enabled(Options::default()).await;
    // Leg 1 asked to run away at max_step per cycle (0.5 m/s; the leg can do ≈ 0.036 m/s):
    // the drive saturates at its speed limit (1800 rad/s) and current limit (3.4 A), then
    // trips on the following error instead of pushing harder.
    let mut x = b.leader.axes()[0].position().unwrap();
    let max_step = b.leader.config().axes[0].max_step;
    let mut faulted = None;
    for k in 0..100 {
        if b.leader.axis_list()[0].is_enabled() {
            x += 0.9 * max_step;
            b.leader.axes()[0].set_command(position(x)).unwrap();
        }
        hold_others(&mut b.leader);
        hold(&mut b.follower);
        let _ = tokio::join!(b.leader.cycle(), b.follower.cycle());
        if let DriveState::Fault(c) = b.leader.axis_list()[0].status().state {
            faulted = Some((k, c));
            break;
        }
    }
    let stats = b.lsim.with_rig(|r| r.stats());
    eprintln!(
        "faulted {faulted:?}; peak current {:.3} A, peak motor speed {:.0} rad/s, peak voltage \
         {:.1} V, {} voltage-clipped steps",
        stats.peak_current_a,
        stats.peak_motor_speed_rad_s,
        stats.peak_voltage_v,
        stats.voltage_clipped_steps
    );
    assert_eq!(faulted.map(|f| f.1), Some(FaultCause::FollowingError));
    // The current loop may overshoot its 3.4 A reference by a few percent, never to the
    // 5 A trip; the speed stays near its 1800 rad/s limit; the bridge never asks for more
    // than the supply.
    assert!(
        stats.peak_current_a < 3.4 * 1.05,
        "{}",
        stats.peak_current_a
    );
    assert!(stats.peak_motor_speed_rad_s < 1800.0 * 1.1);
    assert!(
        stats.peak_motor_speed_rad_s > 1800.0 * 0.8,
        "the demand did saturate"
    );
    assert_eq!(stats.voltage_clipped_steps, 0);
}

#[tokio::test(start_paused = true)]
async fn leaving_the_leader_workspace_is_counted_and_the_legs_stay_in_their_limits() {
    let mut b = Bench::enabled(Options::default()).await;
    // One whole period of trajectory (80): phase 2 starts where phase 1 ended.
    b.plan.phase_duration_s = 5.0;
    let mut record = Teleop::record(b.model.clone(), PERIOD_S);
    run_phase(
        &mut b.leader,
        &mut b.follower,
        &mut record,
        &b.plan,
        &mut Watch::new(),
    )
    .await
    .map_err(|e| e.to_string())
    .expect("record");
    // The recorded follower path, drifting 0.1 m sideways over the phase: the leader is
    // dragged out of its workspace box (the legs' stroke reaches 5 mm beyond it).
    let mut desired = record.into_recording();
    let n = desired.task.len() as f64;
    for (k, x) in desired.task.iter_mut().enumerate() {
        x[0] += 0.1 * k as f64 / n;
    }
    let mut track = Teleop::track(b.model.clone(), desired);
    let mut watch = Watch::new();
    let r = run_phase(
        &mut b.leader,
        &mut b.follower,
        &mut track,
        &b.plan,
        &mut watch,
    )
    .await;
    let exp = r
        .map_err(|e| e.to_string())
        .expect("the legs' limits are not reached");
    eprintln!(
        "{} of {} cycles with the commanded leader pose outside the workspace box",
        exp.workspace_violations, exp.cycles
    );
    // Counted, never silent (metrics.json reports it per run) ...
    assert!(exp.workspace_violations > exp.cycles / 2);
    // ... and every leg set point sent stayed inside the soft limits (the axis refuses
    // one that does not, as host_faults.rs shows).
    let limits: Vec<_> = b
        .leader
        .config()
        .axes
        .iter()
        .map(|a| a.soft_limits)
        .collect();
    for sp in &watch.setpoints {
        for (x, l) in sp.leader_legs_m.iter().zip(&limits) {
            assert!(l.min <= *x && *x <= l.max, "sent {x} outside {l:?}");
        }
    }
    let stop = stop_safely(&mut b.leader, &mut b.follower, PERIOD_S).await;
    assert!(stop.at_rest_after.is_some(), "{stop:?}");
    assert!(none_enabled(&mut b.leader) && none_enabled(&mut b.follower));
}
