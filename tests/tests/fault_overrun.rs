//! Fault matrix, "control-loop overrun": in real time, a cycle whose SYNC comes 1.5 periods
//! or more after the previous one (the loop took longer than a period: here a 5 ms stall)
//! is counted (`Experiment::overruns`, the rig's `skipped_cycles`) and handled by the
//! policy: `skip` goes on at the next period still ahead, `stop` ends the run with
//! `RunError::Overrun` and a safe stop (tether-sim's runner in real time). In lock-step
//! (the stepper) time waits for the loop: no overrun.

mod fault_bench;

use std::time::Duration;

use fault_bench::{none_enabled, Bench, Options, SimKind, Watch, PERIOD_S};
use tether_drivers::cia402::Pacing;
use tether_hal::cycle::{ControlCycle, CycleReport};
use tether_host::run::{run_phase, stop_safely, OverrunPolicy, RunError};
use tether_host::teleop::Teleop;

/// A rig whose cycle `at` first stalls for `lag` (a controller that overran).
struct Laggy<'a, G> {
    inner: &'a mut G,
    cycle: u64,
    at: u64,
    lag: Duration,
}

impl<G: ControlCycle> ControlCycle for Laggy<'_, G> {
    type Axis = G::Axis;
    type Error = G::Error;
    fn axes(&mut self) -> &mut [G::Axis] {
        self.inner.axes()
    }
    async fn cycle(&mut self) -> Result<CycleReport, G::Error> {
        if self.cycle == self.at {
            tokio::time::sleep(self.lag).await;
        }
        self.cycle += 1;
        self.inner.cycle().await
    }
}

const AT: u64 = 300;
const LAG: Duration = Duration::from_millis(5);

async fn bench(pacing: Pacing) -> Bench {
    let sim = match pacing {
        Pacing::RealTime => SimKind::RealTime { drop_rate: 0.0 },
        Pacing::LockStep { .. } => SimKind::Stepped,
    };
    Bench::enabled(Options {
        pacing,
        sim,
        ..Options::default()
    })
    .await
}

#[tokio::test(start_paused = true)]
async fn skip_counts_the_overrun_and_goes_on() {
    let mut b = bench(Pacing::RealTime).await;
    let skipped_before = b.leader.stats().skipped_cycles;
    let mut leader = Laggy {
        inner: &mut b.leader,
        cycle: 0,
        at: AT,
        lag: LAG,
    };
    let mut teleop = Teleop::record(b.model.clone(), PERIOD_S);
    let mut watch = Watch::new();
    let exp = run_phase(
        &mut leader,
        &mut b.follower,
        &mut teleop,
        &b.plan,
        &mut watch,
    )
    .await
    .expect("skip: the phase completes");
    eprintln!("overruns: {:?}", watch.overruns);
    let first = watch.overruns.first().expect("the stall was seen");
    assert_eq!((first.rig, first.cycle), ("leader", AT));
    // 5 ms late on a 2 ms grid: the next SYNC goes at the next grid point still ahead.
    assert!(first.missed >= 2, "{first:?}");
    assert!((first.late_s - (first.missed as f64) * PERIOD_S).abs() < 0.5 * PERIOD_S);
    // The follower, waiting on the same loop, came late once too; nothing else did.
    assert_eq!(exp.overruns, watch.overruns.len() as u64);
    assert!(exp.overruns <= 2, "{:?}", watch.overruns);
    let skipped = b.leader.stats().skipped_cycles - skipped_before;
    assert_eq!(
        skipped, first.missed,
        "the rig skipped what the loop counted"
    );
    assert!(b.leader.axis_list().iter().all(|a| a.lost().is_none()));
}

#[tokio::test(start_paused = true)]
async fn stop_ends_the_run_and_stops_both_rigs_safely() {
    let mut b = bench(Pacing::RealTime).await;
    let mut leader = Laggy {
        inner: &mut b.leader,
        cycle: 0,
        at: AT,
        lag: LAG,
    };
    let mut teleop = Teleop::record(b.model.clone(), PERIOD_S);
    let mut watch = Watch::new();
    watch.policy = OverrunPolicy::Stop;
    let e = run_phase(
        &mut leader,
        &mut b.follower,
        &mut teleop,
        &b.plan,
        &mut watch,
    )
    .await
    .unwrap_err();
    eprintln!("{e}");
    assert!(
        matches!(e, RunError::Overrun { rig: "leader", cycle: AT, missed, .. } if missed >= 2),
        "{e:?}"
    );
    assert!(e.to_string().contains("policy `stop`"), "{e}");
    let stop = stop_safely(&mut b.leader, &mut b.follower, PERIOD_S).await;
    assert!(stop.at_rest_after.is_some(), "{stop:?}");
    assert!(none_enabled(&mut b.leader) && none_enabled(&mut b.follower));
}

#[tokio::test(start_paused = true)]
async fn lock_step_waits_for_the_loop_and_never_overruns() {
    let mut b = bench(Pacing::LockStep { watchdog_ms: 2000 }).await;
    let mut leader = Laggy {
        inner: &mut b.leader,
        cycle: 0,
        at: AT,
        lag: LAG,
    };
    let mut teleop = Teleop::record(b.model.clone(), PERIOD_S);
    let mut watch = Watch::new();
    watch.policy = OverrunPolicy::Stop;
    let exp = run_phase(
        &mut leader,
        &mut b.follower,
        &mut teleop,
        &b.plan,
        &mut watch,
    )
    .await
    .expect("lock-step: no overrun to stop for");
    assert_eq!(exp.overruns, 0);
    assert!(watch.overruns.is_empty());
}
