//! [`RigCore`]: the sans-I/O heart of a rig bus — the CANopen master, the axes and the
//! PDO wiring — with no bus, no clock and no sleeping. [`super::Cia402Rig`] drives it over
//! a [`crate::CanBus`]; a benchmark or another runtime can drive it directly.
//!
//! One cycle, in order:
//! 1. feed every frame received since the last cycle ([`RigCore::handle_frame`]);
//! 2. [`RigCore::begin_cycle`]`(now)`: run timers (SDO, heartbeat), queue the cyclic RPDOs
//!    (targets), the controlword RPDOs that changed (or are due a refresh), SYNC, and the
//!    host heartbeat when due;
//! 3. send everything [`RigCore::poll_transmit`] yields, in that order;
//! 4. feed frames until [`RigCore::feedback_complete`] or the cycle's deadline;
//! 5. [`RigCore::end_cycle`] gives the [`CycleReport`].
//!
//! Every frame is processed, whatever arrives when: EMCYs, heartbeats and SDO answers
//! that come during a cycle are handled as they come.

use std::collections::VecDeque;

use tether_canopen::emcy::EmcyMessage;
use tether_canopen::heartbeat::HeartbeatEvent;
use tether_canopen::master::{Master, MasterError, MasterEvent};
use tether_canopen::nmt::{self, NmtState};
use tether_canopen::sdo::{ObjectAddr, SdoClientEvent, SdoData, SdoFailure};
use tether_canopen::{CanMsg, NodeId};
use tether_hal::cycle::CycleReport;
use tether_hal::time::Duration;
use tether_hal::Instant;

use super::axis::{Cia402Axis, Lost};
use super::config::{RigBusConfig, MAX_AXES};
use super::error::{ConfigError, RigError};
use super::layout::{
    frame_budget, BudgetInputs, FrameBudget, LayoutTiming, NodeLayout, Signal, Wiring,
};
use super::scale::Scaling;

/// A handle on an SDO transfer started during cycling.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SdoTicket(u64);

/// Counters of one rig core since bring-up.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct CoreCounters {
    /// Cycles run.
    pub cycles: u64,
    /// Feedback frames expected but not received by the end of their cycle, per axis.
    pub missing_feedback: Vec<u64>,
    /// Frames received.
    pub frames_in: u64,
    /// Frames queued for sending.
    pub frames_out: u64,
    /// PDOs shorter than their mapping (ignored).
    pub short_pdos: u64,
    /// EMCYs received.
    pub emcys: u64,
    /// Frames or events the master's queues dropped (a sizing problem).
    pub master_dropped: u32,
}

/// A finished SDO transfer.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SdoDone {
    pub ticket: SdoTicket,
    pub node: NodeId,
    pub addr: ObjectAddr,
    pub result: Result<SdoData, SdoFailure>,
}

#[derive(Clone, Copy, Debug)]
struct SdoSlot {
    ticket: SdoTicket,
    addr: ObjectAddr,
}

/// The sans-I/O rig: master, axes and wiring.
pub struct RigCore {
    config: RigBusConfig,
    axes: Vec<Cia402Axis>,
    master: Master<MAX_AXES>,
    layouts: Vec<NodeLayout>,
    wiring: Wiring,
    out: VecDeque<CanMsg>,
    cycle: u64,
    sync_time: Instant,
    received: Vec<bool>,
    expected: Vec<bool>,
    heard_operational: Vec<bool>,
    running: bool,
    host_hb_next: Option<Instant>,
    host_id: NodeId,
    sdo: Vec<Option<SdoSlot>>,
    sdo_done: Vec<SdoDone>,
    boot_seen: Vec<bool>,
    next_ticket: u64,
    counters: CoreCounters,
    /// Consecutive cycles each axis' expected feedback was missing.
    missing_run: Vec<u32>,
    /// That many consecutive missing cycles mark an axis lost (0: never).
    lost_after_missing: u32,
}

fn timing(config: &RigBusConfig) -> LayoutTiming {
    let inhibit_us =
        u64::from(config.cycle.status_inhibit_cycles) * u64::from(config.cycle_period_us);
    LayoutTiming {
        status_event_timer_ms: config.cycle.status_event_timer_ms,
        status_inhibit_100us: u16::try_from(inhibit_us / 100).unwrap_or(u16::MAX),
    }
}

