//! [`Master`]: the host side of a CANopen bus with up to `NODES` devices — NMT commands,
//! SYNC producer, heartbeat consumer, EMCY consumer, one SDO client per node, and SDO
//! write plans (e.g. PDO mapping). PDO frames are left to the application: every frame no
//! service claims comes back as [`MasterEvent::Frame`].
//!
//! Same surface as the slave: `handle_frame` / `handle_timeout`, then drain
//! `poll_transmit`, `poll_event`, and arm one timer at `poll_timeout`.

mod plan;

pub use plan::{PlanFull, PlannedWrite, WritePlan, PLAN_CAPACITY};

use core::fmt;

use tether_hal::can::Frame;
use tether_hal::time::Duration;
use tether_hal::Instant;

use crate::cob::{self, Function, NodeId};
use crate::emcy::EmcyMessage;
use crate::frame::CanMsg;
use crate::heartbeat::{HeartbeatConsumer, HeartbeatError, HeartbeatEvent};
use crate::nmt::{self, NmtCommand, NmtState, Target};
use crate::queue::Queue;
use crate::sdo::{ObjectAddr, SdoClient, SdoClientError, SdoClientEvent, SdoFailure};
use crate::sync::{SyncError, SyncProducer};
use crate::timer::earliest;

/// What the master reports.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum MasterEvent {
    /// A single SDO transfer started with [`Master::sdo_read`]/[`Master::sdo_write`] ended.
    Sdo {
        /// The node.
        node: NodeId,
        /// Outcome.
        event: SdoClientEvent,
    },
    /// A write plan finished.
    PlanDone {
        /// The node.
        node: NodeId,
    },
    /// A write plan stopped at a failed write.
    PlanFailed {
        /// The node.
        node: NodeId,
        /// The write that failed.
        addr: ObjectAddr,
        /// Why.
        error: SdoFailure,
    },
    /// Heartbeat news.
    Heartbeat(HeartbeatEvent),
    /// An emergency from a node.
    Emcy {
        /// The node.
        node: NodeId,
        /// The message.
        msg: EmcyMessage,
    },
    /// A frame no service claimed (PDOs, and anything else), for the application.
    Frame(CanMsg),
}

/// Why a master command could not start.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum MasterError {
    /// The node was never added.
    UnknownNode(NodeId),
    /// All `NODES` slots are taken.
    TooManyNodes,
    /// The node already has a transfer or plan running.
    Busy(NodeId),
    /// SDO client refused the request.
    Sdo(SdoClientError),
    /// Heartbeat consumer refused the node.
    Heartbeat(HeartbeatError),
    /// SYNC producer refused its configuration.
    Sync(SyncError),
}

impl fmt::Display for MasterError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MasterError::UnknownNode(n) => write!(f, "node {n} is not configured on this master"),
            MasterError::TooManyNodes => write!(f, "all node slots of this master are taken"),
            MasterError::Busy(n) => write!(f, "node {n} has an SDO transfer running"),
            MasterError::Sdo(e) => write!(f, "{e}"),
            MasterError::Heartbeat(e) => write!(f, "{e}"),
            MasterError::Sync(e) => write!(f, "{e}"),
        }
    }
}

impl core::error::Error for MasterError {}

#[derive(Clone, Copy, Debug)]
struct Plan {
    plan: WritePlan,
    next: usize,
}

#[derive(Clone, Debug)]
struct Slot {
    node: NodeId,
    sdo: SdoClient,
    plan: Option<Plan>,
}

/// A CANopen master for up to `NODES` nodes.
#[derive(Clone, Debug)]
pub struct Master<const NODES: usize> {
    slots: [Option<Slot>; NODES],
    sync: Option<SyncProducer>,
    hb: HeartbeatConsumer<NODES>,
    out: Queue<CanMsg, 64>,
    events: Queue<MasterEvent, 64>,
}

impl<const NODES: usize> Default for Master<NODES> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const NODES: usize> Master<NODES> {
    /// A master with no nodes and no SYNC.
    pub fn new() -> Self {
        Master {
            slots: core::array::from_fn(|_| None),
            sync: None,
            hb: HeartbeatConsumer::new(),
            out: Queue::new(),
            events: Queue::new(),
        }
    }

    // ---- configuration and commands ----

