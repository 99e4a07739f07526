//! Heartbeat (CiA 301 §7.2.8.3.2): a producer that sends the node's NMT state every
//! producer time (0x1017, ms; 0 disables), and a consumer that watches up to `N` nodes
//! (0x1016 entries `node << 16 | time_ms`) and reports a node lost when its heartbeat is
//! overdue. Monitoring of a node starts with the first heartbeat (or boot-up) received.

use core::fmt;

use tether_hal::time::Duration;
use tether_hal::Instant;

use crate::cob::{self, NodeId};
use crate::frame::CanMsg;
use crate::nmt::{self, NmtState};

/// Sends the heartbeat on its period.
#[derive(Clone, Copy, Debug, Default)]
pub struct HeartbeatProducer {
    period: Option<Duration>,
    next: Option<Instant>,
}

impl HeartbeatProducer {
    /// A disabled producer.
    pub const fn new() -> Self {
        HeartbeatProducer {
            period: None,
            next: None,
        }
    }

    /// Set the producer time (0x1017, ms; 0 disables). The next heartbeat is one period
    /// after `now`.
    pub fn set_period_ms(&mut self, now: Instant, ms: u16) {
        if ms == 0 {
            self.period = None;
            self.next = None;
        } else {
            let p = Duration::from_millis(ms.into());
            self.period = Some(p);
            self.next = Some(now + p);
        }
    }

    /// The producer time, `None` when disabled.
    pub const fn period(&self) -> Option<Duration> {
        self.period
    }

    /// When the next heartbeat is due.
    pub const fn poll_timeout(&self) -> Option<Instant> {
        self.next
    }

    /// The heartbeat frame due at `now`, if any, carrying `state`.
    pub fn handle_timeout(
        &mut self,
        now: Instant,
        node: NodeId,
        state: NmtState,
    ) -> Option<CanMsg> {
        let (due, p) = (self.next?, self.period?);
        if now < due {
            return None;
        }
        // Stay on the grid unless a whole period was missed, then restart from now.
        let next = due + p;
        self.next = Some(if next <= now { now + p } else { next });
        Some(nmt::encode_heartbeat(node, state))
    }
}

/// A 0x1016 entry that cannot be accepted.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum HeartbeatError {
    /// Slot index beyond the consumer's capacity.
    NoSuchSlot(usize),
    /// The node byte is above 127.
    BadNode(u8),
    /// Another slot already watches this node with a non-zero time (CiA 301 forbids it:
    /// SDO abort 0x06040043).
    DuplicateNode(NodeId),
}

impl fmt::Display for HeartbeatError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            HeartbeatError::NoSuchSlot(i) => write!(f, "heartbeat consumer has no slot {i}"),
            HeartbeatError::BadNode(n) => write!(f, "heartbeat consumer node {n} is above 127"),
            HeartbeatError::DuplicateNode(n) => {
                write!(f, "node {n} is already watched by another heartbeat slot")
            }
        }
    }
}

impl core::error::Error for HeartbeatError {}

/// What the consumer learned.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum HeartbeatEvent {
    /// A watched node sent its boot-up message (it was reset or powered up).
    BootUp {
        /// The node.
        node: NodeId,
    },
    /// A watched node's state is new: first heartbeat, a change, or back after a loss.
    StateChanged {
        /// The node.
        node: NodeId,
        /// Its state now.
        state: NmtState,
    },
    /// No heartbeat within the consumer time.
    HeartbeatLost {
        /// The node.
        node: NodeId,
    },
}

#[derive(Clone, Copy, Debug)]
struct Watch {
    node: NodeId,
    timeout: Duration,
    deadline: Option<Instant>,
    state: Option<NmtState>,
    lost_unreported: bool,
}

/// Watches up to `N` nodes' heartbeats.
#[derive(Clone, Copy, Debug)]
pub struct HeartbeatConsumer<const N: usize> {
    slots: [Option<Watch>; N],
}

