//! No heap allocation in the follower's per-step work: a counting global allocator
//! watches 1000 plant steps, joint 5 driven into its stop within them (the impact path),
//! and 1000 Jacobian + DLS solutions. (One test in this binary, so no other test allocates
//! concurrently.)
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
    // Joint 5 a little short of its upper stop, moving towards it: from the rest pose the
    // drive below takes 5303 steps to get there.
    const JOINT_5: usize = 4;
    let stop_rad = rig.chain().ranges[JOINT_5].max_rad;
    let mut q = *plant.joint_angles();
    let mut qd = Vector6::zeros();
    q[JOINT_5] = stop_rad - 0.02;
    qd[JOINT_5] = 2.0;
    plant.set_state(&q, &qd).expect("inside the stops");
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let mut acc = 0.0;
    let (mut first_at_stop, mut steps_at_stop) = (None, 0);
    for k in 0..1000 {
        // 48 V on joint 5 keeps pushing it into its stop: an impact at every step there.
        let v = [3.0, -3.0, 2.0, 1.0, 48.0, -1.0];
        let r = plant.step(&v, 100e-6);
        if r.at_hard_stop & (1 << JOINT_5) != 0 {
            first_at_stop.get_or_insert(k);
            steps_at_stop += 1;
        }
        acc += f64::from(r.at_hard_stop) + plant.energy_j() * 1e-9;
        let q = Vector6::from_fn(|i, _| plant.axis_position(i));
        let j = chain.jacobian(&q);
        let qd = damping.solve(&j, &twist).map(|s| s.qd).unwrap_or_default();
        acc += qd[k % 6] * 1e-12;
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert!(acc.is_finite());
    let first = first_at_stop.expect("joint 5 reached its stop within the 1000 steps");
    assert!(
        first < 500 && steps_at_stop >= 500,
        "joint 5 at its stop from step {first}, {steps_at_stop} steps there"
    );
    assert_eq!(plant.joint_angles()[JOINT_5], stop_rad, "held at the stop");
    assert_eq!(
        after - before,
        0,
        "{} allocations in 1000 steps",
        after - before
    );
}
