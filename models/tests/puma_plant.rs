//! The follower plant: energy behaviour of the integrator, hard stops, motor coupling.

use nalgebra::{Matrix6, Vector6};
use tether_models::plant::Plant;
use tether_models::puma::{FollowerPlant, FollowerRig};

const H: f64 = 100e-6;

fn frictionless() -> FollowerRig {
    let mut rig = FollowerRig::standard();
    for j in &mut rig.joints {
        j.motor.viscous_n_m_s_per_rad = 0.0;
        j.motor.coulomb_positive_n_m = 0.0;
        j.motor.coulomb_negative_n_m = 0.0;
    }
    rig
}

/// Test springs about the rest pose, N·m/rad: under gravity the arm would fall onto its
/// stops (joint 2 cannot hang down), so conservative springs keep the swing inside.
fn springs() -> Matrix6<f64> {
    Matrix6::from_diagonal(&Vector6::new(200.0, 400.0, 100.0, 5.0, 5.0, 5.0))
}

/// Swing with open terminals, springs and gravity: (max |E − E0|, max KE) over `seconds`,
/// sampled every millisecond.
fn swing(h: f64, seconds: f64) -> (f64, f64) {
    let rig = frictionless();
    let mut plant = FollowerPlant::new(&rig);
    plant.set_open_circuit(true);
    let q0 = rig.rest_pose_rad();
    plant
        .set_state(&q0, &Vector6::new(0.8, -0.6, 1.0, 1.0, -0.8, 1.5))
        .unwrap();
    let k = springs();
    let energy = |p: &FollowerPlant| {
        let dq = p.joint_angles() - q0;
        p.energy_j() + 0.5 * dq.dot(&(k * dq))
    };
    let e0 = energy(&plant);
    let (mut worst, mut ke_max) = (0.0f64, 0.0f64);
    let steps = (seconds / h).round() as usize;
    let every = (1e-3 / h).round() as usize;
    for n in 1..=steps {
        let spring = -(k * (plant.joint_angles() - q0));
        plant.set_external_torque_n_m(&spring);
        let r = plant.step(&[0.0; 6], h);
        assert_eq!(r.at_hard_stop, 0, "the swing must stay clear of the stops");
        if n % every != 0 {
            continue;
        }
        worst = worst.max((energy(&plant) - e0).abs());
        let ke = plant
            .dynamics()
            .kinetic_energy_j(plant.joint_angles(), plant.joint_velocities());
        ke_max = ke_max.max(ke);
    }
    (worst, ke_max)
}

#[test]
fn energy_error_of_the_production_step_is_bounded_and_first_order() {
    // Semi-implicit Euler is first order: at 100 µs the energy error is ~6e-4 of the
    // kinetic energy, bounded (no drift from 1 s to 10 s) and proportional to h. The
    // 1e-6 goal would need h ≈ 0.2 µs; see the plant module doc for the trade.
    let (err_10s, ke) = swing(H, 10.0);
    let rel = err_10s / ke;
    println!("100 µs, 10 s: max |ΔE| = {err_10s:.3e} J, max KE = {ke:.3} J, rel {rel:.3e}");
    let (err_1s, _) = swing(H, 1.0);
    let (err_short, _) = swing(H, 0.3);
    let (err_short_fine, _) = swing(10e-6, 0.3);
    println!("0.3 s: 100 µs {err_short:.3e} J, 10 µs {err_short_fine:.3e} J");
    // (run in release with --nocapture to see the figures)
    assert!(rel < 1e-3, "{rel}");
    assert!(
        err_10s < 1.5 * err_1s,
        "energy drifts: {err_1s} after 1 s, {err_10s} after 10 s"
    );
    let ratio = err_short / err_short_fine;
    assert!(
        ratio > 8.0 && ratio < 12.0,
        "first order expected, ratio {ratio}"
    );
}

#[test]
fn with_friction_and_shorted_motors_energy_never_increases() {
    let rig = FollowerRig::standard();
    let mut plant = FollowerPlant::new(&rig);
    let q0 = rig.rest_pose_rad();
    plant
        .set_state(&q0, &Vector6::new(0.8, -0.6, 1.0, 1.0, -0.8, 1.5))
        .unwrap();
    let k = springs();
    let energy = |p: &FollowerPlant| {
        let dq = p.joint_angles() - q0;
        p.energy_j() + 0.5 * dq.dot(&(k * dq))
    };
    let e0 = energy(&plant);
    let ke0 = plant
        .dynamics()
        .kinetic_energy_j(&q0, plant.joint_velocities());
    let mut prev = e0;
    let mut worst_rise = 0.0f64;
    for _ in 0..(2.0 / H) as usize {
        plant.set_external_torque_n_m(&-(k * (plant.joint_angles() - q0)));
        plant.step(&[0.0; 6], H);
        let e = energy(&plant);
        worst_rise = worst_rise.max(e - prev);
        prev = e;
    }
    println!("E0 = {e0:.4} J, after 2 s {prev:.4} J, worst one-step rise {worst_rise:.3e} J");
    let ke = plant
        .dynamics()
        .kinetic_energy_j(plant.joint_angles(), plant.joint_velocities());
    assert!(
        e0 - prev > 0.5 * ke0 && ke < 0.05 * ke0,
        "friction must drain the swing"
    );
    assert!(
        worst_rise <= 1e-9 * e0.abs().max(1.0),
        "energy rose by {worst_rise} J in one step"
    );
}