impl RigCore {
    /// A core for `config` (validated here). Its axes use a placeholder rating (1 A,
    /// 1 N·m) for current and effort until bring-up reads the drives' 0x6075/0x6076.
    pub fn new(config: RigBusConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        let nodes = config.node_ids();
        let host_id = NodeId::new(config.heartbeat.host_node_id).ok_or_else(|| ConfigError {
            bus: config.name.clone(),
            field: "heartbeat.host_node_id".into(),
            why: "outside 1..=127".into(),
        })?;
        let mut master = Master::new();
        let drive_timeout = Duration::from_millis(config.heartbeat.drive_timeout_ms.into());
        for &n in &nodes {
            master
                .add_node(n, Some(drive_timeout))
                .map_err(|e| ConfigError {
                    bus: config.name.clone(),
                    field: "axes".into(),
                    why: e.to_string(),
                })?;
        }
        master.set_sdo_timeout(config.sdo_timeout());
        let layouts = config
            .layout
            .node_layouts(config.mode, &nodes, timing(&config));
        let wiring = Wiring::new(&layouts);
        let period_s = config.cycle_period().as_secs_f64();
        let axes = config
            .axes
            .iter()
            .zip(&nodes)
            .map(|(a, &n)| {
                Cia402Axis::new(
                    a.clone(),
                    n,
                    config.mode,
                    Scaling::new(a, 1000, 1000),
                    period_s,
                    config.cycle.stale_after_cycles,
                )
            })
            .collect::<Vec<_>>();
        let n = axes.len();
        Ok(RigCore {
            received: vec![false; wiring.tx.len()],
            expected: vec![true; n],
            heard_operational: vec![false; n],
            sdo: vec![None; n],
            boot_seen: vec![false; n],
            missing_run: vec![0; n],
            lost_after_missing: 0,
            counters: CoreCounters {
                missing_feedback: vec![0; n],
                ..CoreCounters::default()
            },
            config,
            axes,
            master,
            layouts,
            wiring,
            out: VecDeque::new(),
            cycle: 0,
            sync_time: Instant::ZERO,
            running: false,
            host_hb_next: None,
            host_id,
            sdo_done: Vec::new(),
            next_ticket: 0,
        })
    }

    // ---- getters ----

    /// The configuration.
    pub fn config(&self) -> &RigBusConfig {
        &self.config
    }

    /// The axes, in configuration order.
    pub fn axes(&self) -> &[Cia402Axis] {
        &self.axes
    }

    /// The axes, to stage commands.
    pub fn axes_mut(&mut self) -> &mut [Cia402Axis] {
        &mut self.axes
    }

    /// What every drive maps (what bring-up writes).
    pub fn layouts(&self) -> &[NodeLayout] {
        &self.layouts
    }

    /// The frames of one cycle, for a bus-load calculator.
    pub fn frame_budget(&self) -> Vec<FrameBudget> {
        let hb = &self.config.heartbeat;
        frame_budget(
            &self.layouts,
            BudgetInputs {
                period_s: self.config.cycle_period().as_secs_f64(),
                controlword_refresh_cycles: self.config.cycle.controlword_refresh_cycles,
                host_heartbeat_s: f64::from(hb.host_period_ms) * 1e-3,
                drive_heartbeat_s: f64::from(hb.drive_period_ms) * 1e-3,
            },
        )
    }

    /// Counters since bring-up.
    pub fn counters(&self) -> &CoreCounters {
        &self.counters
    }

    /// The index the next [`Self::begin_cycle`] gets.
    pub fn next_cycle_index(&self) -> u64 {
        self.cycle
    }

    /// Last NMT state heard from the drive of `axis` (heartbeat).
    pub fn nmt_state(&self, axis: usize) -> Option<NmtState> {
        self.axes
            .get(axis)
            .and_then(|a| self.master.node_state(a.node()))
    }

    /// The axis index of `node`.
    pub fn axis_of(&self, node: NodeId) -> Option<usize> {
        self.axes.iter().position(|a| a.node() == node)
    }

    // ---- bring-up's side ----

    pub(crate) fn master_mut(&mut self) -> &mut Master<MAX_AXES> {
        &mut self.master
    }

    pub(crate) fn set_rating(&mut self, axis: usize, current_ma: u32, torque_mnm: u32) {
        if let Some(a) = self.axes.get_mut(axis) {
            let s = Scaling::new(a.config(), current_ma, torque_mnm);
            a.set_scaling(s);
        }
    }

