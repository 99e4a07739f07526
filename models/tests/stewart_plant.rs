//! The leader plant behind the `Plant` trait: sensors consistent with the mechanics,
//! statics with the motors, saturation and end stops reported, the electromechanical
//! energy balance, and open-loop feed-forward along trajectory (80).

use nalgebra::Vector6;
use tether_models::plant::Plant;
use tether_models::stewart::{
    paper_trajectory, LeaderDynamics, LeaderPlant, LeaderRig, Pose, PoseRate,
};

const DT_S: f64 = 100e-6;

#[test]
fn sensors_follow_the_legs_through_the_transmission() {
    let rig = LeaderRig::paper();
    let mut p = LeaderPlant::new(&rig);
    let k = 2.0 * std::f64::consts::PI * 16.0 / 0.002;
    for i in 0..6 {
        assert!((p.axis_per_motor_rad(i) - 1.0 / k).abs() < 1e-18);
        assert_eq!(p.motor_angle_rad(i), 0.0);
        assert!((p.axis_position(i) - 0.2485).abs() < 5e-4);
    }
    assert!(p.motor_angle_rad(6).is_nan() && p.current_a(7).is_nan());
    // Turn the legs unevenly for 0.2 s, then check angle, speed and length agree.
    let volts = [4.0, -2.0, 1.0, 3.0, -4.0, 0.5];
    let mut integrated = [0.0; 6];
    for _ in 0..2000 {
        let before: Vec<f64> = (0..6).map(|i| p.motor_speed_rad_s(i)).collect();
        p.step(&volts, DT_S);
        for i in 0..6 {
            integrated[i] += 0.5 * (before[i] + p.motor_speed_rad_s(i)) * DT_S;
        }
    }
    assert!((p.time_s() - 0.2).abs() < 1e-12);
    let l0 = *p.neutral_lengths_m();
    for i in 0..6 {
        let angle = p.motor_angle_rad(i);
        assert!((p.axis_position(i) - l0[i] - angle * p.axis_per_motor_rad(i)).abs() < 1e-15);
        assert!(
            (p.motor_speed_rad_s(i) * p.axis_per_motor_rad(i) - p.axis_velocity(i)).abs() < 1e-15
        );
        // The speed is the angle's derivative (to the integrator's O(h)).
        assert!(
            (integrated[i] - angle).abs() < 2e-3 * angle.abs().max(1.0),
            "{i}: {} vs {angle}",
            integrated[i]
        );
        // Positive voltage lengthens the leg.
        assert_eq!(angle > 0.0, volts[i] > 0.0, "leg {i}");
    }
}

#[test]
fn holding_current_keeps_the_platform_still_and_zero_volts_lets_it_sink() {
    let rig = LeaderRig::paper();
    let dy = LeaderDynamics::new(&rig);
    let tau = dy
        .inverse_motor(&Pose::zeros(), &PoseRate::zeros(), &PoseRate::zeros())
        .unwrap();
    let i_hold = tau / rig.motor.torque_constant_n_m_per_a;
    let v_hold: [f64; 6] = core::array::from_fn(|i| i_hold[i] * rig.motor.resistance_ohm);
    let mut held = LeaderPlant::new(&rig);
    let mut shorted = LeaderPlant::new(&rig);
    for i in 0..6 {
        held.set_current_a(i, i_hold[i]);
    }
    for _ in 0..10_000 {
        held.step(&v_hold, DT_S);
        shorted.step(&[0.0; 6], DT_S);
    }
    let z_held = held.mechanics().pose()[2];
    let z_short = shorted.mechanics().pose()[2];
    println!("after 1 s: held z = {z_held:.3e} m, shorted z = {z_short:.3e} m");
    assert!(z_held.abs() < 1e-9, "{z_held}");
    // Shorted windings brake: the platform sinks at about f / (K² Kt Ke / R) ≈ 66 µm/s.
    let c = dy.motor_rad_per_leg_m().powi(2)
        * rig.motor.torque_constant_n_m_per_a
        * rig.motor.back_emf_v_s_per_rad
        / rig.motor.resistance_ohm;
    let az = 0.227 / held.neutral_lengths_m()[0];
    let sink = tau[0] * dy.motor_rad_per_leg_m() / c / az;
    assert!(
        ((-z_short) - sink).abs() < 0.05 * sink,
        "{z_short} vs {sink}"
    );
}

#[test]
fn saturation_and_end_stops_are_reported() {
    let rig = LeaderRig::paper();
    let mut p = LeaderPlant::new(&rig);
    let r = p.step(&[30.0, 0.0, -30.0, 0.0, 0.0, f64::NAN], DT_S);
    assert_eq!(r.voltage_clipped, 0b000101);
    assert_eq!(r.at_hard_stop, 0);
    let mut p = LeaderPlant::new(&rig);
    // Start high (legs 0.309 m, 15 mm below the stops; above the paper's box, which the
    // plant does not enforce) to keep the test short. Full supply on every leg: the
    // platform rises straight up into the upper stops.
    p.set_state(Pose::new(0.0, 0.0, 0.065, 0.0, 0.0, 0.0), PoseRate::zeros());
    assert!(p.axis_position(0) < rig.actuator.max_length_m - 0.01);
    let mut first_stop = None;
    for n in 0..40_000 {
        let r = p.step(&[24.0; 6], DT_S);
        assert_eq!(r.voltage_clipped, 0);
        if r.at_hard_stop != 0 && first_stop.is_none() {
            first_stop = Some((n, r.at_hard_stop));
        }
        // Stay 0.2 s on the stops (14 stop periods) to settle.
        if first_stop.is_some_and(|(n0, _)| n > n0 + 2000) {
            break;
        }
    }
    let (n, mask) = first_stop.expect("reached the stops");
    println!(
        "upper stops reached after {:.2} s (mask {mask:06b})",
        n as f64 * DT_S
    );
    let r = p.step(&[24.0; 6], DT_S);
    assert_eq!(
        r.at_hard_stop, 0b111111,
        "symmetric motion ends on all stops"
    );
    let max = rig.actuator.max_length_m;
    for i in 0..6 {
        // Stalled at the stop: stall current, small penetration, no speed.
        let over = p.axis_position(i) - max;
        assert!(over > 0.0 && over < 1e-4, "{over}");
        assert!(p.axis_velocity(i).abs() < 1e-6);
        assert!((p.current_a(i) - 24.0 / 3.6).abs() < 1e-3);
    }
}

