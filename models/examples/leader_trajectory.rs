//! What the paper's trajectory (80) asks of the leader: per leg, the stroke used and the
//! peak leg speed, motor speed, current and terminal voltage (from inverse dynamics).
//!
//! `cargo run -p tether-models --example leader_trajectory [rig.toml]`

use std::path::Path;

use tether_models::stewart::{paper_trajectory, LeaderDynamics, LeaderRig, Legs};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let rig = match std::env::args().nth(1) {
        Some(path) => LeaderRig::load(Path::new(&path))?,
        None => LeaderRig::paper(),
    };
    let dy = LeaderDynamics::new(&rig);
    let m = rig.motor;
    let k = dy.motor_rad_per_leg_m();
    let current = |t: f64| -> Result<_, Box<dyn std::error::Error>> {
        let (q, v, a) = paper_trajectory(t);
        Ok(dy.inverse_motor(&q, &v, &a)? / m.torque_constant_n_m_per_a)
    };
    let mut min_l = [f64::INFINITY; 6];
    let mut max_l = [f64::NEG_INFINITY; 6];
    let mut speed = [0.0f64; 6];
    let mut amps = [0.0f64; 6];
    let mut volts = [0.0f64; 6];
    let dt = 0.5e-3;
    for n in 0..=10_000 {
        let t = n as f64 * dt;
        let (q, v, _) = paper_trajectory(t);
        let legs = Legs::new(dy.geometry(), &q);
        let ld = legs.leg_rates(&q, &v);
        let i = current(t)?;
        let di = (current(t + 1e-5)? - current(t - 1e-5)?) / 2e-5;
        for j in 0..6 {
            min_l[j] = min_l[j].min(legs.lengths_m[j]);
            max_l[j] = max_l[j].max(legs.lengths_m[j]);
            speed[j] = speed[j].max(ld[j].abs());
            amps[j] = amps[j].max(i[j].abs());
            let u = m.resistance_ohm * i[j]
                + m.back_emf_v_s_per_rad * k * ld[j]
                + m.inductance_h * di[j];
            volts[j] = volts[j].max(u.abs());
        }
    }
    println!(
        "trajectory (80), one period (5 s); supply {} V, stroke {}..{} m",
        rig.supply_v, rig.actuator.min_length_m, rig.actuator.max_length_m
    );
    println!("leg  length min..max (m)  peak speed (m/s)  motor (rpm)  current (mA)  voltage (V)");
    for j in 0..6 {
        println!(
            "{j:>3}  {:.4}..{:.4}        {:.4}            {:>6.0}       {:>6.1}        {:>5.2}",
            min_l[j],
            max_l[j],
            speed[j],
            speed[j] * k * 60.0 / (2.0 * std::f64::consts::PI),
            amps[j] * 1e3,
            volts[j]
        );
    }
    Ok(())
}
