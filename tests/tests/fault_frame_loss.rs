//! Fault matrix, "frames dropped at 1 % and 5 %": with both simulators in real time losing
//! frames at their endpoints (each direction), the run completes by the stated rule — an
//! axis is lost only after `lost_after_missing` (10) consecutive cycles without feedback,
//! which such loss never reaches — and every loss is counted: by the host as missing
//! feedback per axis, by the bench as frames dropped. Loss during bring-up fails it,
//! naming the bus and the node, with nothing enabled.

mod fault_bench;

use std::sync::atomic::Ordering;

use fault_bench::{Bench, Options, SimKind, Watch, PERIOD_S};
use tether_drivers::cia402::{Cia402Rig, Pacing};
use tether_drivers::CanBus;
use tether_host::run::{enable_all, run_phase, stop_safely};
use tether_host::teleop::Teleop;

async fn run_with_loss(rate: f64) {
    let mut b = Bench::new(Options {
        pacing: Pacing::RealTime,
        sim: SimKind::RealTime { drop_rate: 0.0 },
        ..Options::default()
    })
    .await;
    // From the enable walk on (bring-up needs a clean bus, see below).
    b.set_loss(rate);
    enable_all(&mut b.leader, &mut b.follower, &b.plan)
        .await
        .expect("enabling survives the loss (controlwords are refreshed)");
    let mut teleop = Teleop::record(b.model.clone(), PERIOD_S);
    let exp = run_phase(
        &mut b.leader,
        &mut b.follower,
        &mut teleop,
        &b.plan,
        &mut Watch::new(),
    )
    .await
    .expect("the phase completes");
    b.set_loss(0.0);
    let stop = stop_safely(&mut b.leader, &mut b.follower, PERIOD_S).await;
    assert!(stop.at_rest_after.is_some(), "{stop:?}");
    let dropped = (b.lloss.dropped(), b.floss.dropped());
    let missing = (
        b.leader.stats().missing_feedback,
        b.follower.stats().missing_feedback,
    );
    let cycles = b.leader.stats().cycles;
    eprintln!(
        "{:.0} % loss: {cycles} cycles, frames dropped {dropped:?} (leader in {} / out {}), \
         axis-cycles without feedback {missing:?}, cycles with some missing {:?}, \
         {} overruns",
        rate * 100.0,
        b.lloss.dropped_in.load(Ordering::Relaxed),
        b.lloss.dropped_out.load(Ordering::Relaxed),
        exp.missing_feedback_cycles,
        exp.overruns
    );
    every_loss_counted("leader", &b.leader, rate, cycles);
    every_loss_counted("follower", &b.follower, rate, cycles);
    assert!(dropped.0 > 0 && dropped.1 > 0);
    assert!(exp.missing_feedback_cycles.0 > 0 && exp.missing_feedback_cycles.1 > 0);
    assert_eq!(exp.workspace_violations, 0);
}

/// No axis of `r` lost, and each missed its feedback about as often as `rate` says.
fn every_loss_counted<B: CanBus>(name: &str, r: &Cia402Rig<B>, rate: f64, cycles: u64) {
    for a in r.axis_list() {
        assert!(a.lost().is_none(), "{name} node {} lost", a.node().raw());
    }
    // Each axis misses a cycle when the SYNC to its drive or its TPDO is lost: about
    // 2 × rate of the cycles, never silently.
    let per_axis = &r.stats().missing_per_axis;
    let expected = 2.0 * rate * cycles as f64;
    for (i, &m) in per_axis.iter().enumerate() {
        assert!(
            m > 0 && (m as f64) < 2.5 * expected + 10.0,
            "{name} axis {i}: {m} missing, about {expected:.0} expected"
        );
    }
}

#[tokio::test(start_paused = true)]
async fn one_percent_loss_completes_and_every_loss_is_counted() {
    run_with_loss(0.01).await;
}

#[tokio::test(start_paused = true)]
async fn five_percent_loss_completes_and_every_loss_is_counted() {
    run_with_loss(0.05).await;
}

#[tokio::test(start_paused = true)]
async fn loss_during_bring_up_fails_it_naming_the_bus_and_node() {
    let r = Bench::try_new(Options {
        pacing: Pacing::RealTime,
        sim: SimKind::RealTime { drop_rate: 0.2 },
        ..Options::default()
    })
    .await;
    let Err((rig, e)) = r else {
        panic!("bring-up through 20 % loss should fail");
    };
    let text = e.to_string();
    eprintln!("{rig}: {text}");
    assert!(text.contains(&format!("rig bus `{rig}`")), "{text}");
    assert!(text.contains("node"), "{text}");
}
