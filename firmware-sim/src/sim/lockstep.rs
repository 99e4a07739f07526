//! [`LockStep`]: the simulator's side of lock-step pacing, sans-I/O. Fed the frames the
//! host sent, in bus order; gives back the frames the drives send, each with the bus time
//! it goes out at. Both the tokio runner ([`super::runner`], a simulator on a bus of its
//! own) and the in-process stepper ([`super::stepped`]) are this state machine with I/O
//! around it, so the two answer a frame sequence with the same frames, bit for bit.
//!
//! Time moves **only on SYNC**. A SYNC at simulated time `t` is handed to the rig (drives
//! apply their RPDOs and queue their TPDOs), that answer goes out at `t`, then the rig runs
//! to `t + period` (`period`: the communication cycle period 0x1006 of the first live
//! drive, written at bring-up, else the fallback period). What the physics queued on the
//! way (heartbeats, EMCYs, event TPDOs) goes out either at once ([`Events::AtOnce`]) or
//! just before the next SYNC's answer, or before the rig's reply to any other frame, or at
//! [`LockStep::finish`] ([`Events::AtNextSync`]). Other frames are handled at the current
//! simulated time.
//!
//! With `AtNextSync` what is on the bus, and in which order, depends on the frames received
//! alone, never on when the physics ran relative to the host: the choice for a simulator
//! and a host that share a process. Those frames reach the host one SYNC later, still
//! before the next answer and with the same time stamps; a lock-step host reads them there
//! anyway, because it stops reading once a cycle's answers are in.
//!
//! Frame loss on the wire ([`Drops`]) is injected here, in both directions, each from a
//! seeded generator of its own.

use tether_drivers::CanAnyFrame;
use tether_hal::can::{Frame, Id};
use tether_hal::time::Duration;
use tether_hal::Instant;
use tether_models::plant::Plant;
use tether_models::rng::SplitMix64;

use super::rig::SimRig;
use super::runner::{RunnerStats, SimError};

/// When the frames the physics queued between two SYNCs go out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Events {
    /// As soon as the physics ran (after the SYNC's answer).
    AtOnce,
    /// Just before the next frame the rig answers (normally the next SYNC's answer).
    AtNextSync,
}

/// Which frames are lost: each a draw of a seeded [`SplitMix64`] against the rate.
#[derive(Clone, Copy, Debug)]
pub struct Drops {
    rng: SplitMix64,
    rate: f64,
}

impl Drops {
    /// Drop at `rate` (0–1; NaN is 0), from `seed`.
    pub fn new(rate: f64, seed: u64) -> Self {
        let rate = if rate.is_nan() {
            0.0
        } else {
            rate.clamp(0.0, 1.0)
        };
        Drops {
            rng: SplitMix64::new(seed),
            rate,
        }
    }

    /// Whether the next frame is lost (a rate of 0 draws nothing).
    pub fn drop_next(&mut self) -> bool {
        self.rate > 0.0 && self.rng.unit() < self.rate
    }
}

/// Seed of the outgoing direction's generator, from the configured one.
pub(crate) const DROP_OUT_SEED_XOR: u64 = 0xD1B5_4A32_D192_ED03;

/// A frame a drive sends, and the bus time it goes out at.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Outgoing {
    /// When it is on the bus.
    pub at: Instant,
    /// The frame.
    pub frame: CanAnyFrame,
}

/// How a [`LockStep`] runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LockStepOptions {
    /// When the physics' frames go out.
    pub events: Events,
    /// SYNC period when 0x1006 is 0.
    pub fallback_period: Option<Duration>,
    /// Probability that a frame is lost, each direction, 0–1.
    pub drop_rate: f64,
    /// Seed of the drop generators.
    pub drop_seed: u64,
}

/// The simulator's side of lock-step pacing (see the module documentation).
#[derive(Debug)]
pub struct LockStep {
    opts: LockStepOptions,
    /// For messages.
    bus: String,
    drop_in: Drops,
    drop_out: Drops,
    stats: RunnerStats,
    /// [`Events::AtNextSync`]: what the last physics run queued, not sent yet.
    held: Vec<CanAnyFrame>,
    /// The bus time what is sent next is stamped with (monotonic).
    bus_time: Instant,
}

/// Whether `f` is a SYNC on the rig's SYNC COB-ID (a counter byte allowed).
pub(crate) fn is_sync<P: Plant>(rig: &SimRig<P>, f: &CanAnyFrame) -> bool {
    matches!(f.id(), Id::Standard(s) if s.as_raw() == rig.sync_cob_id())
        && !f.is_remote_frame()
        && f.dlc() <= 1
}

impl LockStep {
    /// A lock-step state machine for the simulator on `bus` (the name is for messages).
    pub fn new(bus: &str, opts: LockStepOptions) -> Self {
        LockStep {
            drop_in: Drops::new(opts.drop_rate, opts.drop_seed),
            drop_out: Drops::new(opts.drop_rate, opts.drop_seed ^ DROP_OUT_SEED_XOR),
            opts,
            bus: bus.to_owned(),
            stats: RunnerStats::default(),
            held: Vec::new(),
            bus_time: Instant::ZERO,
        }
    }

    /// The traffic so far.
    pub fn stats(&self) -> RunnerStats {
        self.stats
    }

    /// The bus time now: what anybody sends next goes out at this time.
    pub fn bus_time(&self) -> Instant {
        self.bus_time
    }

    /// Count a transient bus error the I/O edge survived.
    pub fn count_bus_error(&mut self) {
        self.stats.bus_errors += 1;
    }

