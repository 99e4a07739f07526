//! Energy balance of the leader's mechanics under the production integrator (semi-implicit
//! Euler at 100 µs) with no input and no friction: pure mechanics.

use nalgebra::Vector6;
use tether_models::stewart::{Integrator, LeaderMechanics, LeaderRig, Pose, PoseRate, Workspace};

const DT_S: f64 = 100e-6;

/// Run `seconds` of free motion; return (max |E − E0| / E0, max |E − E0| / max T, final pose).
fn drift_with(
    integrator: Integrator,
    rig: &LeaderRig,
    pose: Pose,
    rate: PoseRate,
    seconds: f64,
    dt_s: f64,
) -> (f64, f64, Pose) {
    let mut m = LeaderMechanics::new(rig);
    m.set_integrator(integrator);
    m.set_state(pose, rate);
    let e0 = m.energy_j();
    let (mut worst, mut t_max) = (0.0f64, 0.0f64);
    let steps = (seconds / dt_s).round() as usize;
    for n in 0..steps {
        let stops = m.step(&Vector6::zeros(), dt_s);
        assert_eq!(stops, 0, "free motion reached an end stop at {}", m.pose());
        // Sampling every 10th step keeps debug-build tests quick; the O(h) oscillation
        // is slow (seconds), so the maximum is not missed.
        if n % 10 != 9 {
            continue;
        }
        worst = worst.max((m.energy_j() - e0).abs());
        t_max = t_max.max(m.dynamics().kinetic_energy_j(m.pose(), m.pose_rate()));
    }
    (worst / e0.abs(), worst / t_max, *m.pose())
}

fn drift(rig: &LeaderRig, pose: Pose, rate: PoseRate, seconds: f64, dt_s: f64) -> (f64, f64, Pose) {
    drift_with(Integrator::SymplecticEuler, rig, pose, rate, seconds, dt_s)
}

/// A tumbling, drifting platform: every velocity product is active.
fn tumbling() -> (Pose, PoseRate) {
    (
        Pose::new(0.004, -0.003, 0.002, 0.03, -0.02, 0.05),
        PoseRate::new(1.0e-3, -0.8e-3, 0.6e-3, 0.012, -0.010, 0.025),
    )
}

#[test]
fn free_motion_without_gravity_conserves_kinetic_energy() {
    let mut rig = LeaderRig::paper();
    rig.gravity_m_s2 = 0.0;
    let (pose, rate) = tumbling();
    // 10 s in an optimised build; 2 s in a debug build, where unoptimised nalgebra makes
    // 100 000 steps take a minute. The error oscillates, it does not grow: 2 s and 10 s
    // give the same maximum (1.6e-7).
    let seconds = if cfg!(debug_assertions) { 2.0 } else { 10.0 };
    let (rel, _, end) = drift(&rig, pose, rate, seconds, DT_S);
    println!("no gravity, {seconds} s at 100 µs: max |ΔE|/E = {rel:.2e}");
    assert!(Workspace::new(&rig.workspace).contains(&end), "{end}");
    assert!(rel < 1e-6, "{rel:e}");
}

#[test]
fn falling_platform_trades_potential_for_kinetic_energy() {
    // From rest near the top of the workspace, tilted and turning, for 2 s (it falls
    // about 25 mm: the rotors' 467 kg per leg make the effective g about 0.012 m/s²).
    let rig = LeaderRig::paper();
    let (mut pose, rate) = tumbling();
    pose[2] = 0.014;
    let (rel_total, rel_kinetic, end) = drift(&rig, pose, rate, 2.0, DT_S);
    println!(
        "gravity, 2 s at 100 µs: max |ΔE| = {rel_total:.2e} of E, {rel_kinetic:.2e} of max T; \
         z fell to {:.4} m",
        end[2]
    );
    assert!(end[2] < pose[2] - 0.01, "it fell");
    assert!(rel_kinetic < 1e-3, "{rel_kinetic:e}");
}

#[test]
fn energy_error_shrinks_with_the_step() {
    // Semi-implicit Euler: the energy error is O(h). Halving h halves it, which a test
    // of an exactly conservative integrator or a broken one would not show.
    let rig = LeaderRig::paper();
    let (mut pose, rate) = tumbling();
    pose[2] = 0.014;
    let (_, e1, _) = drift(&rig, pose, rate, 0.5, 200e-6);
    let (_, e2, _) = drift(&rig, pose, rate, 0.5, 100e-6);
    let (_, e3, _) = drift(&rig, pose, rate, 0.5, 50e-6);
    println!("energy error / max T at 200, 100, 50 µs: {e1:.2e} {e2:.2e} {e3:.2e}");
    assert!(e2 < 0.7 * e1 && e3 < 0.7 * e2, "{e1:e} {e2:e} {e3:e}");
}

#[test]
fn runge_kutta_conserves_energy_to_1e_12() {
    let mut rig = LeaderRig::paper();
    rig.gravity_m_s2 = 0.0;
    let (mut pose, rate) = tumbling();
    let (rel, _, _) = drift_with(Integrator::RungeKutta4, &rig, pose, rate, 1.0, DT_S);
    println!("RK4, no gravity, 1 s at 100 µs: max |ΔE|/E = {rel:.2e}");
    assert!(rel < 1e-12, "{rel:e}");
    let rig = LeaderRig::paper();
    pose[2] = 0.014;
    let (rel_total, rel_kinetic, _) =
        drift_with(Integrator::RungeKutta4, &rig, pose, rate, 0.5, DT_S);
    println!(
        "RK4, gravity, 0.5 s at 100 µs: max |ΔE| = {rel_total:.2e} of E, {rel_kinetic:.2e} of max T"
    );
    assert!(rel_kinetic < 1e-12, "{rel_kinetic:e}");
}