    /// Manage `node`; watch its heartbeat with `heartbeat_timeout` if given.
    pub fn add_node(
        &mut self,
        node: NodeId,
        heartbeat_timeout: Option<Duration>,
    ) -> Result<(), MasterError> {
        if self.slot(node).is_some() {
            return Ok(());
        }
        let free = self
            .slots
            .iter()
            .position(|s| s.is_none())
            .ok_or(MasterError::TooManyNodes)?;
        if let Some(t) = heartbeat_timeout {
            self.hb
                .set(free, Some((node, t)))
                .map_err(MasterError::Heartbeat)?;
        }
        self.slots[free] = Some(Slot {
            node,
            sdo: SdoClient::new(node),
            plan: None,
        });
        Ok(())
    }

    /// Set the SDO timeout of every node.
    pub fn set_sdo_timeout(&mut self, timeout: Duration) {
        for s in self.slots.iter_mut().flatten() {
            s.sdo.set_timeout(timeout);
        }
    }

    fn slot(&mut self, node: NodeId) -> Option<&mut Slot> {
        self.slots.iter_mut().flatten().find(|s| s.node == node)
    }

    /// Queue an NMT command.
    pub fn nmt(&mut self, command: NmtCommand, target: Target) {
        self.out.push(nmt::encode_command(command, target));
    }

    /// Produce SYNC every `period` from `first` on, with counter `overflow` (0 = none).
    pub fn start_sync(
        &mut self,
        first: Instant,
        period: Duration,
        overflow: u8,
    ) -> Result<(), MasterError> {
        let mut p = SyncProducer::new(period, overflow).map_err(MasterError::Sync)?;
        p.start(first);
        self.sync = Some(p);
        Ok(())
    }

    /// Stop producing SYNC.
    pub fn stop_sync(&mut self) {
        self.sync = None;
    }

    /// Queue one SYNC now (lock-step drivers pace SYNC themselves).
    pub fn sync_now(&mut self) {
        let m = match self.sync.as_mut() {
            Some(p) => p.produce(),
            None => crate::sync::encode(None),
        };
        self.out.push(m);
    }

    /// Queue an application frame (an RPDO) for transmission, in order with the rest.
    pub fn send(&mut self, msg: CanMsg) {
        self.out.push(msg);
    }

    /// Start reading `addr` from `node`; the result comes as [`MasterEvent::Sdo`].
    pub fn sdo_read(
        &mut self,
        now: Instant,
        node: NodeId,
        addr: ObjectAddr,
    ) -> Result<(), MasterError> {
        let s = self.slot(node).ok_or(MasterError::UnknownNode(node))?;
        if s.plan.is_some() {
            return Err(MasterError::Busy(node));
        }
        s.sdo.read(now, addr).map_err(|e| match e {
            SdoClientError::Busy => MasterError::Busy(node),
            e => MasterError::Sdo(e),
        })?;
        self.collect_sdo();
        Ok(())
    }

    /// Start writing `data` to `addr` on `node`; the result comes as [`MasterEvent::Sdo`].
    pub fn sdo_write(
        &mut self,
        now: Instant,
        node: NodeId,
        addr: ObjectAddr,
        data: &[u8],
    ) -> Result<(), MasterError> {
        let s = self.slot(node).ok_or(MasterError::UnknownNode(node))?;
        if s.plan.is_some() {
            return Err(MasterError::Busy(node));
        }
        s.sdo.write(now, addr, data).map_err(|e| match e {
            SdoClientError::Busy => MasterError::Busy(node),
            e => MasterError::Sdo(e),
        })?;
        self.collect_sdo();
        Ok(())
    }

    /// Run `plan` on `node`, one write after the other; ends with
    /// [`MasterEvent::PlanDone`] or [`MasterEvent::PlanFailed`].
    pub fn run_plan(
        &mut self,
        now: Instant,
        node: NodeId,
        plan: WritePlan,
    ) -> Result<(), MasterError> {
        let s = self.slot(node).ok_or(MasterError::UnknownNode(node))?;
        if s.plan.is_some() || !s.sdo.is_idle() {
            return Err(MasterError::Busy(node));
        }
        s.plan = Some(Plan { plan, next: 0 });
        self.advance_plan(now, node);
        self.collect_sdo();
        Ok(())
    }

