//! PUMA 560 follower hot paths: plant step (rigid body + six motors), RNEA, mass matrix,
//! Jacobian + 6×6 DLS. Targets: step ≤ 1.4 µs, Jacobian + DLS ≤ 0.6 µs.

// criterion_group! generates an undocumented function.
#![allow(missing_docs)]

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector6;
use tether_models::plant::Plant;
use tether_models::puma::{dls_solve, Damping, FollowerPlant, FollowerRig};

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
    let damping = Damping::Manipulability {
        lambda_max: 0.05,
        w0: 0.02,
    };
    let twist = Vector6::new(0.1, -0.05, 0.02, 0.1, 0.2, -0.1);
    c.bench_function("puma/jacobian_dls_adaptive", |b| {
        b.iter(|| {
            let j = chain.jacobian(black_box(&q));
            damping.solve(&j, black_box(&twist))
        })
    });
    let mut near = q;
    near[4] = 0.01; // inside w0: the damped path
    c.bench_function("puma/jacobian_dls_adaptive_near_singular", |b| {
        b.iter(|| {
            let j = chain.jacobian(black_box(&near));
            damping.solve(&j, black_box(&twist))
        })
    });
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
