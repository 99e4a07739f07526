//! A simulated rig served by tether-sim's runner on a thread of its own, over an
//! in-process bus endpoint: in real time (`tether scan`/`sdo`/`drive` against the
//! simulator, in the CLI's tests), or in lock-step across threads, as against a simulator
//! process. In-process lock-step runs that need no thread (`tether demo`, the host tests)
//! step the rig themselves: [`super::stepped`].
//!
//! ```no_run
//! use tether_drivers::VirtualBus;
//! use tether_firmware_sim::sim::config::{BuiltRig, RigKind, SimRigConfig};
//! use tether_firmware_sim::sim::inprocess;
//! use tether_firmware_sim::sim::runner::{Mode, RunOptions};
//!
//! let bus = VirtualBus::new("leader");
//! let sim_end = bus.endpoint("tether-sim");
//! let host_end = bus.endpoint("host"); // the controller's side
//! let BuiltRig::Leader(rig) = SimRigConfig::builtin(RigKind::Leader)?.build()? else {
//!     unreachable!()
//! };
//! let sim = inprocess::spawn(rig, sim_end, RunOptions::new(Mode::LockStep))?;
//! // ... bring the drives up over `host_end`, write 0x1006, send SYNCs ...
//! let report = sim.stop()?; // stops the thread, returns what the rig did
//! println!("{} physics steps", report.rig.steps);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! - [`spawn`] takes the rig (not yet booted: the runner boots it) and the endpoint (any
//!   [`CanBus`](tether_drivers::CanBus): a wrapper that delays or loses frames too), both
//!   by value. The endpoint exists before the thread starts, so frames the host sends
//!   right after `spawn` are queued, not lost.
//! - The thread runs a current-thread tokio runtime with [`runner::run`] on it, in the
//!   mode of the given [`RunOptions`] (real time, or lock-step: deterministic, as fast as
//!   the machine allows).
//! - [`SimHandle::stop`] asks the runner to stop, joins the thread and returns the
//!   [`SimReport`]; [`SimHandle::stop_with_rig`] also hands the rig back (its plant, its
//!   drives). A run that ended by itself (bus failure, no SYNC period) reports its
//!   [`SimError`] there. Dropping the handle stops and joins too.
//!
//! `P: Plant + Send + 'static` holds for both plants (`LeaderPlant`, `FollowerPlant`).

use std::thread::JoinHandle;

use tether_drivers::CanBus;
use tether_models::plant::Plant;
use tokio::sync::oneshot;

use super::rig::SimRig;
use super::runner::{self, RunOptions, SimError, SimReport};

type Outcome<P> = (SimRig<P>, SimReport, Result<(), SimError>);

/// A rig running on its own thread.
pub struct SimHandle<P: Plant + Send + 'static> {
    stop: Option<oneshot::Sender<()>>,
    thread: Option<JoinHandle<Outcome<P>>>,
}

impl<P: Plant + Send + 'static> std::fmt::Debug for SimHandle<P> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimHandle")
            .field("finished", &self.is_finished())
            .finish()
    }
}

/// Start `rig` on `endpoint` on a new thread (named `tether-sim-<bus name>`).
pub fn spawn<P: Plant + Send + 'static, B: CanBus + 'static>(
    mut rig: SimRig<P>,
    endpoint: B,
    mut options: RunOptions,
) -> Result<SimHandle<P>, SimError> {
    let (tx, rx) = oneshot::channel::<()>();
    let name = format!("tether-sim-{}", endpoint.name());
    let thread = std::thread::Builder::new()
        .name(name)
        .spawn(move || {
            let rt = match tokio::runtime::Builder::new_current_thread()
                .enable_time()
                .build()
            {
                Ok(rt) => rt,
                Err(e) => {
                    let report = report_of(&rig, Default::default());
                    return (rig, report, Err(SimError::Thread(e.to_string())));
                }
            };
            let stop = async {
                // A dropped sender (handle gone) stops the run as well.
                let _ = rx.await;
            };
            let (stats, r) = rt.block_on(runner::run_with_stats(
                &mut rig,
                &endpoint,
                &mut options,
                stop,
            ));
            let report = report_of(&rig, stats);
            (rig, report, r)
        })
        .map_err(|e| SimError::Thread(e.to_string()))?;
    Ok(SimHandle {
        stop: Some(tx),
        thread: Some(thread),
    })
}

fn report_of<P: Plant>(rig: &SimRig<P>, runner: runner::RunnerStats) -> SimReport {
    SimReport {
        rig: rig.stats(),
        runner,
        sim_time: rig.time(),
    }
}

impl<P: Plant + Send + 'static> SimHandle<P> {
    /// Whether the run has ended (by itself: it was not asked to stop).
    pub fn is_finished(&self) -> bool {
        self.thread.as_ref().is_none_or(|t| t.is_finished())
    }

    /// Stop the run, join the thread, report.
    pub fn stop(self) -> Result<SimReport, SimError> {
        self.stop_with_rig().map(|(_, r)| r)
    }

    /// Stop the run, join the thread, and hand back the rig with the report.
    pub fn stop_with_rig(mut self) -> Result<(SimRig<P>, SimReport), SimError> {
        let (rig, report, r) = self.join()?;
        r.map(|()| (rig, report))
    }

    fn join(&mut self) -> Result<Outcome<P>, SimError> {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(()); // the run may have ended already
        }
        let thread = self
            .thread
            .take()
            .ok_or_else(|| SimError::Thread("already joined".into()))?;
        thread
            .join()
            .map_err(|_| SimError::Thread("the simulator thread panicked".into()))
    }
}

impl<P: Plant + Send + 'static> Drop for SimHandle<P> {
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self.join();
        }
    }
}