    /// Mark an axis lost ([`Lost::NoFeedback`]) once its feedback was missing for `cycles`
    /// consecutive cycles after bring-up; 0 (the default) leaves it to the heartbeat
    /// consumer. A drive that stops answering is then detected in `cycles` SYNC periods
    /// instead of its heartbeat timeout, and the rig stops waiting for it.
    pub fn set_lost_after_missing_cycles(&mut self, cycles: u32) {
        self.lost_after_missing = cycles;
    }

    /// The threshold of [`Self::set_lost_after_missing_cycles`] (0: off).
    pub fn lost_after_missing_cycles(&self) -> u32 {
        self.lost_after_missing
    }

    /// From now on, heartbeat losses, reboots and NMT state changes mark axes lost.
    pub(crate) fn start_running(&mut self) {
        self.running = true;
    }

    // ---- input ----

    /// Feed a received frame.
    pub fn handle_frame(&mut self, now: Instant, msg: &CanMsg) {
        self.counters.frames_in += 1;
        self.master.handle_msg(now, msg);
        self.drain_master();
    }

    /// Run the master's timers (SDO timeouts, heartbeat consumer).
    pub fn handle_timeout(&mut self, now: Instant) {
        self.master.handle_timeout(now);
        self.drain_master();
    }

    /// Earliest timer of the master.
    pub fn poll_timeout(&self) -> Option<Instant> {
        self.master.poll_timeout()
    }

    fn drain_master(&mut self) {
        while let Some(m) = self.master.poll_transmit_msg() {
            self.push(m);
        }
        while let Some(e) = self.master.poll_event() {
            self.on_event(e);
        }
        self.counters.master_dropped = {
            let (a, b) = self.master.dropped();
            a + b
        };
    }

    fn push(&mut self, m: CanMsg) {
        self.counters.frames_out += 1;
        self.out.push_back(m);
    }

    fn on_event(&mut self, e: MasterEvent) {
        match e {
            MasterEvent::Frame(m) => self.on_pdo(&m),
            MasterEvent::Emcy { node, msg } => self.on_emcy(node, msg),
            MasterEvent::Heartbeat(h) => self.on_heartbeat(h),
            MasterEvent::Sdo { node, event } => self.on_sdo(node, event),
            MasterEvent::PlanDone { .. } | MasterEvent::PlanFailed { .. } => {}
        }
    }

    fn on_pdo(&mut self, m: &CanMsg) {
        let Some(k) = self.wiring.tx.iter().position(|t| t.cob == m.id()) else {
            return;
        };
        let t = &self.wiring.tx[k];
        let d = m.data();
        if t.fields.iter().any(|f| f.byte + f.len > d.len()) {
            self.counters.short_pdos += 1;
            return;
        }
        let le16 = |b: usize| u16::from_le_bytes([d[b], d[b + 1]]);
        let le32 = |b: usize| u32::from_le_bytes([d[b], d[b + 1], d[b + 2], d[b + 3]]);
        let (mut sw, mut pos, mut vel) = (None, None, None);
        let axis = &mut self.axes[t.axis];
        for f in &t.fields {
            match f.signal {
                Signal::Statusword => sw = Some(le16(f.byte)),
                Signal::PositionActual => pos = Some(le32(f.byte) as i32),
                Signal::VelocityActual => vel = Some(le32(f.byte) as i32),
                Signal::CurrentActual => axis.on_current(le16(f.byte) as i16),
                Signal::ErrorCode => axis.on_error_code(le16(f.byte)),
                Signal::Controlword | Signal::Target => {}
            }
        }
        match (pos, vel) {
            (Some(p), v) => axis.on_position(p, v, self.sync_time),
            (None, Some(v)) => axis.on_velocity(v),
            (None, None) => {}
        }
        // After the actuals, so an enable edge latches the newest position.
        if let Some(sw) = sw {
            axis.on_statusword(sw);
        }
        if t.feedback {
            self.received[k] = true;
        }
    }

    fn on_emcy(&mut self, node: NodeId, msg: EmcyMessage) {
        self.counters.emcys += 1;
        tracing::warn!(
            bus = %self.config.name,
            node = node.raw(),
            code = format_args!("0x{:04X}", msg.code),
            "EMCY"
        );
        if let Some(i) = self.axis_of(node) {
            self.axes[i].on_emcy(msg.code);
        }
    }