/// Run 1 s of slowly varying voltages at step `dt_s`; return (converted, gained, mismatch).
fn conversion(dt_s: f64) -> (f64, f64, f64) {
    let rig = LeaderRig::paper();
    let mut p = LeaderPlant::new(&rig);
    let m = rig.motor;
    let mech0 = p.mechanics().energy_j();
    let (mut e_in, mut loss) = (0.0, 0.0);
    let mut i_prev = [0.0; 6];
    for n in 0..(1.0 / dt_s).round() as usize {
        let t = n as f64 * dt_s;
        let v: [f64; 6] = core::array::from_fn(|k| 10.0 * (1.0 + k as f64).cos() * (6.0 * t).sin());
        p.step(&v, dt_s);
        for k in 0..6 {
            let i = p.current_a(k);
            e_in += v[k] * 0.5 * (i + i_prev[k]) * dt_s;
            loss += m.resistance_ohm * 0.5 * (i * i + i_prev[k] * i_prev[k]) * dt_s;
            i_prev[k] = i;
        }
    }
    let magnetic = p.energy_j() - p.mechanics().energy_j();
    let converted = e_in - loss - magnetic;
    let gained = p.mechanics().energy_j() - mech0;
    let ratio = m.back_emf_v_s_per_rad / m.torque_constant_n_m_per_a;
    (converted, gained, (converted - gained * ratio) / gained)
}

#[test]
fn electrical_energy_converted_equals_mechanical_energy_gained() {
    // ∫(v i − R i²) dt − ΔE_magnetic is what the windings convert; the mechanics gains
    // ∫ Kt i ω dt. Table III's Kt = 0.0117 N·m/A and Ke = 0.011746 V·s/rad differ by 0.39 %
    // (an ideal motor has them equal in SI), so the two differ by the factor Ke/Kt.
    // Voltages start from 0 V and vary slowly, so the trapezoid rule resolves the currents.
    let (converted, gained, m100) = conversion(100e-6);
    let (_, _, m50) = conversion(50e-6);
    println!(
        "1 s: converted {converted:.5} J, mechanics gained {gained:.5} J, \
         mismatch {m100:.2e} at 100 µs, {m50:.2e} at 50 µs"
    );
    assert!(gained > 0.01, "{gained}");
    // The rest is the O(h) of holding the speed over a step: it halves with the step.
    assert!(m100.abs() < 5e-3, "{m100:e}");
    assert!(m50.abs() < 0.6 * m100.abs(), "{m50:e} vs {m100:e}");
}

#[test]
fn feed_forward_voltages_from_inverse_dynamics_track_trajectory_80_open_loop() {
    let rig = LeaderRig::paper();
    let dy = LeaderDynamics::new(&rig);
    let m = rig.motor;
    let current = |t: f64| {
        let (q, v, a) = paper_trajectory(t);
        dy.inverse_motor(&q, &v, &a).unwrap() / m.torque_constant_n_m_per_a
    };
    let mut p = LeaderPlant::new(&rig);
    let (q0, v0, _) = paper_trajectory(0.0);
    p.set_state(q0, v0);
    let i0 = current(0.0);
    for k in 0..6 {
        p.set_current_a(k, i0[k]);
    }
    let mut worst = 0.0f64;
    // Half a period (2.5 s) holds both speed peaks (t = 0 and 2.5 s) and the stroke ends.
    let mut i_start = i0;
    for n in 0..25_000 {
        // Voltage for the middle of the step: R i + Ke ω + L di/dt, i from the step's ends.
        let i_end = current((n + 1) as f64 * DT_S);
        let (q, v, _) = paper_trajectory((n as f64 + 0.5) * DT_S);
        let legs = tether_models::stewart::Legs::new(dy.geometry(), &q);
        let omega = legs.leg_rates(&q, &v) * dy.motor_rad_per_leg_m();
        let volts: [f64; 6] = core::array::from_fn(|k| {
            m.resistance_ohm * 0.5 * (i_start[k] + i_end[k])
                + m.back_emf_v_s_per_rad * omega[k]
                + m.inductance_h * (i_end[k] - i_start[k]) / DT_S
        });
        i_start = i_end;
        let r = p.step(&volts, DT_S);
        assert_eq!(r.voltage_clipped | r.at_hard_stop, 0);
        let (want, _, _) = paper_trajectory((n + 1) as f64 * DT_S);
        let err: Vector6<f64> = p.mechanics().pose() - want;
        worst = worst.max(err.fixed_rows::<3>(0).amax());
    }
    println!(
        "open-loop feed-forward over half a period: worst position error {:.1} µm",
        worst * 1e6
    );
    // Back-EMF damping (a 5 ms mechanical time constant) keeps open-loop errors small.
    assert!(worst < 50e-6, "{worst}");
}
