//! One control tick of both rigs (issue 5 target ≤ 3 µs): the phase-2 step — Stewart IK and
//! Jp, PUMA FK, Jacobian and DLS, S and K, twelve set points — plus the phase-1 step, with
//! a baseline of the PUMA Jacobian + DLS alone measured in the same run.

#![allow(missing_docs)] // criterion_group! generates undocumented functions

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::Vector6;
use tether_host::teleop::{build_model, Feedback, Teleop, TeleopSettings};
use tether_models::puma::{dls_inverse, FollowerRig};
use tether_models::stewart::LeaderRig;

fn ticks(c: &mut Criterion) {
    let model = build_model(
        &LeaderRig::paper(),
        &FollowerRig::standard(),
        &TeleopSettings::default(),
    );
    let rest = Teleop::record(model.clone(), 0.002).rest_setpoints();
    let fb = Feedback {
        leader_legs_m: rest.leader_legs_m,
        leader_leg_speeds_m_s: Vector6::repeat(0.01),
        follower_q_rad: rest.follower_q_rad,
        follower_qd_rad_s: Vector6::repeat(0.1),
    };
    // A recording long enough for every iteration criterion runs.
    let mut record = Teleop::record(model.clone(), 0.002);
    for _ in 0..3000 {
        let _ = record.step(&fb);
    }
    let recording = record.into_recording();

    c.bench_function("baseline: PUMA Jacobian + 6x6 DLS", |b| {
        let q = rest.follower_q_rad;
        b.iter(|| dls_inverse(&model.follower_chain.jacobian(black_box(&q)), 0.05))
    });
    c.bench_function("control tick, phase 1 (IK, Jp⁻¹, FK, Js, K)", |b| {
        let mut t = Teleop::record(model.clone(), 0.002);
        b.iter(|| {
            if t.phase() == tether_host::teleop::Phase::Record {
                let _ = t.step(black_box(&fb));
            }
        })
    });
    c.bench_function(
        "control tick, phase 2 (IK, Jp, FK, Js, DLS, S, K, CLIK)",
        |b| {
            b.iter_batched_ref(
                || Teleop::track(model.clone(), recording.clone()),
                |t| {
                    for _ in 0..100 {
                        let _ = black_box(t.step(black_box(&fb)));
                    }
                },
                criterion::BatchSize::LargeInput,
            )
        },
    );
}

criterion_group!(benches, ticks);
criterion_main!(benches);
