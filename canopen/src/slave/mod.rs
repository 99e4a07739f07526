//! [`SlaveNode`]: a CANopen device — NMT slave, SDO server, PDOs, SYNC consumer,
//! heartbeat producer and consumer, EMCY producer — over one object dictionary, behind
//! one sans-I/O surface.
//!
//! ```text
//! node.boot(now);                           // boot-up frame, Pre-operational
//! loop {
//!     node.handle_frame(now, &rx_frame);    // or node.handle_timeout(now)
//!     while let Some(f) = node.poll_transmit::<MyFrame>() { bus.send(f) }
//!     while let Some(e) = node.poll_event() { firmware.on(e, node.od_mut()) }
//!     timer.set(node.poll_timeout());
//! }
//! ```
//!
//! The node reads its communication configuration from the object dictionary (0x1005,
//! 0x1014–0x1017, 0x1400–0x1BFF) at boot, after NMT resets and after SDO writes to those
//! objects; call [`SlaveNode::reload`] after changing them from the application.
//!
//! Remote frames are not answered (RTR is optional in CiA 301 and CAN FD has none), so bit
//! 30 of every TPDO COB-ID ("no RTR allowed") stays set: give it in the table's defaults,
//! and an SDO write that clears it is stored with it set.
//!
//! On SYNC (Operational): latched synchronous RPDOs are stored into the OD first
//! ([`Event::RpdoApplied`]), then due TPDOs are sampled from the OD and queued, then
//! [`Event::Sync`] is reported. The firmware therefore keeps actual values in the OD up to
//! date between SYNCs, and runs its control step on `Sync` with the targets just applied.

mod backend;
mod objects;
mod pdo_io;

pub use objects::{comm_objects, Identity, COMM_OBJECTS};

use tether_hal::can::Frame;
use tether_hal::Instant;

use crate::cob::{NodeId, PdoNum};
use crate::emcy::{EmcyCode, EmcyMessage, EmcyProducer, ErrorRegister};
use crate::frame::CanMsg;
use crate::heartbeat::{HeartbeatConsumer, HeartbeatEvent, HeartbeatProducer};
use crate::nmt::{NmtAction, NmtSlave, NmtState};
use crate::od::ObjectDictionary;
use crate::pdo::{self, Direction, PdoConfig, PdoObject};
use crate::queue::Queue;
use crate::sdo::{ObjectAddr, SdoServer};
use crate::sync::SyncConsumer;
use crate::timer::{earliest, TimerTable};

/// Heartbeat consumer slots (0x1016 sub 1–4).
pub const HB_CONSUMER_SLOTS: usize = 4;

/// What the application learns from the node.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Event {
    /// The NMT state changed by command.
    NmtStateChanged {
        /// Before.
        from: NmtState,
        /// After.
        to: NmtState,
    },
    /// NMT reset node was executed: the whole OD is at defaults and the node booted again
    /// (Pre-operational). Reset the application state too.
    ResetNode,
    /// NMT reset communication was executed: 0x1000–0x1FFF are at defaults and the node
    /// booted again (Pre-operational).
    ResetCommunication,
    /// A SYNC arrived (after RPDOs were applied and TPDOs sampled).
    Sync {
        /// Its counter byte.
        counter: Option<u8>,
    },
    /// RPDO `pdo`'s data was stored into the OD.
    RpdoApplied {
        /// Which RPDO.
        pdo: PdoNum,
    },
    /// A received RPDO was shorter than its mapping and was dropped (EMCY 0x8210 sent).
    RpdoLengthError {
        /// Which RPDO.
        pdo: PdoNum,
    },
    /// An SDO download stored this object.
    ObjectWritten {
        /// The object.
        addr: ObjectAddr,
    },
    /// The heartbeat consumer saw something (a loss also sends EMCY 0x8130).
    Heartbeat(HeartbeatEvent),
}

/// Timers of the node's own table (the SDO server, heartbeat and EMCY services keep
/// their deadlines; [`SlaveNode::poll_timeout`] takes the earliest of all).
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Timer {
    /// TPDO may be sent again after its inhibit time.
    TpdoInhibit(PdoNum),
    /// TPDO event timer (0x1800+ sub 5) expired.
    TpdoEvent(PdoNum),
}

