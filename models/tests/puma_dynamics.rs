//! PUMA 560 rigid-body dynamics: reference values from Corke's Robotics Toolbox, hand
//! calculations, and invariants (M SPD, RNEA ∘ forward dynamics = id, Ṁ − 2C skew).

#![allow(clippy::excessive_precision)] // reference values are pasted at full printed precision

use nalgebra::{Matrix6, Vector6};
use tether_models::puma::PumaDynamics;

/// splitmix64, so tests need no rand dependency and stay reproducible.
struct Rng(tether_models::rng::SplitMix64);
impl Rng {
    fn next_f64(&mut self) -> f64 {
        self.0.unit()
    }
    fn vec6(&mut self, half_range: f64) -> Vector6<f64> {
        Vector6::from_fn(|_, _| (2.0 * self.next_f64() - 1.0) * half_range)
    }
}

fn rel(a: &Matrix6<f64>, b: &Matrix6<f64>) -> f64 {
    (a - b).amax() / b.amax()
}

fn relv(a: &Vector6<f64>, b: &Vector6<f64>) -> f64 {
    (a - b).amax() / b.amax()
}

// Reference configuration and values: roboticstoolbox-python 1.5.0,
// `Puma560().nofriction(coulomb=True, viscous=True)`, g = 9.81 (its base height
// d1 = 0.6718 m does not enter the dynamics).
const Q: [f64; 6] = [0.3, 0.8, -1.2, 0.5, 0.9, -0.4];
const QD: [f64; 6] = [0.5, -0.7, 1.1, -0.3, 0.8, 1.2];
const QDD: [f64; 6] = [1.0, -2.0, 0.5, 3.0, -1.5, 2.5];
const RTB_RNEA: [f64; 6] = [
    4.8617596365807465,
    18.589834161996283,
    2.669200209949837,
    0.5759796724553287,
    -0.2735903551486411,
    0.485344572722719,
];
const RTB_GRAVITY: [f64; 6] = [
    0.0,
    28.830283720378645,
    3.6232822881454791,
    -4.1318268147178417e-03,
    -1.4382333011250607e-02,
    0.0,
];
#[rustfmt::skip]
const RTB_M: [[f64; 6]; 6] = [
    [3.3871848299110017e+00, -6.3907117090193710e-01, -1.2693223186713518e-01, 7.7510623858564919e-04, -8.8741688479326820e-04, 3.3609604722439817e-05],
    [-6.3907117090193710e-01, 5.1598368323697850e+00, 7.2380719369216973e-01, -9.4950188867952889e-04, 1.4754483709877946e-03, 1.5021877022052887e-05],
    [-1.2693223186713515e-01, 7.2380719369216973e-01, 9.3757973395255467e-01, -5.1421712877898343e-04, 1.1961445608003290e-03, 1.5021877022052887e-05],
    [7.7510623858565721e-04, -9.4950188867952868e-04, -5.1421712877898387e-04, 1.9255467171141158e-01, 0.0, 2.4864398730826579e-05],
    [-8.8741688479326830e-04, 1.4754483709877946e-03, 1.1961445608003292e-03, 0.0, 1.7134845165700002e-01, 0.0],
    [3.3609604722439817e-05, 1.5021877022052885e-05, 1.5021877022052885e-05, 2.4864398730826579e-05, 0.0, 1.9410450566800005e-01],
];
#[rustfmt::skip]
const RTB_C: [[f64; 6]; 6] = [
    [4.9189640216895214e-01, -3.3953700035062861e-01, -2.0714428266229140e-01, -2.1607712561164710e-04, 4.2546843976787655e-04, -1.0396288502943097e-05],
    [6.4169948232726326e-01, -1.4513527231274126e-01, -5.3906006906613332e-02, -1.0262865344656627e-03, -2.5567147588631176e-03, 4.5546704169685729e-06],
    [1.8433405946491610e-01, -9.2030494032660573e-02, -8.0122862653267196e-04, -7.5004951539695778e-04, -1.2043961383958585e-03, 4.5546704169407716e-06],
    [-1.7889224571457298e-04, 1.1786486500698591e-03, 7.5356038149572424e-04, 7.8749214823335771e-05, 1.2176814401837254e-04, -1.6570254231154973e-05],
    [5.4097375711216857e-04, 2.0263082566181938e-05, 6.9495975526354939e-04, -1.2176814401837382e-04, 0.0, -1.9935002308017894e-06],
    [-1.0396288502967315e-05, -3.2673766478519499e-06, -3.2673766478519499e-06, -8.4962068769243586e-06, 1.9935002308017097e-06, 0.0],
];