    fn advance_plan(&mut self, now: Instant, node: NodeId) {
        let Some(s) = self.slot(node) else { return };
        let Some(p) = s.plan.as_mut() else { return };
        match p.plan.get(p.next) {
            Some(w) => {
                p.next += 1;
                let (bytes, len) = w.bytes();
                // The client is idle here: the previous write finished.
                let _ = s.sdo.write(now, w.addr, &bytes[..len]);
            }
            None => {
                s.plan = None;
                self.events.push(MasterEvent::PlanDone { node });
            }
        }
    }

    /// Last NMT state heard from `node` (heartbeat), if watched and alive.
    pub fn node_state(&self, node: NodeId) -> Option<NmtState> {
        self.hb.state(node)
    }

    // ---- input ----

    /// Feed a received frame.
    pub fn handle_frame<F: Frame>(&mut self, now: Instant, frame: &F) {
        if let Some(m) = CanMsg::from_frame(frame) {
            self.handle_msg(now, &m);
        }
    }

    /// Feed a received frame already copied into a [`CanMsg`].
    pub fn handle_msg(&mut self, now: Instant, m: &CanMsg) {
        match cob::classify(m.id()) {
            Function::SdoTx(node) => {
                let claimed = self.slot(node).is_some_and(|s| s.sdo.handle(now, m));
                if claimed {
                    self.on_sdo_progress(now, node);
                    return;
                }
            }
            Function::Heartbeat(_) => {
                if let Some(e) = self.hb.handle(now, m) {
                    self.events.push(MasterEvent::Heartbeat(e));
                }
                return;
            }
            Function::Emcy(node) => {
                if let Ok(msg) = EmcyMessage::decode(m) {
                    self.events.push(MasterEvent::Emcy { node, msg });
                    return;
                }
            }
            _ => {}
        }
        self.events.push(MasterEvent::Frame(*m));
    }

    fn on_sdo_progress(&mut self, now: Instant, node: NodeId) {
        let Some(s) = self.slot(node) else { return };
        if let Some(e) = s.sdo.poll_event() {
            match (s.plan.is_some(), e) {
                (false, event) => {
                    self.events.push(MasterEvent::Sdo { node, event });
                }
                (true, SdoClientEvent::Failed { addr, error }) => {
                    s.plan = None;
                    self.events
                        .push(MasterEvent::PlanFailed { node, addr, error });
                }
                (true, _) => self.advance_plan(now, node),
            }
        }
        self.collect_sdo();
    }

    fn collect_sdo(&mut self) {
        for s in self.slots.iter_mut().flatten() {
            while let Some(m) = s.sdo.poll_transmit() {
                self.out.push(m);
            }
        }
    }

    /// Run every timer due at `now`.
    pub fn handle_timeout(&mut self, now: Instant) {
        if let Some(m) = self.sync.as_mut().and_then(|p| p.handle_timeout(now)) {
            self.out.push(m);
        }
        self.hb.handle_timeout(now);
        while let Some(e) = self.hb.poll_event() {
            self.events.push(MasterEvent::Heartbeat(e));
        }
        let mut nodes = [None; NODES];
        for (k, s) in self.slots.iter_mut().enumerate() {
            if let Some(s) = s {
                s.sdo.handle_timeout(now);
                nodes[k] = Some(s.node);
            }
        }
        for node in nodes.into_iter().flatten() {
            self.on_sdo_progress(now, node);
        }
    }

    // ---- output ----

    /// Next frame to send, as the caller's frame type.
    #[must_use]
    pub fn poll_transmit<F: Frame>(&mut self) -> Option<F> {
        while let Some(m) = self.out.pop() {
            if let Some(f) = m.to_frame() {
                return Some(f);
            }
        }
        None
    }

    /// Next frame to send, as a [`CanMsg`].
    #[must_use]
    pub fn poll_transmit_msg(&mut self) -> Option<CanMsg> {
        self.out.pop()
    }

    /// Next event.
    #[must_use]
    pub fn poll_event(&mut self) -> Option<MasterEvent> {
        self.events.pop()
    }

    /// Earliest deadline: SYNC, heartbeat timeouts, SDO timeouts.
    #[must_use]
    pub fn poll_timeout(&self) -> Option<Instant> {
        let mut t = earliest(
            self.sync.and_then(|p| p.poll_timeout()),
            self.hb.poll_timeout(),
        );
        for s in self.slots.iter().flatten() {
            t = earliest(t, s.sdo.poll_timeout());
        }
        t
    }

    /// Frames and events lost to full queues since start.
    pub fn dropped(&self) -> (u32, u32) {
        (self.out.dropped(), self.events.dropped())
    }
}
