//! Stewart leader kinematics: neutral pose, IK, Jp⁻¹ against finite differences, FK round
//! trips and failures, the stroke against the workspace.

use nalgebra::{Matrix6, Vector6};
use tether_models::stewart::geometry::twist_from_pose_rate;
use tether_models::stewart::kinematics::{solve_pose, POSE_AXES};
use tether_models::stewart::{
    forward_kinematics, FkError, FkOptions, Geometry, LeaderRig, Legs, Pose, Stroke, Workspace,
};

/// Deterministic uniform numbers in [-1, 1) (splitmix64).
struct Rng(tether_models::rng::SplitMix64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0.symmetric()
    }
    fn pose_in(&mut self, ws: &Workspace) -> Pose {
        Pose::from_fn(|i, _| self.next() * ws.half_widths[i])
    }
}

fn setup() -> (LeaderRig, Geometry, Stroke, Workspace) {
    let rig = LeaderRig::paper();
    let g = Geometry::new(&rig.geometry);
    let s = Stroke::new(&rig.actuator);
    let w = Workspace::new(&rig.workspace);
    (rig, g, s, w)
}

#[test]
fn neutral_legs_are_equal_and_0_2485_m_long() {
    let (_, g, _, _) = setup();
    let legs = Legs::new(&g, &Pose::zeros());
    // Hand calculation: horizontal offset² = ra² + rb² − 2 ra rb cos(33.5°), plus H².
    let d = (60.0f64 - 8.0 - 18.5).to_radians();
    let want = (0.110f64.powi(2) + 0.1725f64.powi(2) - 2.0 * 0.110 * 0.1725 * d.cos()
        + 0.227f64.powi(2))
    .sqrt();
    for i in 0..6 {
        assert!((legs.lengths_m[i] - want).abs() < 1e-12, "leg {i}");
    }
    assert!((want - 0.2485).abs() < 0.0005, "{want}");
    // Every base joint on rb, every platform joint on ra, legs 2k/2k+1 share a base pair.
    for i in 0..6 {
        assert!((g.base_joints_m[i].norm() - 0.1725).abs() < 1e-15);
        assert!((g.platform_joints_m[i].norm() - 0.110).abs() < 1e-15);
    }
    for k in 0..3 {
        let pair = (g.base_joints_m[2 * k] - g.base_joints_m[2 * k + 1]).norm();
        assert!((pair - 2.0 * 0.1725 * 8f64.to_radians().sin()).abs() < 1e-12);
    }
}

#[test]
fn ik_units_are_unit_and_legs_close_the_loop() {
    let (_, g, _, ws) = setup();
    let mut rng = Rng(tether_models::rng::SplitMix64::new(1));
    for _ in 0..200 {
        let pose = rng.pose_in(&ws);
        let legs = Legs::new(&g, &pose);
        for i in 0..6 {
            assert!((legs.units[i].norm() - 1.0).abs() < 1e-14);
            // Eq. 5: L a = u + R s − B.
            let closed = g.origin_m(&pose) + legs.rotation * g.platform_joints_m[i]
                - g.base_joints_m[i]
                - legs.units[i] * legs.lengths_m[i];
            assert!(closed.norm() < 1e-15);
        }
    }
}

#[test]
fn inverse_jacobian_matches_finite_differences_of_ik() {
    let (_, g, _, ws) = setup();
    let mut rng = Rng(tether_models::rng::SplitMix64::new(2));
    let h = 1e-6;
    for _ in 0..50 {
        let pose = rng.pose_in(&ws);
        let legs = Legs::new(&g, &pose);
        let jp_inv = legs.inverse_jacobian();
        let jq = legs.pose_jacobian(&pose);
        // Central differences of L(q) along each pose coordinate.
        let mut fd = Matrix6::zeros();
        for c in 0..6 {
            let mut dq = Pose::zeros();
            dq[c] = h;
            let lp = Legs::new(&g, &(pose + dq)).lengths_m;
            let lm = Legs::new(&g, &(pose - dq)).lengths_m;
            fd.set_column(c, &((lp - lm) / (2.0 * h)));
        }
        let rel = (jq - fd).norm() / fd.norm();
        assert!(rel < 1e-6, "pose-rate Jacobian vs FD: {rel:e}");
        // Jp⁻¹ acts on the twist: it agrees with FD through ω = E η̇ for any rate.
        let rate = Vector6::from_fn(|_, _| rng.next());
        let tw = twist_from_pose_rate(&pose, &rate);
        let by_jp = jp_inv * tw;
        let by_fd = fd * rate;
        assert!((by_jp - by_fd).norm() / by_fd.norm() < 1e-6);
        assert!((legs.leg_speeds(&tw) - by_jp).norm() < 1e-15);
        // Jp is its inverse, and maps leg speeds back to the twist.
        let jp = legs.jacobian().unwrap();
        assert!((jp * jp_inv - Matrix6::identity()).norm() < 1e-10);
        let back = legs.twist_from_leg_speeds(&by_jp).unwrap();
        assert!((back - tw).norm() < 1e-10 * tw.norm());
    }
}