fn m6(rows: &[[f64; 6]; 6]) -> Matrix6<f64> {
    Matrix6::from_fn(|i, j| rows[i][j])
}

#[test]
fn matches_the_robotics_toolbox_at_a_general_configuration() {
    let d = PumaDynamics::armstrong();
    let (q, qd, qdd) = (Vector6::from(Q), Vector6::from(QD), Vector6::from(QDD));
    let tau = d.rnea(&q, &qd, &qdd);
    assert!(relv(&tau, &Vector6::from(RTB_RNEA)) < 1e-12, "{tau}");
    let g = d.gravity_torque(&q);
    assert!(relv(&g, &Vector6::from(RTB_GRAVITY)) < 1e-12, "{g}");
    let m = d.mass_matrix(&q);
    assert!(rel(&m, &m6(&RTB_M)) < 1e-12, "{m}");
    let c = d.coriolis_matrix(&q, &qd);
    assert!(rel(&c, &m6(&RTB_C)) < 1e-10, "{c}");
}

#[test]
fn gravity_at_the_zero_pose_matches_a_hand_calculation() {
    // At q = 0 (standard frames) axes 2 and 3 point along −y and every centre of mass
    // beyond joint 2 lies at a known x: link 2 at a2 − 0.3638 = 0.068, link 3 at
    // a2 + a3 − 0.0203 = 0.4318, links 4–6 at the wrist centre a2 + a3 = 0.4521 m.
    // Holding torque τ2 = g Σ m x_c; τ3 = g Σ_{k≥3} m (x_c − a2). Corke's gravload(qz)
    // reports 37.4837 and 0.248929 N·m.
    let d = PumaDynamics::armstrong();
    let g = d.gravity_torque(&Vector6::zeros());
    let (a2, a3) = (0.4318, 0.0203);
    let wrist = 0.82 + 0.34 + 0.09;
    let tau2 = 9.81 * (17.4 * (a2 - 0.3638) + 4.8 * (a2 + a3 - 0.0203) + wrist * (a2 + a3));
    let tau3 = 9.81 * (wrist * a3);
    assert!((g[1] - tau2).abs() < 1e-12, "{} vs {tau2}", g[1]);
    assert!((g[1] - 37.483_666_65).abs() < 1e-6);
    assert!((g[2] - tau3).abs() < 1e-12, "{} vs {tau3}", g[2]);
    for i in [0, 3, 4, 5] {
        assert!(g[i].abs() < 1e-12, "joint {i}: {}", g[i]);
    }
}

#[test]
fn mass_matrix_is_symmetric_positive_definite_at_random_configurations() {
    let d = PumaDynamics::armstrong();
    let mut rng = Rng(tether_models::rng::SplitMix64::new(1));
    for _ in 0..200 {
        let q = rng.vec6(3.0);
        let m = d.mass_matrix(&q);
        assert!((m - m.transpose()).amax() < 1e-15 * m.amax());
        let eig = m.symmetric_eigenvalues();
        assert!(eig.min() > 0.0, "not PD at {q}: {eig}");
        // The rotor inertia alone bounds it from below.
        let rotor_min = d
            .rotor_reflected_kg_m2
            .iter()
            .cloned()
            .fold(f64::INFINITY, f64::min);
        assert!(eig.min() >= rotor_min * (1.0 - 1e-12), "{eig}");
    }
}

