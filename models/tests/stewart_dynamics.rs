//! Stewart leader dynamics: mass matrix against the kinetic energy, bias forces against the
//! Lagrange equations by finite differences, inverse ∘ forward, statics by hand.

use nalgebra::{Matrix6, SymmetricEigen, Vector6};
use tether_models::stewart::dynamics::pose_to_twist_matrix;
use tether_models::stewart::{LeaderDynamics, LeaderRig, Legs, Pose, PoseRate, Workspace};

struct Rng(tether_models::rng::SplitMix64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0.symmetric()
    }
    fn vec(&mut self, scale: &Vector6<f64>) -> Vector6<f64> {
        Vector6::from_fn(|i, _| self.next() * scale[i])
    }
}

fn model() -> (LeaderRig, LeaderDynamics, Workspace) {
    let rig = LeaderRig::paper();
    (
        rig.clone(),
        LeaderDynamics::new(&rig),
        Workspace::new(&rig.workspace),
    )
}

/// Rates of the size trajectory (80) reaches: ~0.02 m/s and ~0.3 rad/s.
fn rate_scale() -> Vector6<f64> {
    Vector6::new(0.02, 0.02, 0.02, 0.3, 0.3, 0.3)
}

#[test]
fn mass_matrix_is_spd_and_is_the_hessian_of_kinetic_energy() {
    let (_, dy, ws) = model();
    let mut rng = Rng(tether_models::rng::SplitMix64::new(10));
    let e = |i: usize| Vector6::from_fn(|k, _| if k == i { 1.0 } else { 0.0 });
    let mut cond_max = 0.0f64;
    for _ in 0..100 {
        let q = rng.vec(&ws.half_widths);
        let m = dy.mass_matrix(&q);
        assert!((m - m.transpose()).norm() < 1e-12 * m.norm());
        let eig = SymmetricEigen::new(m).eigenvalues;
        assert!(eig.min() > 0.0, "{eig}");
        cond_max = cond_max.max(eig.max() / eig.min());
        assert!(nalgebra::Cholesky::new(m).is_some());
        // T is a quadratic form in q̇: polarisation gives M entry by entry from the
        // body-by-body kinetic energy, an independent computation.
        let t = |v: Vector6<f64>| dy.kinetic_energy_j(&q, &v);
        let mut fd = Matrix6::zeros();
        for i in 0..6 {
            for j in 0..6 {
                fd[(i, j)] = t(e(i) + e(j)) - t(e(i)) - t(e(j));
                if i == j {
                    fd[(i, j)] = 2.0 * t(e(i));
                }
            }
        }
        assert!((fd - m).norm() < 1e-10 * m.norm(), "{}", (fd - m).norm());
    }
    println!("mass matrix condition number over the workspace: <= {cond_max:.3e}");
}

/// The paper's rig and variants in which the smaller bodies dominate, so that an error in
/// their terms cannot hide behind the 467 kg of reflected rotor inertia.
fn variants() -> Vec<(&'static str, LeaderRig)> {
    let paper = LeaderRig::paper();
    let mut no_rotor = paper.clone();
    no_rotor.motor.rotor_inertia_kg_m2 = 0.0;
    let mut legs_only = no_rotor.clone();
    legs_only.platform.mass_kg = 1e-3;
    legs_only.platform.inertia_kg_m2 = [1e-6, 1e-6, 1e-6];
    let mut no_gravity = paper.clone();
    no_gravity.gravity_m_s2 = 0.0;
    let mut legs_only_no_gravity = legs_only.clone();
    legs_only_no_gravity.gravity_m_s2 = 0.0;
    vec![
        ("paper", paper),
        ("no rotor", no_rotor),
        ("legs only", legs_only),
        ("no gravity", no_gravity),
        ("legs only, no gravity", legs_only_no_gravity),
    ]
}

#[test]
fn bias_forces_satisfy_lagranges_equations() {
    // Q = M q̈ + Ṁ q̇ − ∂T/∂q + ∂V/∂q, with Q = (∂L/∂q)ᵀ f the generalised leg force.
    // Every other case has q̈ = 0, so that only velocity products and gravity remain.
    let h = 1e-6;
    for (name, rig) in variants() {
        let dy = LeaderDynamics::new(&rig);
        let ws = Workspace::new(&rig.workspace);
        let mut rng = Rng(tether_models::rng::SplitMix64::new(11));
        let mut worst = 0.0f64;
        for n in 0..60 {
            let q = rng.vec(&ws.half_widths);
            let qd = rng.vec(&rate_scale());
            let qdd = if n % 2 == 0 {
                PoseRate::zeros()
            } else {
                rng.vec(&(rate_scale() * 0.5))
            };
            let f = dy.inverse(&q, &qd, &qdd).unwrap();
            let legs = Legs::new(dy.geometry(), &q);
            let lhs = legs.pose_jacobian(&q).transpose() * f;
            let mdot_qd =
                (dy.mass_matrix(&(q + qd * h)) - dy.mass_matrix(&(q - qd * h))) / (2.0 * h) * qd;
            let grad = |fun: &dyn Fn(&Pose) -> f64| {
                Vector6::from_fn(|k, _| {
                    let mut d = Pose::zeros();
                    d[k] = h;
                    (fun(&(q + d)) - fun(&(q - d))) / (2.0 * h)
                })
            };
            let dt_dq = grad(&|p| dy.kinetic_energy_j(p, &qd));
            let dv_dq = grad(&|p| dy.potential_energy_j(p));
            let rhs = dy.mass_matrix(&q) * qdd + mdot_qd - dt_dq + dv_dq;
            worst = worst.max((lhs - rhs).norm() / rhs.norm());
        }
        println!("{name}: Lagrange residual {worst:.1e} (relative)");
        assert!(worst < 1e-7, "{name}: relative mismatch {worst:e}");
    }
}