impl Timer {
    const COUNT: usize = 8;
    const fn index(self) -> usize {
        match self {
            Timer::TpdoInhibit(n) => n.index(),
            Timer::TpdoEvent(n) => 4 + n.index(),
        }
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct TxRuntime {
    sync_count: u8,
    pending: bool,
    inhibit_until: Option<Instant>,
}

/// A CANopen slave node over an object dictionary of `N` entries and `B` arena bytes.
#[derive(Clone, Debug)]
pub struct SlaveNode<const N: usize, const B: usize> {
    od: ObjectDictionary<N, B>,
    nmt: NmtSlave,
    sdo: SdoServer,
    sync: SyncConsumer,
    hb_producer: HeartbeatProducer,
    hb_consumer: HeartbeatConsumer<HB_CONSUMER_SLOTS>,
    emcy: EmcyProducer,
    emcy_cob: Option<u16>,
    error_register: ErrorRegister,
    rx_cfg: [Option<PdoConfig>; 4],
    tx_cfg: [Option<PdoConfig>; 4],
    // Where each PDO's mapped objects sit in the OD, found whenever its configuration is
    // read: every SYNC packs and unpacks them.
    rx_at: [pdo::Located; 4],
    tx_at: [pdo::Located; 4],
    rx_latch: [Option<CanMsg>; 4],
    tx: [TxRuntime; 4],
    timers: TimerTable<{ Timer::COUNT }>,
    out: Queue<CanMsg, 32>,
    events: Queue<Event, 16>,
}

impl<const N: usize, const B: usize> SlaveNode<N, B> {
    /// A node in Initialisation over `od` (its node id is the OD's). Call [`Self::boot`].
    pub fn new(od: ObjectDictionary<N, B>) -> Self {
        let node = od.node_id();
        SlaveNode {
            od,
            nmt: NmtSlave::new(node),
            sdo: SdoServer::new(node),
            sync: SyncConsumer::default(),
            hb_producer: HeartbeatProducer::new(),
            hb_consumer: HeartbeatConsumer::new(),
            emcy: EmcyProducer::new(),
            emcy_cob: None,
            error_register: ErrorRegister(0),
            rx_cfg: [None; 4],
            tx_cfg: [None; 4],
            rx_at: [pdo::Located::NONE; 4],
            tx_at: [pdo::Located::NONE; 4],
            rx_latch: [None; 4],
            tx: [TxRuntime::default(); 4],
            timers: TimerTable::new(),
            out: Queue::new(),
            events: Queue::new(),
        }
    }

    // ---- getters ----

    /// This node's id.
    pub fn node_id(&self) -> NodeId {
        self.nmt.node()
    }

    /// NMT state ([`NmtState::BootUp`] until [`Self::boot`]).
    pub fn nmt_state(&self) -> NmtState {
        self.nmt.state()
    }

    /// The object dictionary.
    pub fn od(&self) -> &ObjectDictionary<N, B> {
        &self.od
    }

    /// The object dictionary, for the application's own reads and writes.
    pub fn od_mut(&mut self) -> &mut ObjectDictionary<N, B> {
        &mut self.od
    }

    /// The error register (0x1001).
    pub fn error_register(&self) -> ErrorRegister {
        self.error_register
    }

    /// The cached configuration of a PDO (`None` if the OD lacks it).
    pub fn pdo_config(&self, dir: Direction, n: PdoNum) -> Option<PdoConfig> {
        match dir {
            Direction::Rx => self.rx_cfg[n.index()],
            Direction::Tx => self.tx_cfg[n.index()],
        }
    }

    /// Frames and events lost to full queues since start (a sizing problem, not a fault).
    pub fn dropped(&self) -> (u32, u32) {
        (self.out.dropped(), self.events.dropped())
    }

    // ---- commands ----

    /// Set how long the SDO server waits inside a segmented transfer before aborting it.
    pub fn set_sdo_timeout(&mut self, timeout: tether_hal::time::Duration) {
        self.sdo.set_timeout(timeout);
    }

    /// Finish initialisation: read the configuration, send boot-up, enter Pre-operational.
    pub fn boot(&mut self, now: Instant) {
        self.reload(now);
        let m = self.nmt.boot();
        self.out.push(m);
    }

    /// Re-read the communication configuration from the OD.
    pub fn reload(&mut self, now: Instant) {
        self.reload_heartbeat(now);
        self.reload_sync_emcy();
        for n in PdoNum::ALL {
            self.reload_pdo(Direction::Rx, n);
            self.reload_pdo(Direction::Tx, n);
        }
    }

    fn reload_heartbeat(&mut self, now: Instant) {
        let period = self.od.read_u16(0x1017, 0).unwrap_or(0);
        self.hb_producer.set_period_ms(now, period);
        for slot in 0..HB_CONSUMER_SLOTS {
            self.reload_consumer_slot(slot);
        }
    }

    fn reload_consumer_slot(&mut self, slot: usize) {
        let raw = self.od.read_u32(0x1016, slot as u8 + 1).unwrap_or(0);
        if self.hb_consumer.configure_raw(slot, raw).is_err() {
            // A bad entry written by the application disables that slot.
            let _ = self.hb_consumer.set(slot, None);
        }
    }

    fn reload_sync_emcy(&mut self) {
        if let Ok(raw) = self.od.read_u32(0x1005, 0) {
            self.sync = SyncConsumer::new((raw & 0x7FF) as u16);
        }
        self.emcy_cob = match self.od.read_u32(0x1014, 0) {
            Ok(raw) if raw & pdo::COB_INVALID != 0 => None,
            Ok(raw) => Some((raw & 0x7FF) as u16),
            Err(_) => Some(crate::cob::emcy(self.node_id())),
        };
        self.emcy
            .set_inhibit_100us(self.od.read_u16(0x1015, 0).unwrap_or(0));
    }

    fn reload_pdo(&mut self, dir: Direction, n: PdoNum) {
        let cfg = pdo::read_config(&self.od, dir, n).ok();
        let i = n.index();
        let at = cfg.map_or(pdo::Located::NONE, |c| pdo::Located::find(&self.od, &c));
        match dir {
            Direction::Rx => {
                self.rx_cfg[i] = cfg;
                self.rx_at[i] = at;
                self.rx_latch[i] = None;
            }
            Direction::Tx => {
                self.tx_cfg[i] = cfg;
                self.tx_at[i] = at;
                self.tx[i] = TxRuntime::default();
                self.timers.stop(Timer::TpdoInhibit(n).index());
                self.timers.stop(Timer::TpdoEvent(n).index());
            }
        }
    }

    /// Report an error: sets its class bits in the error register (0x1001) and queues an
    /// EMCY with the manufacturer bytes (sent in Pre-operational and Operational).
    pub fn signal_error(&mut self, now: Instant, code: EmcyCode, manufacturer: [u8; 5]) {
        self.signal_error_raw(now, code as u16, manufacturer);
    }

    /// [`Self::signal_error`] with a raw error code (e.g. a manufacturer code 0xFFxx).
    pub fn signal_error_raw(&mut self, now: Instant, code: u16, manufacturer: [u8; 5]) {
        self.error_register = self.error_register.union(crate::emcy::class_bits(code));
        self.send_emcy(now, code, manufacturer);
    }

    /// All errors are gone: clear the error register and send EMCY 0x0000.
    pub fn clear_errors(&mut self, now: Instant) {
        self.error_register = ErrorRegister(0);
        self.send_emcy(now, 0, [0; 5]);
    }

    fn send_emcy(&mut self, now: Instant, code: u16, manufacturer: [u8; 5]) {
        self.queue_emcy(code, manufacturer);
        self.flush_emcy(now);
    }

    /// Record the error register and queue an EMCY; flushed at the end of each input.
    fn queue_emcy(&mut self, code: u16, manufacturer: [u8; 5]) {
        let _ = self.od.write_u8(0x1001, 0, self.error_register.0);
        if self.emcy_cob.is_some() && self.nmt.state().allows_sdo() {
            self.emcy.push(EmcyMessage {
                code,
                register: self.error_register,
                manufacturer,
            });
        }
    }

    /// Whether anything went out.
    fn flush_emcy(&mut self, now: Instant) -> bool {
        let node = self.node_id();
        let mut sent = false;
        while let Some(m) = self.emcy.poll_transmit(now, node) {
            // 0x1014 may move EMCY off its default COB-ID.
            let id = self.emcy_cob.unwrap_or(m.id());
            self.out.push(CanMsg::from_parts(id, m.padded(), m.len()));
            sent = true;
        }
        sent
    }

    // ---- input ----

    /// Feed a received frame (extended, remote and FD frames are ignored). Returns
    /// whether the frame may have concerned this node: `false` only when nothing changed
    /// (no event, no output, no timer, no object), e.g. for another node's SDO request or
    /// a PDO this node does not receive, so that a caller with many nodes on a bus can
    /// skip its follow-up.
    pub fn handle_frame<F: Frame>(&mut self, now: Instant, frame: &F) -> bool {
        match CanMsg::from_frame(frame) {
            Some(m) => self.handle_msg(now, &m),
            None => false,
        }
    }

    /// Feed a received frame already copied into a [`CanMsg`]; returns what
    /// [`Self::handle_frame`] does.
    pub fn handle_msg(&mut self, now: Instant, m: &CanMsg) -> bool {
        let concerned = self.dispatch(now, m);
        self.flush_emcy(now) || concerned
    }

    /// Whether the message may have concerned this node (conservatively: every heartbeat,
    /// since a consumer slot notes its time without an event).
    fn dispatch(&mut self, now: Instant, m: &CanMsg) -> bool {
        let state = self.nmt.state();
        if state == NmtState::BootUp {
            return false;
        }
        if m.id() == crate::cob::NMT {
            self.on_nmt(now, m);
            return true;
        }
        let heartbeat = matches!(
            crate::cob::classify(m.id()),
            crate::cob::Function::Heartbeat(_)
        );
        if let Some(e) = self.hb_consumer.handle(now, m) {
            self.events.push(Event::Heartbeat(e));
            return true;
        }
        if !state.allows_sdo() {
            return heartbeat; // Stopped: NMT and error control only
        }
        let sync = self.sync.handle(m);
        if let Ok(Some(info)) = &sync {
            if state.allows_pdo() {
                self.on_sync();
            }
            self.events.push(Event::Sync {
                counter: info.counter,
            });
            return true;
        }
        let mut be = backend::Backend {
            od: &mut self.od,
            state,
            hb: &self.hb_consumer,
            written: None,
        };
        if self.sdo.handle(now, m, &mut be) {
            let written = be.written;
            while let Some(r) = self.sdo.poll_transmit() {
                self.out.push(r);
            }
            if let Some(addr) = written {
                self.after_write(now, addr);
            }
            return true;
        }
        let rpdo = state.allows_pdo() && self.on_rpdo(m);
        rpdo || heartbeat || sync.is_err()
    }

    /// True when events wait for [`Self::poll_event`].
    pub fn has_events(&self) -> bool {
        !self.events.is_empty()
    }

    fn on_nmt(&mut self, now: Instant, m: &CanMsg) {
        match self.nmt.handle(m) {
            Ok(Some(NmtAction::StateChanged { from, to })) => {
                if to == NmtState::Operational {
                    for n in PdoNum::ALL {
                        self.tx[n.index()] = TxRuntime::default();
                        if let Some(cfg) = self.tx_cfg[n.index()].filter(|c| c.active()) {
                            self.arm_event_timer(now, &cfg);
                        }
                    }
                } else if from == NmtState::Operational {
                    self.rx_latch = [None; 4];
                    self.tx = [TxRuntime::default(); 4];
                    self.timers = TimerTable::new();
                }
                if to == NmtState::Stopped {
                    self.sdo.reset();
                    self.emcy.clear();
                }
                self.events.push(Event::NmtStateChanged { from, to });
            }
            Ok(Some(NmtAction::ResetNode)) => {
                self.od.restore_defaults(0x0000, 0xFFFF);
                self.restart(now);
                self.events.push(Event::ResetNode);
            }
            Ok(Some(NmtAction::ResetCommunication)) => {
                self.od.restore_defaults(0x1000, 0x1FFF);
                self.restart(now);
                self.events.push(Event::ResetCommunication);
            }
            Ok(None) | Err(_) => {}
        }
    }

    fn restart(&mut self, now: Instant) {
        self.sdo.reset();
        self.emcy.clear();
        self.error_register = ErrorRegister(0);
        self.rx_latch = [None; 4];
        self.tx = [TxRuntime::default(); 4];
        self.timers = TimerTable::new();
        self.boot(now);
    }

    fn after_write(&mut self, now: Instant, addr: ObjectAddr) {
        match (addr.index, PdoObject::of(addr.index)) {
            (_, Some(PdoObject::Comm(dir, n) | PdoObject::Map(dir, n))) => {
                self.reload_pdo(dir, n);
                if let Some(cfg) = self.pdo_config(dir, n).filter(|c| c.active()) {
                    if dir == Direction::Tx && self.nmt.state().allows_pdo() {
                        self.arm_event_timer(now, &cfg);
                    }
                }
            }
            (0x1016, _) => self.reload_consumer_slot(usize::from(addr.sub.saturating_sub(1))),
            (0x1017, _) => {
                let ms = self.od.read_u16(0x1017, 0).unwrap_or(0);
                self.hb_producer.set_period_ms(now, ms);
            }
            (0x1005 | 0x1014 | 0x1015, _) => self.reload_sync_emcy(),
            _ => {}
        }
        self.events.push(Event::ObjectWritten { addr });
    }

    /// Run every timer due at `now`.
    pub fn handle_timeout(&mut self, now: Instant) {
        let state = self.nmt.state();
        if state == NmtState::BootUp {
            return;
        }
        if let Some(m) = self.hb_producer.handle_timeout(now, self.node_id(), state) {
            self.out.push(m);
        }
        self.hb_consumer.handle_timeout(now);
        while let Some(e) = self.hb_consumer.poll_event() {
            if let HeartbeatEvent::HeartbeatLost { node } = e {
                let code = EmcyCode::HeartbeatError as u16;
                self.error_register = self.error_register.union(crate::emcy::class_bits(code));
                self.queue_emcy(code, [node.raw(), 0, 0, 0, 0]);
            }
            self.events.push(Event::Heartbeat(e));
        }
        self.sdo.handle_timeout(now);
        while let Some(r) = self.sdo.poll_transmit() {
            self.out.push(r);
        }
        for n in PdoNum::ALL {
            let inhibit = self.timers.take_expired(Timer::TpdoInhibit(n).index(), now);
            let event = self.timers.take_expired(Timer::TpdoEvent(n).index(), now);
            if !(inhibit || event) || !state.allows_pdo() {
                continue;
            }
            let Some(cfg) = self.tx_cfg[n.index()].filter(|c| c.active() && c.ttype.is_event())
            else {
                continue;
            };
            if event || self.tx[n.index()].pending {
                self.send_event_tpdo(now, &cfg);
            }
        }
        self.flush_emcy(now);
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

    /// Next application event.
    #[must_use]
    pub fn poll_event(&mut self) -> Option<Event> {
        self.events.pop()
    }

    /// The earliest deadline: heartbeat production and consumption, SDO timeout, TPDO
    /// inhibit and event timers, a waiting EMCY.
    #[must_use]
    pub fn poll_timeout(&self) -> Option<Instant> {
        if self.nmt.state() == NmtState::BootUp {
            return None;
        }
        let t = earliest(
            self.hb_producer.poll_timeout(),
            self.hb_consumer.poll_timeout(),
        );
        let t = earliest(t, self.sdo.poll_timeout());
        let t = earliest(t, self.timers.next());
        earliest(t, self.emcy.poll_timeout())
    }
}
