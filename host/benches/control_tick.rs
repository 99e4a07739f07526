//! One control tick of both rigs (issue 5 target ≤ 3 µs per tick): the phase-2 step —
//! Stewart IK and Jp, PUMA FK, Jacobian and DLS, S and K, twelve set points — plus the
//! phase-1 step, each figure the time of one tick; with a baseline of the PUMA Jacobian +
//! DLS alone measured in the same run.

#![allow(missing_docs)] // criterion_group! generates undocumented functions

use std::time::{Duration, Instant};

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
    // Both phases per tick (criterion's figure is the time of one `step`), each from a
    // fresh controller every `TICKS_PER_RUN` ticks, made and dropped outside the timing:
    // phase 1's recording grows with every tick, and phase 2 must stay inside its
    // recording (past its end it holds the last sample, a cheaper tick).
    let ticks_per_run = TICKS_PER_RUN.min(recording.task.len() - 1 - model.lookahead_cycles);
    let per_tick = |b: &mut criterion::Bencher, fresh: &dyn Fn() -> Teleop| {
        b.iter_custom(|iters| {
            let mut timed = Duration::ZERO;
            let mut left = iters;
            while left > 0 {
                let n = left.min(ticks_per_run as u64);
                let mut t = fresh();
                let start = Instant::now();
                for _ in 0..n {
                    let _ = black_box(t.step(black_box(&fb)));
                }
                timed += start.elapsed();
                drop(t);
                left -= n;
            }
            timed
        })
    };
    c.bench_function(
        "control tick, phase 1 (IK, Jp⁻¹, FK, Js, K), per tick",
        |b| per_tick(b, &|| Teleop::record(model.clone(), 0.002)),
    );
    c.bench_function(
        "control tick, phase 2 (IK, Jp, FK, Js, DLS, S, K, CLIK), per tick",
        |b| per_tick(b, &|| Teleop::track(model.clone(), recording.clone())),
    );
}

/// Ticks of one controller before a fresh one (the recording holds 3000 cycles).
const TICKS_PER_RUN: usize = 2500;

criterion_group!(benches, ticks);
criterion_main!(benches);
