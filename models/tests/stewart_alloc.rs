//! No heap allocation in the leader's hot paths: a counting global allocator (this test
//! binary only) sees zero allocations over 1000 plant steps, forward kinematics and
//! forward/inverse dynamics.
// A global allocator must be an `unsafe impl`; it forwards to the system allocator.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use tether_models::plant::Plant;
use tether_models::stewart::{
    forward_kinematics, paper_trajectory, FkOptions, Integrator, LeaderDynamics, LeaderPlant,
    LeaderRig, Legs, Stroke,
};

thread_local! {
    // Const-initialised: reading it never allocates.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

struct Counting;

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by this thread while running `f`.
fn allocations_in(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.with(Cell::get);
    f();
    ALLOCATIONS.with(Cell::get) - before
}

#[test]
fn hot_paths_do_not_allocate() {
    let rig = LeaderRig::paper();
    let dy = LeaderDynamics::new(&rig);
    let stroke = Stroke::new(&rig.actuator);
    let opts = FkOptions::default();
    let mut plants = [LeaderPlant::new(&rig), LeaderPlant::new(&rig)];
    plants[1].set_integrator(Integrator::RungeKutta4);
    // The counter itself works.
    assert!(allocations_in(|| drop(std::hint::black_box(vec![1u8; 16]))) >= 1);
    let n = allocations_in(|| {
        let mut guess = paper_trajectory(0.0).0;
        for k in 0..1000 {
            let t = k as f64 * 1e-3;
            let volts = [
                20.0 * (2.0 * t).sin(),
                -3.0,
                30.0, // clipped
                f64::NAN,
                0.0,
                5.0,
            ];
            for p in plants.iter_mut() {
                std::hint::black_box(p.step(&volts, 100e-6));
                std::hint::black_box(p.energy_j());
            }
            let (pose, rate, accel) = paper_trajectory(t);
            let legs = Legs::new(dy.geometry(), &pose);
            std::hint::black_box(legs.jacobian());
            let fk = forward_kinematics(dy.geometry(), &stroke, &legs.lengths_m, &guess, &opts);
            if let Ok((p, _)) = fk {
                guess = p;
            }
            let tau = dy.inverse_motor(&pose, &rate, &accel);
            if let Ok(tau) = tau {
                std::hint::black_box(dy.forward_motor(&pose, &rate, &tau).ok());
            }
        }
    });
    assert_eq!(n, 0, "allocations in the hot paths");
}