impl<const N: usize> Default for HeartbeatConsumer<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> HeartbeatConsumer<N> {
    /// Watching nobody.
    pub const fn new() -> Self {
        HeartbeatConsumer { slots: [None; N] }
    }

    /// Configure slot `slot` from a raw 0x1016 value (`node << 16 | time_ms`; node 0 or
    /// time 0 disables the slot). Monitoring restarts at the next heartbeat.
    pub fn configure_raw(&mut self, slot: usize, raw: u32) -> Result<(), HeartbeatError> {
        let node_raw = ((raw >> 16) & 0xFF) as u8;
        let ms = (raw & 0xFFFF) as u16;
        if node_raw == 0 || ms == 0 {
            return self.set(slot, None);
        }
        let node = NodeId::new(node_raw).ok_or(HeartbeatError::BadNode(node_raw))?;
        self.set(slot, Some((node, Duration::from_millis(ms.into()))))
    }

    /// Check a raw 0x1016 value for slot `slot` without applying it.
    pub fn check_raw(&self, slot: usize, raw: u32) -> Result<(), HeartbeatError> {
        let mut copy = *self;
        copy.configure_raw(slot, raw)
    }

    /// Watch `node` with `timeout` in `slot`, or clear the slot with `None`.
    pub fn set(
        &mut self,
        slot: usize,
        watch: Option<(NodeId, Duration)>,
    ) -> Result<(), HeartbeatError> {
        if slot >= N {
            return Err(HeartbeatError::NoSuchSlot(slot));
        }
        if let Some((node, _)) = watch {
            let dup = self
                .slots
                .iter()
                .enumerate()
                .any(|(i, w)| i != slot && w.is_some_and(|w| w.node == node));
            if dup {
                return Err(HeartbeatError::DuplicateNode(node));
            }
        }
        self.slots[slot] = watch.map(|(node, timeout)| Watch {
            node,
            timeout,
            deadline: None,
            state: None,
            lost_unreported: false,
        });
        Ok(())
    }

    /// Watch `node` in the first free slot (host convenience).
    pub fn watch(&mut self, node: NodeId, timeout: Duration) -> Result<(), HeartbeatError> {
        let free = self
            .slots
            .iter()
            .position(|s| s.is_none())
            .ok_or(HeartbeatError::NoSuchSlot(N))?;
        self.set(free, Some((node, timeout)))
    }

    /// Last state heard from `node`; `None` if unwatched, not heard yet, or lost.
    pub fn state(&self, node: NodeId) -> Option<NmtState> {
        self.find(node).and_then(|w| w.state)
    }

    fn find(&self, node: NodeId) -> Option<&Watch> {
        self.slots.iter().flatten().find(|w| w.node == node)
    }

    /// Feed a received frame. `None` for frames that are not a watched node's heartbeat.
    pub fn handle(&mut self, now: Instant, msg: &CanMsg) -> Option<HeartbeatEvent> {
        let cob::Function::Heartbeat(node) = cob::classify(msg.id()) else {
            return None;
        };
        let state = nmt::decode_heartbeat(msg).ok()?;
        let w = self.slots.iter_mut().flatten().find(|w| w.node == node)?;
        w.deadline = Some(now + w.timeout);
        w.lost_unreported = false;
        let before = w.state.replace(state);
        if state == NmtState::BootUp {
            Some(HeartbeatEvent::BootUp { node })
        } else if before != Some(state) {
            Some(HeartbeatEvent::StateChanged { node, state })
        } else {
            None
        }
    }

    /// Mark every overdue node lost; drain the losses with [`Self::poll_event`].
    pub fn handle_timeout(&mut self, now: Instant) {
        for w in self.slots.iter_mut().flatten() {
            if w.deadline.is_some_and(|d| d <= now) {
                w.deadline = None;
                w.state = None;
                w.lost_unreported = true;
            }
        }
    }

    /// The next unreported loss.
    pub fn poll_event(&mut self) -> Option<HeartbeatEvent> {
        let w = self
            .slots
            .iter_mut()
            .flatten()
            .find(|w| w.lost_unreported)?;
        w.lost_unreported = false;
        Some(HeartbeatEvent::HeartbeatLost { node: w.node })
    }