#[test]
fn the_hard_stops_cannot_be_passed() {
    let rig = FollowerRig::standard();
    let chain = rig.chain();
    let mut plant = FollowerPlant::new(&rig);
    // Full positive supply on the wrist pitch and elbow, full negative on the waist.
    let v = [-48.0, 0.0, 48.0, 0.0, 48.0, 0.0];
    let mut seen = 0u8;
    for _ in 0..(2.0 / H) as usize {
        let r = plant.step(&v, H);
        seen |= r.at_hard_stop;
        for i in 0..6 {
            let q = plant.axis_position(i);
            let range = chain.ranges[i];
            assert!(range.contains(q), "joint {i} at {q} beyond {range:?}");
        }
    }
    for i in [0usize, 2, 4] {
        assert!(seen & (1 << i) != 0, "joint {i} never reached its stop");
    }
    // Held against its stop, a joint rests there with no outward speed.
    let q5 = plant.axis_position(4);
    assert!((q5 - chain.ranges[4].max_rad).abs() < 1e-12 && plant.axis_velocity(4) <= 0.0);
    let r = plant.step(&v, H);
    assert!(r.at_hard_stop & (1 << 4) != 0);
    // And a state beyond a stop is refused.
    let mut q = rig.rest_pose_rad();
    q[1] = chain.ranges[1].max_rad + 0.01;
    assert!(plant.set_state(&q, &Vector6::zeros()).is_err());
}

#[test]
fn gravity_holding_voltages_hold_the_arm() {
    // V = R·i with i = g(q) / (G Kt): motor torque cancels gravity at rest, so the arm
    // stays put (a wrong sign anywhere in G, Kt or the reflection would double the sag).
    let rig = FollowerRig::standard();
    let mut plant = FollowerPlant::new(&rig);
    let q0 = rig.rest_pose_rad();
    let g = plant.dynamics().gravity_torque(&q0);
    let v: [f64; 6] = core::array::from_fn(|i| {
        let j = &rig.joints[i];
        j.motor.resistance_ohm * g[i] / (j.gear_ratio * j.motor.torque_constant_n_m_per_a)
    });
    for _ in 0..(1.0 / H) as usize {
        plant.step(&v, H);
    }
    let drift = (plant.joint_angles() - q0).amax();
    assert!(drift < 2e-3, "drift {drift} rad");
    // Unpowered (shorted), the arm sags visibly within the same second.
    let mut limp = FollowerPlant::new(&rig);
    for _ in 0..(1.0 / H) as usize {
        limp.step(&[0.0; 6], H);
    }
    assert!((limp.joint_angles() - q0).amax() > 20.0 * drift.max(1e-4));
}

#[test]
fn motor_side_readings_follow_the_gears() {
    let rig = FollowerRig::standard();
    let mut plant = FollowerPlant::new(&rig);
    for _ in 0..1000 {
        plant.step(&[5.0, -5.0, 5.0, -5.0, 5.0, -5.0], H);
    }
    for i in 0..6 {
        let g = rig.joints[i].gear_ratio;
        assert!((plant.motor_angle_rad(i) - g * plant.axis_position(i)).abs() < 1e-12);
        assert!((plant.motor_speed_rad_s(i) - g * plant.axis_velocity(i)).abs() < 1e-12);
        let back = plant.axis_per_motor_rad(i) * plant.motor_angle_rad(i);
        assert!((back - plant.axis_position(i)).abs() < 1e-12);
        assert!(plant.current_a(i).abs() > 0.0);
    }
    assert!((plant.time_s() - 0.1).abs() < 1e-9);
    assert!(plant.current_a(6).is_nan());
    // Beyond the supply the voltage is clipped and the step says which axes.
    let r = plant.step(&[60.0, 0.0, -60.0, 0.0, 0.0, 0.0], H);
    assert_eq!(r.voltage_clipped, 0b101);
}
