//! Stewart leader speed: plant step (rigid body + six motors), warm-started forward
//! kinematics, inverse kinematics with Jp⁻¹ and Jp, forward and inverse dynamics.

// criterion_group! generates an undocumented function.
#![allow(missing_docs)]

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector6;
use tether_models::plant::Plant;
use tether_models::stewart::{
    forward_kinematics, paper_trajectory, FkOptions, Geometry, Integrator, LeaderDynamics,
    LeaderPlant, LeaderRig, Legs, Stroke,
};

fn plant_step(c: &mut Criterion) {
    let rig = LeaderRig::paper();
    for (name, integrator) in [
        (
            "leader plant step (symplectic Euler)",
            Integrator::SymplecticEuler,
        ),
        ("leader plant step (RK4)", Integrator::RungeKutta4),
    ] {
        let mut plant = LeaderPlant::new(&rig);
        plant.set_integrator(integrator);
        let mut n = 0u64;
        c.bench_function(name, |b| {
            b.iter(|| {
                // Reverse every 2000 steps so the platform oscillates instead of drifting
                // into the stops.
                n += 1;
                let v = if (n / 2000).is_multiple_of(2) {
                    3.0
                } else {
                    -3.0
                };
                let volts = [v, -v, v, -v, v, -v];
                black_box(plant.step(black_box(&volts), 100e-6))
            })
        });
    }
}

fn kinematics(c: &mut Criterion) {
    let rig = LeaderRig::paper();
    let geo = Geometry::new(&rig.geometry);
    let stroke = Stroke::new(&rig.actuator);
    // Trajectory (80) sampled every 1 ms: warm start from the previous sample.
    let samples: Vec<_> = (0..5000)
        .map(|k| {
            let (pose, _, _) = paper_trajectory(k as f64 * 1e-3);
            (pose, Legs::new(&geo, &pose).lengths_m)
        })
        .collect();
    let opts = FkOptions::default();
    let mut k = 0usize;
    c.bench_function("stewart FK warm-started (1 ms along eq. 80)", |b| {
        b.iter(|| {
            k = (k + 1) % (samples.len() - 1);
            let guess = &samples[k].0;
            let lengths = &samples[k + 1].1;
            black_box(forward_kinematics(&geo, &stroke, lengths, guess, &opts))
        })
    });
    let pose = samples[1234].0;
    c.bench_function("stewart IK + Jp^-1", |b| {
        b.iter(|| {
            let legs = Legs::new(&geo, black_box(&pose));
            black_box(legs.inverse_jacobian())
        })
    });
    c.bench_function("stewart IK + Jp^-1 + Jp", |b| {
        b.iter(|| {
            let legs = Legs::new(&geo, black_box(&pose));
            black_box(legs.jacobian())
        })
    });
}

fn dynamics(c: &mut Criterion) {
    let rig = LeaderRig::paper();
    let dy = LeaderDynamics::new(&rig);
    let (pose, rate, accel) = paper_trajectory(1.3);
    let tau = Vector6::repeat(1e-4);
    c.bench_function("stewart forward dynamics", |b| {
        b.iter(|| black_box(dy.forward_motor(black_box(&pose), &rate, &tau)))
    });
    c.bench_function("stewart inverse dynamics", |b| {
        b.iter(|| black_box(dy.inverse_motor(black_box(&pose), &rate, &accel)))
    });
}

criterion_group!(benches, plant_step, kinematics, dynamics);
criterion_main!(benches);