    /// A frame of [`Outgoing`] the I/O edge could not send (a transient error: a full
    /// transmit queue): not sent after all, and counted as a bus error.
    pub fn count_unsent(&mut self) {
        self.stats.frames_out = self.stats.frames_out.saturating_sub(1);
        self.stats.bus_errors += 1;
    }

    /// Boot the rig's drives: their boot-up messages into `out`.
    pub fn boot<P: Plant>(&mut self, rig: &mut SimRig<P>, out: &mut Vec<Outgoing>) {
        rig.boot();
        self.flush(rig, out);
    }

    /// One frame the host sent (it may be lost on the way in); what the drives send in
    /// answer goes to `out`.
    pub fn receive<P: Plant>(
        &mut self,
        rig: &mut SimRig<P>,
        f: &CanAnyFrame,
        out: &mut Vec<Outgoing>,
    ) -> Result<(), SimError> {
        if let Some(until) = self.receive_before_physics(rig, f, out)? {
            rig.advance_to(until);
            self.physics_done(rig);
        }
        Ok(())
    }

    /// [`Self::receive`] up to the physics a SYNC asks for with [`Events::AtNextSync`]:
    /// then the time the rig must run to, and the caller runs it (`rig.advance_to`, on any
    /// thread) and calls [`Self::physics_done`] before the rig gets the next frame. Nothing
    /// of the physics is on the bus before then, so where it ran changes no frame.
    pub fn receive_before_physics<P: Plant>(
        &mut self,
        rig: &mut SimRig<P>,
        f: &CanAnyFrame,
        out: &mut Vec<Outgoing>,
    ) -> Result<Option<Instant>, SimError> {
        if self.drop_in.drop_next() {
            self.stats.dropped_in += 1;
            return Ok(None);
        }
        self.stats.frames_in += 1;
        let sync = is_sync(rig, f);
        let deferred = self.opts.events == Events::AtNextSync;
        if deferred && sync {
            self.send_held(rig, out);
        }
        rig.handle_frame(f);
        if !sync {
            if let Some(first) = deferred
                .then(|| rig.poll_transmit::<CanAnyFrame>())
                .flatten()
            {
                // The reply follows what the rig queued before it.
                self.send_held(rig, out);
                self.set_bus_time(rig.time());
                self.send(first, out);
            }
            self.flush(rig, out);
            return Ok(None);
        }
        let until = self.next_sync_time(rig)?;
        // The answer goes out at the SYNC's time; from then on the bus is where the rig's
        // run to `until` ends (whole physics steps: `until` rounded down to a step).
        self.flush(rig, out);
        self.set_bus_time(rig.time_reached_by(until));
        if deferred {
            return Ok(Some(until));
        }
        rig.advance_to(until);
        self.flush(rig, out);
        Ok(None)
    }

    /// The physics [`Self::receive_before_physics`] asked for has run: hold what it queued.
    pub fn physics_done<P: Plant>(&mut self, rig: &mut SimRig<P>) {
        self.held
            .extend(std::iter::from_fn(|| rig.poll_transmit::<CanAnyFrame>()));
    }

    /// The run ends: what the last physics run queued is still news to whoever listens.
    pub fn finish<P: Plant>(&mut self, rig: &SimRig<P>, out: &mut Vec<Outgoing>) {
        self.send_held(rig, out);
    }

    /// A SYNC was handed to the rig: count it; when it runs to (the next SYNC's time).
    fn next_sync_time<P: Plant>(&mut self, rig: &SimRig<P>) -> Result<Instant, SimError> {
        self.stats.syncs += 1;
        // A SYNC does not change 0x1006: reading it after handing the SYNC over is the same.
        let period = rig
            .communication_cycle_period()
            .or(self.opts.fallback_period)
            .ok_or_else(|| SimError::NoPeriod {
                bus: self.bus.clone(),
            })?;
        Ok(rig.time() + period)
    }

    fn set_bus_time(&mut self, t: Instant) {
        self.bus_time = self.bus_time.max(t);
    }

    /// Send everything the rig queued, at its time.
    fn flush<P: Plant>(&mut self, rig: &mut SimRig<P>, out: &mut Vec<Outgoing>) {
        self.set_bus_time(rig.time());
        while let Some(f) = rig.poll_transmit::<CanAnyFrame>() {
            self.send(f, out);
        }
    }

    /// [`Events::AtNextSync`]: send what the last physics run queued, at the rig's time
    /// (the SYNC it ran to).
    fn send_held<P: Plant>(&mut self, rig: &SimRig<P>, out: &mut Vec<Outgoing>) {
        if self.held.is_empty() {
            return;
        }
        self.set_bus_time(rig.time());
        let mut held = std::mem::take(&mut self.held);
        for f in held.drain(..) {
            self.send(f, out);
        }
        self.held = held;
    }

    fn send(&mut self, frame: CanAnyFrame, out: &mut Vec<Outgoing>) {
        if self.drop_out.drop_next() {
            self.stats.dropped_out += 1;
            return;
        }
        self.stats.frames_out += 1;
        out.push(Outgoing {
            at: self.bus_time,
            frame,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drops_follow_the_rate_and_the_seed() {
        let count = |seed| {
            let mut d = Drops::new(0.2, seed);
            (0..10_000).filter(|_| d.drop_next()).count()
        };
        let n = count(1);
        assert!((1_800..2_200).contains(&n), "{n}");
        assert_eq!(count(1), n);
        assert_ne!(count(2), n);
        let mut none = Drops::new(0.0, 1);
        assert!(!(0..1000).any(|_| none.drop_next()));
    }
}
