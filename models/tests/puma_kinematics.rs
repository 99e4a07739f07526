//! PUMA 560 kinematics: Jacobian against finite differences of FK (both presets), the
//! relation between the paper's Table IV chain and the standard chain, reference poses.

#![allow(clippy::excessive_precision)] // reference values are pasted at full printed precision

use nalgebra::{Vector3, Vector6};
use tether_models::puma::dh::PAPER_FROM_STANDARD;
use tether_models::puma::kinematics::omega_from_rpy_rates;
use tether_models::puma::DhChain;

struct Rng(tether_models::rng::SplitMix64);
impl Rng {
    fn next_f64(&mut self) -> f64 {
        self.0.unit()
    }
    fn vec6(&mut self, half_range: f64) -> Vector6<f64> {
        Vector6::from_fn(|_, _| (2.0 * self.next_f64() - 1.0) * half_range)
    }
}

/// Central finite-difference Jacobian of the tool pose: position rows from the tool
/// point, angular rows from the rotation log of R(q + h eᵢ) R(q − h eᵢ)ᵀ.
fn fd_jacobian(chain: &DhChain, q: &Vector6<f64>) -> nalgebra::Matrix6<f64> {
    let h = 1e-6;
    let mut j = nalgebra::Matrix6::zeros();
    for i in 0..6 {
        let mut e = Vector6::zeros();
        e[i] = h;
        let (p, m) = (chain.tool_pose(&(q + e)), chain.tool_pose(&(q - e)));
        let v = (p.translation.vector - m.translation.vector) / (2.0 * h);
        let w = (p.rotation * m.rotation.inverse()).scaled_axis() / (2.0 * h);
        j.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
        j.fixed_view_mut::<3, 1>(3, i).copy_from(&w);
    }
    j
}

#[test]
fn jacobian_matches_finite_differences_for_both_presets() {
    let mut rng = Rng(tether_models::rng::SplitMix64::new(11));
    for chain in [
        DhChain::paper(),
        DhChain::standard().with_tool(0.0565),
        DhChain::standard(),
    ] {
        for _ in 0..200 {
            let q = rng.vec6(3.1);
            let j = chain.jacobian(&q);
            let fd = fd_jacobian(&chain, &q);
            let rel = (j - fd).amax() / j.amax();
            assert!(rel <= 1e-6, "rel {rel:e} at {q}");
        }
    }
}

#[test]
fn jacobian_matches_the_robotics_toolbox_at_qn() {
    // roboticstoolbox-python 1.5.0 Puma560().jacob0(qn), qn = (0, 45°, 180°, 0, 45°, 0).
    let qn = Vector6::new(
        0.0,
        45f64.to_radians(),
        180f64.to_radians(),
        0.0,
        45f64.to_radians(),
        0.0,
    );
    let j = DhChain::standard().jacobian(&qn);
    let s = 0.5f64.sqrt();
    #[rustfmt::skip]
    let want = nalgebra::Matrix6::new(
        0.15005, 1.4354267658086905e-02, 3.1968297577443816e-01, 0.0, 0.0, 0.0,
        5.9630314857461553e-01, 0.0, 0.0, 0.0, 0.0, 0.0,
        0.0, 5.9630314857461553e-01, 2.9097444045826432e-01, 0.0, 0.0, 0.0,
        0.0, 0.0, 0.0, s, 0.0, 1.0,
        0.0, -1.0, -1.0, 0.0, -1.0, 0.0,
        1.0, 0.0, 0.0, -s, 0.0, 0.0,
    );
    assert!((j - want).amax() < 1e-12, "{j}");
}

#[test]
fn the_paper_chain_is_the_standard_arm_with_another_zero() {
    // Standard chain without a3 and with the 56.5 mm tool vs Table IV through the joint
    // map: same orientation exactly, position within the paper's rounding
    // (149.5 vs 150.05 mm, 432 vs 431.8 mm).
    let mut std_no_a3 = DhChain::standard().with_tool(0.0565);
    std_no_a3.links[2].a_m = 0.0;
    let paper = DhChain::paper();
    let mut rng = Rng(tether_models::rng::SplitMix64::new(12));
    for _ in 0..200 {
        let q = rng.vec6(3.1);
        let a = std_no_a3.tool_pose(&q);
        let b = paper.tool_pose(&PAPER_FROM_STANDARD.apply(&q));
        assert!(a.rotation.angle_to(&b.rotation) < 1e-12);
        let dp = (a.translation.vector - b.translation.vector).norm();
        assert!(dp < 1.0e-3, "{dp}");
    }
    // With a3 = 20.3 mm kept, the paper chain is off by up to about a3.
    let full = DhChain::standard().with_tool(0.0565);
    let q = Vector6::new(0.2, 0.3, -0.4, 0.5, 0.6, 0.7);
    let dp = (full.tool_pose(&q).translation.vector
        - paper
            .tool_pose(&PAPER_FROM_STANDARD.apply(&q))
            .translation
            .vector)
        .norm();
    assert!(dp > 0.015 && dp < 0.025, "{dp}");
}

#[test]
fn twist_angular_part_maps_to_rpy_rates() {
    // The task vector's angle rates recovered from ω through E(α, β, γ) agree with a
    // finite difference of the task vector.
    let chain = DhChain::standard().with_tool(0.0565);
    let q = Vector6::new(0.1, 0.7, -0.9, 0.4, 0.8, -0.3);
    let qd = Vector6::new(0.2, -0.1, 0.3, 0.5, -0.4, 0.6);
    let tw = chain.twist(&q, &qd);
    let x = chain.task_vector(&q);
    let e = omega_from_rpy_rates(&Vector3::new(x[3], x[4], x[5]));
    let rpy_rate = e.try_inverse().unwrap() * tw.fixed_rows::<3>(3);
    let h = 1e-6;
    let fd = (chain.task_vector(&(q + qd * h)) - chain.task_vector(&(q - qd * h))) / (2.0 * h);
    assert!((fd.fixed_rows::<3>(0) - tw.fixed_rows::<3>(0)).amax() < 1e-8);
    assert!(
        (fd.fixed_rows::<3>(3) - rpy_rate).amax() < 1e-7,
        "{fd} vs {rpy_rate}"
    );
}
