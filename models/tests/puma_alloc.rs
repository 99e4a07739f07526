//! No heap allocation in the follower's per-step work: a counting global allocator
//! watches 1000 plant steps and 1000 Jacobian + DLS solutions. (One test in this binary,
//! so no other test allocates concurrently.)
#![allow(unsafe_code)] // a GlobalAlloc impl is unsafe by definition; it only counts.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::Vector6;
use tether_models::plant::Plant;
use tether_models::puma::{Damping, FollowerPlant, FollowerRig};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator unchanged; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn plant_steps_and_dls_do_not_allocate() {
    let rig = FollowerRig::standard();
    let mut plant = FollowerPlant::new(&rig);
    let chain = rig.task_chain();
    let damping = Damping::Manipulability {
        lambda_max: 0.05,
        w0: 0.02,
    };
    let twist = Vector6::new(0.1, -0.05, 0.02, 0.1, 0.2, -0.1);
    // Warm up (lazy statics, first-use paths), then count.
    plant.step(&[1.0; 6], 100e-6);
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let mut acc = 0.0;
    for k in 0..1000 {
        // Drive joint 5 into its stop on the way, so the impact path is covered too.
        let v = [3.0, -3.0, 2.0, 1.0, 48.0, -1.0];
        let r = plant.step(&v, 100e-6);
        acc += f64::from(r.at_hard_stop) + plant.energy_j() * 1e-9;
        let q = Vector6::from_fn(|i, _| plant.axis_position(i));
        let j = chain.jacobian(&q);
        let qd = damping.solve(&j, &twist).map(|s| s.qd).unwrap_or_default();
        acc += qd[k % 6] * 1e-12;
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert!(acc.is_finite());
    assert_eq!(
        after - before,
        0,
        "{} allocations in 1000 steps",
        after - before
    );
}