    /// Earliest heartbeat deadline.
    pub fn poll_timeout(&self) -> Option<Instant> {
        self.slots.iter().flatten().filter_map(|w| w.deadline).min()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn n(raw: u8) -> NodeId {
        NodeId::new(raw).unwrap()
    }
    fn ms(v: u64) -> Instant {
        Instant::from_micros(v * 1000)
    }

    #[test]
    fn producer_sends_state_each_period() {
        let mut p = HeartbeatProducer::new();
        assert!(p
            .handle_timeout(ms(5), n(1), NmtState::Operational)
            .is_none());
        p.set_period_ms(ms(0), 100);
        assert!(p
            .handle_timeout(ms(99), n(1), NmtState::Operational)
            .is_none());
        let hb = p
            .handle_timeout(ms(100), n(1), NmtState::Operational)
            .unwrap();
        assert_eq!((hb.id(), hb.data()), (0x701, &[0x05][..]));
        assert_eq!(p.poll_timeout(), Some(ms(200)));
        p.set_period_ms(ms(150), 0);
        assert_eq!(p.poll_timeout(), None);
    }

    #[test]
    fn consumer_reports_loss_once_and_recovery() {
        let mut c: HeartbeatConsumer<2> = HeartbeatConsumer::new();
        c.configure_raw(0, (3 << 16) | 50).unwrap();
        assert_eq!(c.poll_timeout(), None, "armed by the first heartbeat only");
        let hb = nmt::encode_heartbeat(n(3), NmtState::PreOperational);
        assert_eq!(
            c.handle(ms(0), &hb),
            Some(HeartbeatEvent::StateChanged {
                node: n(3),
                state: NmtState::PreOperational
            })
        );
        assert_eq!(c.handle(ms(40), &hb), None, "same state: no event");
        assert_eq!(c.poll_timeout(), Some(ms(90)));
        // Other frames never disturb the deadline.
        assert_eq!(
            c.handle(ms(60), &nmt::encode_heartbeat(n(4), NmtState::Operational)),
            None
        );
        c.handle_timeout(ms(89));
        assert_eq!(c.poll_event(), None);
        c.handle_timeout(ms(90));
        assert_eq!(
            c.poll_event(),
            Some(HeartbeatEvent::HeartbeatLost { node: n(3) })
        );
        assert_eq!(c.poll_event(), None);
        c.handle_timeout(ms(500));
        assert_eq!(c.poll_event(), None, "lost is reported once");
        assert_eq!(c.state(n(3)), None);
        assert!(matches!(
            c.handle(ms(600), &hb),
            Some(HeartbeatEvent::StateChanged { .. })
        ));
        let boot = nmt::encode_heartbeat(n(3), NmtState::BootUp);
        assert_eq!(
            c.handle(ms(610), &boot),
            Some(HeartbeatEvent::BootUp { node: n(3) })
        );
    }

    #[test]
    fn configuration_rules() {
        let mut c: HeartbeatConsumer<2> = HeartbeatConsumer::new();
        c.configure_raw(0, (3 << 16) | 50).unwrap();
        assert_eq!(
            c.configure_raw(1, (3 << 16) | 60),
            Err(HeartbeatError::DuplicateNode(n(3)))
        );
        assert_eq!(c.configure_raw(2, 0), Err(HeartbeatError::NoSuchSlot(2)));
        assert_eq!(
            c.configure_raw(1, (200 << 16) | 60),
            Err(HeartbeatError::BadNode(200))
        );
        c.configure_raw(1, 3 << 16).unwrap(); // time 0: disabled, no duplicate
        c.configure_raw(0, (4 << 16) | 10).unwrap(); // same slot may change node
        assert!(c.check_raw(1, (4 << 16) | 10).is_err());
        c.watch(n(9), Duration::from_millis(5)).unwrap();
        assert!(c.watch(n(10), Duration::from_millis(5)).is_err(), "full");
    }
}