    fn on_heartbeat(&mut self, h: HeartbeatEvent) {
        let (node, lost) = match h {
            HeartbeatEvent::BootUp { node } => (node, Some(Lost::Rebooted)),
            HeartbeatEvent::HeartbeatLost { node } => (node, Some(Lost::Heartbeat)),
            HeartbeatEvent::StateChanged { node, state } => {
                let Some(i) = self.axis_of(node) else { return };
                let op = state == NmtState::Operational;
                self.axes[i].on_operational(op);
                let was = std::mem::replace(&mut self.heard_operational[i], op);
                (node, (was && !op).then_some(Lost::NotOperational))
            }
        };
        let Some(i) = self.axis_of(node) else { return };
        if lost == Some(Lost::Rebooted) {
            self.boot_seen[i] = true;
            self.heard_operational[i] = false;
        }
        if let (true, Some(why)) = (self.running, lost) {
            tracing::warn!(bus = %self.config.name, node = node.raw(), ?why, "drive lost");
            self.axes[i].on_lost(why);
        }
    }

    fn on_sdo(&mut self, node: NodeId, event: SdoClientEvent) {
        let Some(i) = self.axis_of(node) else { return };
        let Some(slot) = self.sdo[i].take() else {
            return;
        };
        let result = match event {
            SdoClientEvent::ReadDone { data, .. } => Ok(data),
            SdoClientEvent::WriteDone { .. } => Ok(SdoData::new(&[])),
            SdoClientEvent::Failed { error, .. } => Err(error),
        };
        self.sdo_done.push(SdoDone {
            ticket: slot.ticket,
            node,
            addr: slot.addr,
            result,
        });
    }

    // ---- the cycle ----

    /// Start cycle [`Self::next_cycle_index`] at protocol time `now` (the SYNC time).
    pub fn begin_cycle(&mut self, now: Instant) {
        self.handle_timeout(now);
        self.sync_time = now;
        for a in &mut self.axes {
            a.set_cycle(self.cycle);
        }
        for (k, t) in self.wiring.tx.iter().enumerate() {
            self.received[k] = false;
            let _ = t;
        }
        for (i, a) in self.axes.iter().enumerate() {
            self.expected[i] = a.lost().is_none();
        }
        let refresh = self.config.cycle.controlword_refresh_cycles;
        for r in 0..self.wiring.rx.len() {
            let frame = &self.wiring.rx[r];
            let mut data = [0u8; 8];
            let mut send = frame.cyclic;
            for f in &frame.fields {
                let axis = &mut self.axes[f.axis];
                let bytes = match f.signal {
                    Signal::Controlword => {
                        let (cw, due) = axis.next_controlword(refresh);
                        send |= due;
                        u32::from(cw).to_le_bytes()
                    }
                    Signal::Target => axis.wire_target().to_le_bytes(),
                    _ => continue,
                };
                // 2-byte fields take the low half (an i16 target sign-extends exactly).
                data[f.byte..f.byte + f.len].copy_from_slice(&bytes[..f.len]);
            }
            if send {
                if let Some(m) = CanMsg::new(frame.cob, &data[..frame.len]) {
                    self.push(m);
                }
            }
        }
        self.push(tether_canopen::sync::encode(None));
        let period = Duration::from_millis(self.config.heartbeat.host_period_ms.into());
        let due = self.host_hb_next.is_none_or(|t| now >= t);
        if due {
            self.push(nmt::encode_heartbeat(self.host_id, NmtState::Operational));
            let next = self.host_hb_next.map_or(now, |t| t) + period;
            self.host_hb_next = Some(if next <= now { now + period } else { next });
        }
    }

    /// Next frame to send.
    #[must_use]
    pub fn poll_transmit(&mut self) -> Option<CanMsg> {
        self.out.pop_front()
    }

    /// True when every expected axis' feedback of this cycle arrived.
    pub fn feedback_complete(&self) -> bool {
        self.missing_mask() == 0
    }

    /// Whether any feedback of this cycle arrived.
    pub fn any_feedback(&self) -> bool {
        self.received.iter().any(|r| *r)
    }

