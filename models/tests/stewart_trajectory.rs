//! The paper's trajectory (80) on the leader: inside the workspace and the stroke, and what
//! it asks of the legs, motors and supply.

use tether_models::stewart::{
    paper_trajectory, LeaderDynamics, LeaderRig, Legs, Pose, Stroke, Workspace,
};

#[test]
fn trajectory_rates_are_the_derivatives_of_the_poses() {
    let h = 1e-6;
    for k in 0..50 {
        let t = 0.1 * k as f64;
        let (p, v, a) = paper_trajectory(t);
        let (pp, vp, _) = paper_trajectory(t + h);
        let (pm, vm, _) = paper_trajectory(t - h);
        assert!(((pp - pm) / (2.0 * h) - v).amax() < 1e-8);
        assert!(((vp - vm) / (2.0 * h) - a).amax() < 1e-7);
        // Every axis in phase: A sin(2π 0.2 t).
        let s = (2.0 * std::f64::consts::PI * 0.2 * t).sin();
        assert!((p[0] - 0.015 * s).abs() < 1e-15);
        assert!((p[5] - 15f64.to_radians() * s).abs() < 1e-15);
    }
}

/// Peaks over one period of (80), sampled every 0.5 ms.
struct Demand {
    leg_speed_m_s: f64,
    motor_rpm: f64,
    back_emf_v: f64,
    current_a: f64,
    voltage_v: f64,
}

fn demand(rig: &LeaderRig) -> Demand {
    let dy = LeaderDynamics::new(rig);
    let ws = Workspace::new(&rig.workspace);
    let stroke = Stroke::new(&rig.actuator);
    let m = &rig.motor;
    let k = dy.motor_rad_per_leg_m();
    let dt = 0.5e-3;
    let mut d = Demand {
        leg_speed_m_s: 0.0,
        motor_rpm: 0.0,
        back_emf_v: 0.0,
        current_a: 0.0,
        voltage_v: 0.0,
    };
    let current = |t: f64| {
        let (p, v, a) = paper_trajectory(t);
        dy.inverse_motor(&p, &v, &a).unwrap() / m.torque_constant_n_m_per_a
    };
    for n in 0..=10_000 {
        let t = n as f64 * dt;
        let (pose, rate, _) = paper_trajectory(t);
        assert!(ws.contains(&pose), "t = {t}: {pose}");
        let legs = Legs::new(dy.geometry(), &pose);
        assert!(stroke.violation(&legs.lengths_m).is_none(), "t = {t}");
        let speed = legs.leg_rates(&pose, &rate);
        let omega = speed * k;
        let i = current(t);
        let di = (current(t + 1e-5) - current(t - 1e-5)) / 2e-5;
        let emf = omega * m.back_emf_v_s_per_rad;
        let volts = i * m.resistance_ohm + emf + di * m.inductance_h;
        d.leg_speed_m_s = d.leg_speed_m_s.max(speed.amax());
        d.motor_rpm = d
            .motor_rpm
            .max(omega.amax() * 60.0 / (2.0 * std::f64::consts::PI));
        d.back_emf_v = d.back_emf_v.max(emf.amax());
        d.current_a = d.current_a.max(i.amax());
        d.voltage_v = d.voltage_v.max(volts.amax());
    }
    d
}

#[test]
fn trajectory_80_fits_the_rig_and_asks_about_20_volts() {
    let rig = LeaderRig::paper();
    let d = demand(&rig);
    println!(
        "trajectory (80): peak leg speed {:.4} m/s, motor {:.0} rpm, back-EMF {:.2} V, \
         current {:.1} mA, terminal voltage {:.2} V (supply {} V)",
        d.leg_speed_m_s,
        d.motor_rpm,
        d.back_emf_v,
        d.current_a * 1e3,
        d.voltage_v,
        rig.supply_v
    );
    // docs/design.md §3: about 0.034 m/s, 16 400 rpm, 20 V of back-EMF.
    assert!(
        (d.leg_speed_m_s - 0.034).abs() < 0.002,
        "{}",
        d.leg_speed_m_s
    );
    assert!((d.motor_rpm - 16_400.0).abs() < 1_000.0, "{}", d.motor_rpm);
    assert!((d.back_emf_v - 20.0).abs() < 1.2, "{}", d.back_emf_v);
    // The rotors dominate the current; it stays far below Ia,max, and the supply suffices.
    assert!(d.current_a < rig.motor.max_current_a);
    assert!(d.voltage_v > d.back_emf_v && d.voltage_v < rig.supply_v);
    // The motion is centred on the neutral legs of 0.2485 m.
    let dy = LeaderDynamics::new(&rig);
    let legs = Legs::new(dy.geometry(), &Pose::zeros());
    assert!((legs.lengths_m[0] - 0.2485).abs() < 5e-4);
}