#[test]
fn mass_matrix_columns_are_rnea_with_unit_accelerations() {
    let d = PumaDynamics::armstrong();
    let mut rng = Rng(tether_models::rng::SplitMix64::new(2));
    let q = rng.vec6(2.0);
    let cfg = d.configure(&q);
    let m = d.mass_matrix_at(&cfg);
    for j in 0..6 {
        let mut e = Vector6::zeros();
        e[j] = 1.0;
        let col = d.rnea_at(&cfg, &Vector6::zeros(), &e, false);
        assert!((col - m.column(j)).amax() < 1e-14, "column {j}");
    }
}

#[test]
fn inverse_dynamics_of_forward_dynamics_returns_the_torques() {
    let d = PumaDynamics::armstrong();
    let mut rng = Rng(tether_models::rng::SplitMix64::new(3));
    for _ in 0..100 {
        let (q, qd) = (rng.vec6(3.0), rng.vec6(2.0));
        let tau = rng.vec6(50.0);
        let qdd = d.forward_dynamics(&q, &qd, &tau).unwrap();
        let back = d.rnea(&q, &qd, &qdd);
        assert!(relv(&back, &tau) < 1e-9, "{back} vs {tau}");
    }
}

#[test]
fn coriolis_matrix_reproduces_rnea_and_is_christoffel() {
    let d = PumaDynamics::armstrong();
    let mut rng = Rng(tether_models::rng::SplitMix64::new(4));
    for _ in 0..50 {
        let (q, qd) = (rng.vec6(3.0), rng.vec6(2.0));
        let c = d.coriolis_matrix(&q, &qd);
        let cqd_g = c * qd + d.gravity_torque(&q);
        let rnea = d.rnea(&q, &qd, &Vector6::zeros());
        assert!(
            (cqd_g - rnea).amax() < 1e-12 * rnea.amax().max(1.0),
            "{cqd_g} vs {rnea}"
        );
    }
}

#[test]
fn mass_matrix_partials_match_finite_differences() {
    let d = PumaDynamics::armstrong();
    let mut rng = Rng(tether_models::rng::SplitMix64::new(5));
    let q = rng.vec6(2.5);
    let partials = d.mass_matrix_partials(&q);
    let h = 1e-6;
    for (k, dk) in partials.iter().enumerate() {
        let mut e = Vector6::zeros();
        e[k] = h;
        let fd = (d.mass_matrix(&(q + e)) - d.mass_matrix(&(q - e))) / (2.0 * h);
        assert!((dk - fd).amax() < 1e-8, "k = {k}: {dk} vs {fd}");
    }
}

#[test]
fn m_dot_minus_two_c_is_skew_symmetric() {
    // Ṁ by central differences of M along q̇, C from the Christoffel symbols.
    let d = PumaDynamics::armstrong();
    let mut rng = Rng(tether_models::rng::SplitMix64::new(6));
    for _ in 0..20 {
        let (q, qd) = (rng.vec6(3.0), rng.vec6(2.0));
        let h = 1e-6;
        let m_dot = (d.mass_matrix(&(q + qd * h)) - d.mass_matrix(&(q - qd * h))) / (2.0 * h);
        let n = m_dot - 2.0 * d.coriolis_matrix(&q, &qd);
        let asym = (n + n.transpose()).amax();
        assert!(asym < 1e-7 * m_dot.amax().max(1.0), "‖N + Nᵀ‖ = {asym}");
        // and the test can fail: Ṁ − C = Cᵀ is not skew.
        let wrong = m_dot - d.coriolis_matrix(&q, &qd);
        assert!((wrong + wrong.transpose()).amax() > 1e-3 * m_dot.amax());
    }
}