    /// Bit `i`: axis `i` is expected and some of its feedback of this cycle is missing.
    pub fn missing_mask(&self) -> u64 {
        let mut mask = 0u64;
        for (k, t) in self.wiring.tx.iter().enumerate() {
            if t.feedback && !self.received[k] && self.expected[t.axis] {
                mask |= 1 << t.axis;
            }
        }
        mask
    }

    /// End the cycle begun last: count what is missing.
    pub fn end_cycle(&mut self) -> CycleReport {
        let missing = self.missing_mask();
        for (i, m) in self.counters.missing_feedback.iter_mut().enumerate() {
            *m += (missing >> i) & 1;
        }
        for (i, run) in self.missing_run.iter_mut().enumerate() {
            *run = if missing & (1 << i) != 0 {
                run.saturating_add(1)
            } else {
                0
            };
            let limit = self.lost_after_missing;
            if self.running && limit > 0 && *run >= limit && self.axes[i].lost().is_none() {
                tracing::warn!(
                    bus = %self.config.name,
                    node = self.axes[i].node().raw(),
                    missing_cycles = *run,
                    "drive lost: no feedback"
                );
                self.axes[i].on_lost(Lost::NoFeedback);
            }
        }
        let report = CycleReport {
            index: self.cycle,
            sync_time: self.sync_time,
            missing_feedback: missing,
        };
        self.counters.cycles += 1;
        self.cycle += 1;
        report
    }

    // ---- SDO while cycling ----

    fn start_sdo(
        &mut self,
        now: Instant,
        axis: usize,
        addr: ObjectAddr,
        write: Option<&[u8]>,
    ) -> Result<SdoTicket, RigError> {
        let bus = self.config.name.clone();
        let a = self.axes.get(axis).ok_or(RigError::NoSuchAxis {
            bus: bus.clone(),
            axis,
        })?;
        let node = a.node();
        if self.sdo[axis].is_some() {
            return Err(RigError::SdoBusy {
                bus,
                node: node.raw(),
            });
        }
        let r = match write {
            None => self.master.sdo_read(now, node, addr),
            Some(d) => self.master.sdo_write(now, node, addr, d),
        };
        r.map_err(|e| match e {
            MasterError::Busy(n) => RigError::SdoBusy { bus, node: n.raw() },
            e => RigError::SdoRequest {
                bus,
                node: node.raw(),
                why: e.to_string(),
            },
        })?;
        let ticket = SdoTicket(self.next_ticket);
        self.next_ticket += 1;
        self.sdo[axis] = Some(SdoSlot { ticket, addr });
        self.drain_master();
        Ok(ticket)
    }

    /// Start reading `addr` from the drive of `axis`; the answer comes during cycles.
    pub fn start_sdo_read(
        &mut self,
        now: Instant,
        axis: usize,
        addr: ObjectAddr,
    ) -> Result<SdoTicket, RigError> {
        self.start_sdo(now, axis, addr, None)
    }

    /// Start writing `data` (up to 64 bytes) to `addr` on the drive of `axis`.
    pub fn start_sdo_write(
        &mut self,
        now: Instant,
        axis: usize,
        addr: ObjectAddr,
        data: &[u8],
    ) -> Result<SdoTicket, RigError> {
        self.start_sdo(now, axis, addr, Some(data))
    }

    pub(crate) fn take_sdo_done(&mut self, ticket: SdoTicket) -> Option<SdoDone> {
        let k = self.sdo_done.iter().position(|d| d.ticket == ticket)?;
        Some(self.sdo_done.swap_remove(k))
    }

    /// The outcome of `ticket`, once, when it finished (a write yields no bytes).
    pub fn take_sdo(&mut self, ticket: SdoTicket) -> Option<Result<SdoData, RigError>> {
        let d = self.take_sdo_done(ticket)?;
        Some(d.result.map_err(|failure| RigError::Sdo {
            bus: self.config.name.clone(),
            node: d.node.raw(),
            addr: d.addr,
            failure,
        }))
    }

    /// Whether `axis`'s drive sent a boot-up since [`Self::clear_boot_seen`].
    pub(crate) fn boot_seen(&self, axis: usize) -> bool {
        self.boot_seen.get(axis).copied().unwrap_or(false)
    }

    pub(crate) fn clear_boot_seen(&mut self) {
        self.boot_seen.iter_mut().for_each(|b| *b = false);
    }
}