#[test]
fn fk_inverts_ik_across_the_workspace() {
    let (_, g, s, ws) = setup();
    let mut rng = Rng(tether_models::rng::SplitMix64::new(3));
    let opts = FkOptions::default();
    let mut worst_iters = 0;
    for _ in 0..500 {
        let pose = rng.pose_in(&ws);
        let lengths = Legs::new(&g, &pose).lengths_m;
        // Cold start from neutral.
        let (got, iters) = forward_kinematics(&g, &s, &lengths, &Pose::zeros(), &opts).unwrap();
        assert!((got - pose).amax() < 1e-9, "{pose} -> {got}");
        worst_iters = worst_iters.max(iters);
        // Warm start from a pose 1 ms of trajectory (80) away converges fast.
        let near = pose + Pose::from_fn(|i, _| 1e-4 * ws.half_widths[i]);
        let (got, iters) = forward_kinematics(&g, &s, &lengths, &near, &opts).unwrap();
        assert!((got - pose).amax() < 1e-9);
        assert!(iters <= 3, "warm start took {iters}");
    }
    assert!(worst_iters <= 8, "cold start took {worst_iters}");
}

#[test]
fn fk_reports_failure_instead_of_garbage() {
    let (_, g, s, _) = setup();
    let opts = FkOptions::default();
    let neutral = Legs::new(&g, &Pose::zeros()).lengths_m;
    // Every leg 0.2 m longer: beyond the stroke.
    let long = neutral.add_scalar(0.2);
    match forward_kinematics(&g, &s, &long, &Pose::zeros(), &opts) {
        Err(FkError::OutsideWorkspace { leg: 0, length_m }) => {
            assert!((length_m - long[0]).abs() < 1e-15)
        }
        other => panic!("{other:?}"),
    }
    // Legs of 1 cm: the platform joints of legs 0 and 1 are 0.146 m apart, their base
    // joints 0.048 m apart, so no pose has them. Without the stroke check Newton must
    // say it failed.
    let short = Vector6::repeat(0.01);
    match solve_pose(&g, &short, &Pose::zeros(), &opts) {
        Err(FkError::NotConverged { iterations, .. }) => assert!(iterations > 0),
        Err(FkError::Singular) => {}
        other => panic!("{other:?}"),
    }
    // One leg inconsistent with the other five, inside the stroke: no nearby pose either,
    // and whatever comes back must satisfy the lengths.
    let mut odd = neutral;
    odd[0] += 0.06;
    odd[1] -= 0.04;
    if let Ok((pose, _)) = forward_kinematics(&g, &s, &odd, &Pose::zeros(), &opts) {
        let l = Legs::new(&g, &pose).lengths_m;
        assert!((l - odd).amax() < 1e-9);
    }
    // Error text is useful.
    let e = FkError::NotConverged {
        iterations: 25,
        residual_m: 1e-3,
    };
    assert!(e.to_string().contains("25 iterations"));
}

#[test]
fn stroke_covers_the_workspace_box() {
    let (rig, g, s, ws) = setup();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut visit = |pose: &Pose| {
        let l = Legs::new(&g, pose).lengths_m;
        lo = lo.min(l.min());
        hi = hi.max(l.max());
    };
    // All 3⁶ combinations of {−1, 0, +1} half-widths (corners, edges, faces, centre).
    for n in 0..729u32 {
        let mut m = n;
        let pose = Pose::from_fn(|i, _| {
            let d = (m % 3) as f64 - 1.0;
            m /= 3;
            d * ws.half_widths[i]
        });
        visit(&pose);
    }
    let mut rng = Rng(tether_models::rng::SplitMix64::new(4));
    for _ in 0..20_000 {
        visit(&rng.pose_in(&ws));
    }
    println!(
        "leg length over the workspace box: {lo:.5} .. {hi:.5} m; stroke {} .. {} m",
        s.min_length_m, s.max_length_m
    );
    // The stops sit beyond the box (with a margin) but not absurdly far.
    assert!(s.min_length_m < lo - 0.002 && s.max_length_m > hi + 0.002);
    assert!(s.min_length_m > lo - 0.01 && s.max_length_m < hi + 0.01);
    // The rig file quotes these figures.
    assert!(
        (lo - 0.1905).abs() < 0.0001 && (hi - 0.3185).abs() < 0.0001,
        "{lo} {hi}"
    );
    assert_eq!(rig.workspace.max_z_m, 0.017);
}

#[test]
fn workspace_names_the_axis_outside() {
    let (_, _, _, ws) = setup();
    let mut p = Pose::zeros();
    assert!(ws.contains(&p));
    p[5] = 21f64.to_radians();
    let (axis, v) = ws.violation(&p).unwrap();
    assert_eq!(POSE_AXES[axis], "yaw");
    assert_eq!(v, p[5]);
    p[5] = f64::NAN;
    assert!(!ws.contains(&p));
}
