//! Damped-least-squares inverse (eq. 77) and the damping laws, on the follower's task
//! chain (standard frames, 56.5 mm tool).

use nalgebra::{Matrix6, Vector6};
use tether_models::puma::dls::smallest_singular_value;
use tether_models::puma::FollowerRig;
use tether_models::puma::{dls_inverse, dls_solve, manipulability, Damping, DhChain, DlsError};

fn chain() -> DhChain {
    FollowerRig::standard().task_chain()
}

fn rest() -> Vector6<f64> {
    FollowerRig::standard().rest_pose_rad()
}

/// The rest pose with the wrist singular (θ5 = 0: axes 4 and 6 aligned).
fn wrist_singular() -> Vector6<f64> {
    let mut q = rest();
    q[4] = 0.0;
    q
}

const ADAPTIVE: Damping = Damping::Manipulability {
    lambda_max: 0.05,
    w0: 0.02,
};

#[test]
fn with_zero_damping_and_a_regular_jacobian_dls_is_the_inverse() {
    let j = chain().jacobian(&rest());
    let inv = j.try_inverse().unwrap();
    let dls = dls_inverse(&j, 0.0).unwrap();
    assert!((dls - inv).amax() < 1e-10 * inv.amax(), "{dls} vs {inv}");
    assert!((dls * j - Matrix6::identity()).amax() < 1e-10);
}

#[test]
fn the_rest_pose_is_well_conditioned() {
    // Robotics Toolbox: manipulability 0.10301 with the 56.5 mm tool, σ_min 0.1777.
    let j = chain().jacobian(&rest());
    let w = manipulability(&j);
    assert!((w - 0.103_008_78).abs() < 1e-6, "{w}");
    assert!((smallest_singular_value(&j) - 0.177_68).abs() < 1e-4);
    assert!(chain().within_ranges(&rest()));
}

#[test]
fn adaptive_damping_is_zero_away_from_singularities_and_positive_at_them() {
    let c = chain();
    assert_eq!(ADAPTIVE.lambda(&c.jacobian(&rest())), 0.0);
    let lam = ADAPTIVE.lambda(&c.jacobian(&wrist_singular()));
    assert!((lam - 0.05).abs() < 1e-6, "{lam}");
    // Elbow stretched too (θ3 with the forearm in line with the upper arm).
    let mut stretched = wrist_singular();
    stretched[2] = -90f64.to_radians() - (0.0203f64 / 0.4318).atan();
    assert!(manipulability(&c.jacobian(&stretched)) < 1e-12);
    assert!(ADAPTIVE.lambda(&c.jacobian(&stretched)) > 0.0);
    // Chiaverini's variant agrees on both ends.
    let ssv = Damping::SmallestSingularValue {
        lambda_max: 0.05,
        epsilon: 0.05,
    };
    assert_eq!(ssv.lambda(&c.jacobian(&rest())), 0.0);
    assert!(ssv.lambda(&c.jacobian(&wrist_singular())) > 0.049);
}

#[test]
fn joint_speeds_stay_bounded_at_a_singularity() {
    // ‖J* ẋ‖ ≤ ‖ẋ‖ / (2λ) for any twist (max of σ/(σ² + λ²)); undamped, the same twist
    // near the singularity asks for huge joint rates.
    let c = chain();
    let j = c.jacobian(&wrist_singular());
    assert_eq!(dls_inverse(&j, 0.0), Err(DlsError::Singular));
    let lambda = ADAPTIVE.lambda(&j);
    let twists = [
        Vector6::new(0.0, 0.0, 0.0, 0.2, -0.1, 0.3),
        Vector6::new(0.1, 0.05, -0.1, 0.0, 0.0, 0.0),
        Vector6::new(0.3, -0.2, 0.1, 0.5, 0.4, -0.6),
    ];
    for x in &twists {
        let qd = dls_solve(&j, lambda, x).unwrap();
        assert!(
            qd.norm() <= x.norm() / (2.0 * lambda) * (1.0 + 1e-9),
            "{qd}"
        );
    }
    let mut near = wrist_singular();
    near[4] = 1e-4;
    let jn = c.jacobian(&near);
    let wild = dls_solve(&jn, 0.0, &twists[0]).unwrap();
    assert!(
        wild.norm() > 100.0 * twists[0].norm() / (2.0 * lambda),
        "{wild}"
    );
}

#[test]
fn the_dls_solution_minimises_the_damped_cost() {
    // Normal equation of ‖J q̇ − ẋ‖² + λ²‖q̇‖²: Jᵀ(J q̇ − ẋ) + λ² q̇ = 0.
    let c = chain();
    let x = Vector6::new(0.3, -0.2, 0.1, 0.5, 0.4, -0.6);
    for q in [rest(), wrist_singular()] {
        let j = c.jacobian(&q);
        let lambda = 0.03;
        let qd = dls_solve(&j, lambda, &x).unwrap();
        let grad = j.transpose() * (j * qd - x) + qd * (lambda * lambda);
        assert!(grad.amax() < 1e-12, "{grad}");
        let via_inverse = dls_inverse(&j, lambda).unwrap() * x;
        assert!((via_inverse - qd).amax() < 1e-10);
    }
}

#[test]
fn the_one_pass_adaptive_solve_matches_the_two_step_one() {
    let c = chain();
    let x = Vector6::new(0.3, -0.2, 0.1, 0.5, 0.4, -0.6);
    let mut near = rest();
    near[4] = 0.01;
    for q in [rest(), near, wrist_singular()] {
        let j = c.jacobian(&q);
        let lambda = ADAPTIVE.lambda(&j);
        let one = ADAPTIVE.solve(&j, &x).unwrap();
        assert!(
            (one.lambda - lambda).abs() < 1e-9 * ADAPTIVE_MAX,
            "{} vs {lambda}",
            one.lambda
        );
        let two = dls_solve(&j, lambda, &x).unwrap();
        assert!(
            (one.qd - two).amax() < 1e-6 * two.amax().max(1.0),
            "{} vs {two}",
            one.qd
        );
    }
    assert_eq!(
        ADAPTIVE.solve(&c.jacobian(&rest()), &x).unwrap().lambda,
        0.0
    );
}

const ADAPTIVE_MAX: f64 = 0.05;