#[test]
fn inverse_dynamics_inverts_forward_dynamics() {
    let (_, dy, ws) = model();
    let mut rng = Rng(tether_models::rng::SplitMix64::new(13));
    let mut worst = 0.0f64;
    for _ in 0..200 {
        let q = rng.vec(&ws.half_widths);
        let qd = rng.vec(&rate_scale());
        // Motor torques around the gravity-holding level (~5e-5 N·m) and well beyond.
        let tau = Vector6::from_fn(|_, _| 1e-3 * rng.next());
        let qdd = dy.forward_motor(&q, &qd, &tau).unwrap();
        let back = dy.inverse_motor(&q, &qd, &qdd).unwrap();
        worst = worst.max((back - tau).norm() / tau.norm());
    }
    assert!(worst < 1e-9, "{worst:e}");
}

#[test]
fn twist_and_pose_mass_matrices_agree() {
    let (_, dy, ws) = model();
    let mut rng = Rng(tether_models::rng::SplitMix64::new(14));
    let q = rng.vec(&ws.half_widths);
    let qd = rng.vec(&rate_scale());
    let legs = Legs::new(dy.geometry(), &q);
    let t = pose_to_twist_matrix(&q);
    let tw = t * qd;
    let e_twist = 0.5 * tw.dot(&(dy.mass_matrix_twist(&legs) * tw));
    assert!((e_twist - dy.kinetic_energy_j(&q, &qd)).abs() < 1e-12 * e_twist);
}

#[test]
fn holding_the_level_platform_matches_the_hand_calculation() {
    // Massless legs: the platform's weight shared by six equal legs, each projected on the
    // vertical: f = mp g / (6 a_z), a_z = H / L.
    let mut light = LeaderRig::paper();
    light.actuator.actuating_mass_kg = 0.0;
    light.actuator.rotating_mass_kg = 0.0;
    light.actuator.actuating_inertia_kg_m2 = 0.0;
    light.actuator.rotating_inertia_kg_m2 = 0.0;
    let dy = LeaderDynamics::new(&light);
    let l0 = Legs::new(dy.geometry(), &Pose::zeros()).lengths_m[0];
    let az = 0.227 / l0;
    let f = dy
        .inverse(&Pose::zeros(), &PoseRate::zeros(), &PoseRate::zeros())
        .unwrap();
    let want = 1.4235 * 9.81 / (6.0 * az);
    for i in 0..6 {
        assert!((f[i] - want).abs() < 1e-9 * want, "{} vs {want}", f[i]);
    }
    // With the leg parts: by virtual work for a vertical displacement δz, each actuating
    // part's centre rises δz (1 − d_a (1 − a_z²)/L), each rotating part's d_b (1 − a_z²)/L.
    let rig = LeaderRig::paper();
    let dy = LeaderDynamics::new(&rig);
    let a = &rig.actuator;
    let s = 1.0 - az * az;
    let lifted = rig.platform.mass_kg
        + 6.0 * a.actuating_mass_kg * (1.0 - a.actuating_com_from_platform_joint_m * s / l0)
        + 6.0 * a.rotating_mass_kg * a.rotating_com_from_base_joint_m * s / l0;
    let want = 9.81 * lifted / (6.0 * az);
    let tau = dy
        .inverse_motor(&Pose::zeros(), &PoseRate::zeros(), &PoseRate::zeros())
        .unwrap();
    let k = dy.motor_rad_per_leg_m();
    for i in 0..6 {
        assert!(
            (tau[i] * k - want).abs() < 1e-9 * want,
            "{} vs {want}",
            tau[i] * k
        );
    }
    let amps = tau[0] / rig.motor.torque_constant_n_m_per_a;
    println!(
        "holding level: leg force {want:.4} N, motor torque {:.4e} N·m, current {:.2} mA",
        tau[0],
        amps * 1e3
    );
    // And the forward dynamics with those torques keeps it at rest.
    let acc = dy
        .forward_motor(&Pose::zeros(), &PoseRate::zeros(), &tau)
        .unwrap();
    assert!(acc.norm() < 1e-12, "{acc}");
}

#[test]
fn reflected_rotor_inertia_dominates_the_legs() {
    // J K² = 1.85e-7 · (2π·16/0.002)² ≈ 467.5 kg per leg: why the platform is slow to
    // accelerate and needs so little current to hold.
    let (_, dy, _) = model();
    let k = 2.0 * std::f64::consts::PI * 16.0 / 0.002;
    assert!((dy.motor_rad_per_leg_m() - k).abs() < 1e-9);
    assert!((dy.rotor_reflected_mass_kg() - 1.85e-7 * k * k).abs() < 1e-9);
    assert!((dy.rotor_reflected_mass_kg() - 467.5).abs() < 0.5);
}
