//! Where transports read the time that stamps each received frame.
//!
//! A transport is given a [`Clock`], so the same code stamps frames with wall-clock time on
//! a real bus, with tokio's (pausable) time in async tests, and with simulated time in
//! lock-step runs ([`ManualClock`]). A clock must never go backwards.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use tether_hal::Instant;

/// A monotonic source of [`Instant`]s.
pub trait Clock: Send + Sync {
    /// The current time. Successive calls never decrease.
    fn now(&self) -> Instant;
}

/// A clock shared between a transport and whoever else must agree on its time.
pub type SharedClock = Arc<dyn Clock>;

/// A kernel receive time (wall clock, `SO_TIMESTAMPNS`) mapped onto `clock`: now on the
/// clock less the frame's age on the wall clock, never earlier than the last stamp in
/// `last_ns` (which it updates). What SocketCAN and UDP multicast receives are stamped with.
pub(crate) fn stamp_kernel_time(
    clock: &dyn Clock,
    last_ns: &AtomicU64,
    kernel: Option<std::time::SystemTime>,
) -> Instant {
    let now = clock.now().as_nanos();
    let age = kernel
        .and_then(|k| std::time::SystemTime::now().duration_since(k).ok())
        .unwrap_or(Duration::ZERO);
    let age = u64::try_from(age.as_nanos()).unwrap_or(u64::MAX);
    let t = now.saturating_sub(age);
    let prev = last_ns.fetch_max(t, Ordering::AcqRel);
    Instant::from_nanos(t.max(prev))
}

impl<F> Clock for F
where
    F: Fn() -> Instant + Send + Sync,
{
    fn now(&self) -> Instant {
        self()
    }
}

fn process_epoch() -> std::time::Instant {
    static EPOCH: OnceLock<std::time::Instant> = OnceLock::new();
    *EPOCH.get_or_init(std::time::Instant::now)
}

fn saturating_nanos(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

/// The operating system's monotonic clock, counted from one epoch per process (the first
/// use of any `MonotonicClock`), so every default clock in a process agrees.
#[derive(Clone, Copy, Debug, Default)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    fn now(&self) -> Instant {
        Instant::from_nanos(saturating_nanos(process_epoch().elapsed()))
    }
}

/// tokio's clock (`tokio::time::Instant`), counted from this clock's creation. Under a
/// paused runtime (`#[tokio::test(start_paused = true)]`) it moves only when tokio
/// auto-advances or the test calls `tokio::time::advance`.
#[derive(Clone, Copy, Debug)]
pub struct TokioClock {
    epoch: tokio::time::Instant,
}

impl TokioClock {
    /// A clock reading zero now.
    pub fn new() -> Self {
        TokioClock {
            epoch: tokio::time::Instant::now(),
        }
    }
}

impl Default for TokioClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for TokioClock {
    fn now(&self) -> Instant {
        Instant::from_nanos(saturating_nanos(self.epoch.elapsed()))
    }
}

/// A clock moved by hand: lock-step simulation sets it to each step's simulated time.
/// Clones share the same time.
#[derive(Clone, Debug, Default)]
pub struct ManualClock {
    nanos: Arc<AtomicU64>,
}

impl ManualClock {
    /// A clock reading `start`.
    pub fn new(start: Instant) -> Self {
        ManualClock {
            nanos: Arc::new(AtomicU64::new(start.as_nanos())),
        }
    }

    /// Moves the clock to `t`. A `t` earlier than the current reading is ignored, so the
    /// clock stays monotonic.
    pub fn set(&self, t: Instant) {
        self.nanos.fetch_max(t.as_nanos(), Ordering::AcqRel);
    }

    /// Moves the clock forward by `d`.
    pub fn advance(&self, d: Duration) {
        let d = saturating_nanos(d);
        // fetch_update with a closure that never returns None cannot fail.
        let _ = self
            .nanos
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                Some(n.saturating_add(d))
            });
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Instant {
        Instant::from_nanos(self.nanos.load(Ordering::Acquire))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manual_clock_is_shared_and_never_goes_back() {
        let c = ManualClock::new(Instant::from_micros(10));
        let d = c.clone();
        c.advance(Duration::from_micros(5));
        assert_eq!(d.now(), Instant::from_micros(15));
        d.set(Instant::from_micros(3));
        assert_eq!(c.now(), Instant::from_micros(15));
        d.set(Instant::from_micros(40));
        assert_eq!(c.now(), Instant::from_micros(40));
    }

    #[test]
    fn default_monotonic_clocks_share_an_epoch() {
        let a = MonotonicClock.now();
        let b = MonotonicClock.now();
        assert!(b >= a);
    }

    #[test]
    fn closures_are_clocks() {
        let c = || Instant::from_nanos(7);
        assert_eq!(Clock::now(&c), Instant::from_nanos(7));
    }

    #[tokio::test(start_paused = true)]
    async fn tokio_clock_follows_paused_time() {
        let c = TokioClock::new();
        assert_eq!(c.now(), Instant::ZERO);
        tokio::time::advance(Duration::from_millis(3)).await;
        assert_eq!(c.now(), Instant::from_micros(3_000));
    }
}
