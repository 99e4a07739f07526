//! PUMA 560 follower hot paths: plant step (rigid body + six motors), RNEA, mass matrix,
//! Jacobian + 6×6 DLS: fixed λ, and the adaptive (manipulability) law where it damps
//! (`_damped`, `_near_singular`) and where it does not (`_undamped`); each pose is checked
//! for its λ before it is timed. Targets: step ≤ 1.4 µs, Jacobian + DLS ≤ 0.6 µs.

// criterion_group! generates an undocumented function.
#![allow(missing_docs)]

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector6;
use tether_models::plant::Plant;
use tether_models::puma::{dls_solve, manipulability, Damping, FollowerPlant, FollowerRig};

fn benches(c: &mut Criterion) {
    let rig = FollowerRig::standard();
    let dynamics = rig.dynamics();
    let chain = rig.task_chain();
    let q = rig.rest_pose_rad();
    let qd = Vector6::new(0.3, -0.2, 0.4, 1.0, -0.8, 1.5);
    let qdd = Vector6::new(1.0, -2.0, 0.5, 3.0, -1.5, 2.5);

    let mut plant = FollowerPlant::new(&rig);
    let v = [2.0, -1.0, 1.5, 0.5, -0.5, 0.2];
    c.bench_function("puma/plant_step", |b| {
        b.iter(|| {
            // Stay in the working range: re-centre every so often without allocating.
            if plant.time_s() > 0.5 {
                plant = FollowerPlant::new(&rig);
            }
            black_box(plant.step(black_box(&v), 100e-6))
        })
    });
    c.bench_function("puma/rnea", |b| {
        b.iter(|| dynamics.rnea(black_box(&q), black_box(&qd), black_box(&qdd)))
    });
    c.bench_function("puma/mass_matrix", |b| {
        b.iter(|| dynamics.mass_matrix(black_box(&q)))
    });
    c.bench_function("puma/forward_dynamics", |b| {
        b.iter(|| dynamics.forward_dynamics(black_box(&q), black_box(&qd), black_box(&qdd)))
    });
    // The adaptive law at three poses, each checked (untimed) to be what its name says:
    // away from the wrist singularity (w ≥ w0: λ = 0, the one-Cholesky path), inside the
    // damping band (w = w0 / 2: λ = λmax·√0.75, the damped path with its second
    // factorisation), and at the singularity's edge (w ≈ 0: λ ≈ λmax).
    let (lambda_max, w0) = (0.05, 0.02);
    let damping = Damping::Manipulability { lambda_max, w0 };
    let twist = Vector6::new(0.1, -0.05, 0.02, 0.1, 0.2, -0.1);
    let w_at = |q: &Vector6<f64>| manipulability(&chain.jacobian(q));
    let lambda_at = |q: &Vector6<f64>| damping.solve(&chain.jacobian(q), &twist).unwrap().lambda;
    assert_eq!(
        lambda_at(&q),
        0.0,
        "the rest pose is outside the damping band"
    );
    // Joint 5 towards 0 (the wrist singularity): bisect for w = w0 / 2.
    let mut near = q;
    near[4] = 0.01;
    let (mut lo, mut hi) = (near[4], q[4]);
    assert!(
        w_at(&near) < 0.5 * w0 && w_at(&q) > w0,
        "joint 5 spans the band"
    );
    let mut damped = q;
    for _ in 0..60 {
        damped[4] = 0.5 * (lo + hi);
        if w_at(&damped) < 0.5 * w0 {
            lo = damped[4];
        } else {
            hi = damped[4];
        }
    }
    let expect = lambda_max * 0.75f64.sqrt();
    assert!(
        (lambda_at(&damped) - expect).abs() < 1e-6 * lambda_max,
        "w = w0/2"
    );
    assert!(
        lambda_at(&near) > 0.99 * lambda_max,
        "near singular: λ ≈ λmax"
    );
    let adaptive = |name: &str, pose: Vector6<f64>, c: &mut Criterion| {
        c.bench_function(name, |b| {
            b.iter(|| {
                let j = chain.jacobian(black_box(&pose));
                damping.solve(&j, black_box(&twist))
            })
        });
    };
    adaptive("puma/jacobian_dls_adaptive_damped (w = w0/2)", damped, c);
    adaptive("puma/jacobian_dls_adaptive_near_singular (w ~ 0)", near, c);
    adaptive("puma/jacobian_dls_adaptive_undamped (w > w0)", q, c);
    c.bench_function("puma/jacobian_dls_fixed", |b| {
        b.iter(|| {
            let j = chain.jacobian(black_box(&q));
            dls_solve(&j, 0.01, black_box(&twist))
        })
    });
    c.bench_function("puma/jacobian", |b| {
        b.iter(|| chain.jacobian(black_box(&q)))
    });
}

criterion_group!(puma, benches);
criterion_main!(puma);
