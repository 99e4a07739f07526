//! One lock-step cycle of a 6-axis CiA 402 rig, host side only: stage six CSP set points
//! (with their limit and step checks), build the packed RPDOs and SYNC, and take in six
//! TPDO1s — the sans-I/O `RigCore`, no bus and no drives.
#![allow(missing_docs)] // criterion_group! generates undocumented items

use std::f64::consts::TAU;

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use tether_canopen::CanMsg;
use tether_drivers::cia402::{AxisConfig, PdoLayout, RigBusConfig, RigCore, SoftLimits};
use tether_hal::axis::{AxisKind, Command, Mode, MotorDrive};
use tether_hal::Instant;

fn config(layout: PdoLayout) -> RigBusConfig {
    let axes = (1..=6)
        .map(|id| AxisConfig {
            node_id: id,
            kind: AxisKind::Linear,
            counts_per_revolution: 4096,
            load_per_motor_rad: 0.002 / (16.0 * TAU),
            load_at_zero_count: 0.2485,
            soft_limits: SoftLimits {
                min: 0.23,
                max: 0.27,
            },
            max_step: 1e-3,
            max_effort: None,
        })
        .collect();
    let mut c = RigBusConfig::new("bench", axes, Mode::Position, 2000);
    c.layout = layout;
    c
}

fn feedback(layout: PdoLayout, k: i32) -> Vec<CanMsg> {
    (1..=6u16)
        .map(|id| {
            let mut d = [0u8; 8];
            match layout {
                PdoLayout::Packed => {
                    d[..4].copy_from_slice(&(k + id as i32).to_le_bytes());
                    d[4..].copy_from_slice(&10i32.to_le_bytes());
                    CanMsg::new(0x180 + id, &d).unwrap()
                }
                PdoLayout::PerNode => {
                    d[..2].copy_from_slice(&0x0227u16.to_le_bytes());
                    d[2..6].copy_from_slice(&(k + id as i32).to_le_bytes());
                    CanMsg::new(0x180 + id, &d[..6]).unwrap()
                }
            }
        })
        .collect()
}

fn bench_layout(c: &mut Criterion, name: &str, layout: PdoLayout) {
    let mut core = RigCore::new(config(layout)).unwrap();
    // Enabled drives: a status TPDO (packed) or TPDO1 (per node) saying Operation enabled.
    let t0 = Instant::ZERO;
    core.begin_cycle(t0);
    while core.poll_transmit().is_some() {}
    for id in 1..=6u16 {
        let m = match layout {
            PdoLayout::Packed => CanMsg::new(0x280 + id, &[0x27, 0x02, 0, 0, 0, 0]).unwrap(),
            PdoLayout::PerNode => CanMsg::new(0x280 + id, &[0; 6]).unwrap(),
        };
        core.handle_frame(t0, &m);
    }
    for m in feedback(layout, 0) {
        core.handle_frame(t0, &m);
    }
    core.end_cycle();
    let frames = feedback(layout, 0);
    let mut k = 1u64;
    c.bench_function(name, |b| {
        b.iter(|| {
            let now = Instant::from_micros(2000 * k);
            let x = 0.2485 + 1e-6 * (k % 100) as f64;
            for a in core.axes_mut() {
                a.set_command(Command::Position {
                    position: x,
                    velocity_ff: 0.0,
                })
                .unwrap();
            }
            core.begin_cycle(now);
            let mut n = 0;
            while let Some(m) = core.poll_transmit() {
                n += m.len();
            }
            for m in &frames {
                core.handle_frame(now, m);
            }
            k += 1;
            black_box((n, core.end_cycle()))
        })
    });
}

fn cycle(c: &mut Criterion) {
    bench_layout(c, "cia402 core cycle, 6 axes, packed", PdoLayout::Packed);
    bench_layout(c, "cia402 core cycle, 6 axes, per node", PdoLayout::PerNode);
}

criterion_group!(benches, cycle);
criterion_main!(benches);
