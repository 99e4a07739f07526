//! [`DriveFirmware`]: one CiA 402 servo drive — CANopen slave, drive state machine, the
//! cascade and the protection — over one [`Board`].
//!
//! Sans-I/O like the protocol cores: the caller feeds frames (`handle_frame`), wakes it at
//! `poll_timeout` (`handle_timeout`), calls [`DriveFirmware::tick`] at the current-loop
//! rate, and drains `poll_transmit` after each.
//!
//! Targets are read from the object dictionary into a cache ([`Commands`]) whenever the
//! node reports that something may have written them (an RPDO applied, an SDO download, a
//! reset, or a lost event), so synchronous RPDOs take effect at the SYNC that applies them
//! (the node stores them then), SDO or asynchronous writes at once, and a current-loop tick
//! does not search the dictionary. In CSP, when the host has set the communication cycle
//! period 0x1006, the drive interpolates linearly from where the target was to the new
//! one over one period and feeds the slope forward to the speed loop, so a 2 ms host cycle
//! does not show up as a staircase in the 1 kHz position loop (one period of delay, the
//! CiA 402 interpolation trade). Without 0x1006 the target is extrapolated with the
//! velocity offset 0x60B1 instead.

use tether_canopen::cia402::{Drive402, OperationMode, State402};
use tether_canopen::cob::PdoNum;
use tether_canopen::nmt::NmtState;
use tether_canopen::od::Slot;
use tether_canopen::slave::{Event, SlaveNode};
use tether_canopen::{AbortCode, NodeId};
use tether_hal::can::Frame;
use tether_hal::Instant;

use super::board::Board;
use super::faults::{Fault, FaultMonitor};
use super::objects::{power_on_values, DriveDictionary, DRIVE_OBJECTS, ENTRIES, SUPPORTED_MODES};
use super::params::DriveParams;
use crate::control::{Cascade, LagParams, Measurement, PidGains, Setpoint, Stage};

/// Why a drive could not be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FirmwareError {
    /// The object dictionary refused a parameter (index, sub, abort code).
    Parameter(u16, u8, AbortCode),
    /// The dictionary table itself is inconsistent (a build error of the firmware).
    Dictionary,
}

impl core::fmt::Display for FirmwareError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            FirmwareError::Parameter(i, s, a) => {
                write!(f, "parameter 0x{i:04X}:{s} refused: {a:?}")
            }
            FirmwareError::Dictionary => f.write_str("the object dictionary table is invalid"),
        }
    }
}

/// A CSP interpolation segment between two SYNCs.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Segment {
    from: f64,
    to: i32,
    start: Instant,
    period_s: f32,
}

impl Segment {
    /// Interpolated target (counts) and its slope (counts/s) at `now`.
    fn at(&self, now: Instant) -> (f64, f32) {
        let alpha = ((now - self.start).as_secs_f32() / self.period_s).min(1.0);
        let span = f64::from(self.to) - self.from;
        let slope = if alpha < 1.0 {
            span as f32 / self.period_s
        } else {
            0.0
        };
        (self.from + span * f64::from(alpha), slope)
    }
}

/// The command values of the modes (targets, offsets, limits), as last read from the
/// dictionary.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Commands {
    target_position: i32,
    velocity_offset: i32,
    position_limits: (i32, i32),
    target_velocity: i32,
    target_torque_per_mille: i16,
    torque_offset_per_mille: i16,
}

impl Commands {
    // Before the first read (which `commands_stale` forces).
    const NONE: Commands = Commands {
        target_position: 0,
        velocity_offset: 0,
        position_limits: (i32::MIN, i32::MAX),
        target_velocity: 0,
        target_torque_per_mille: 0,
        torque_offset_per_mille: 0,
    };

    fn read(od: &DriveDictionary, at: &Slots) -> Self {
        Commands {
            target_position: od.read_i32_at(at.target_position).unwrap_or(0),
            velocity_offset: od.read_i32_at(at.velocity_offset).unwrap_or(0),
            position_limits: (
                od.read_i32_at(at.position_limit_min).unwrap_or(i32::MIN),
                od.read_i32_at(at.position_limit_max).unwrap_or(i32::MAX),
            ),
            target_velocity: od.read_i32_at(at.target_velocity).unwrap_or(0),
            target_torque_per_mille: od.read_i16_at(at.target_torque).unwrap_or(0),
            torque_offset_per_mille: od.read_i16_at(at.torque_offset).unwrap_or(0),
        }
    }
}

/// Where the objects the firmware reads or writes every SYNC sit in its dictionary:
/// found once, then used without a search (a dozen lookups per drive and SYNC).
#[derive(Clone, Copy, Debug)]
struct Slots {
    cycle_period: Slot,
    target_position: Slot,
    velocity_offset: Slot,
    position_limit_min: Slot,
    position_limit_max: Slot,
    target_velocity: Slot,
    target_torque: Slot,
    torque_offset: Slot,
    position_actual: Slot,
    velocity_actual: Slot,
    torque_actual: Slot,
    current_actual: Slot,
    supply_voltage: Slot,
    statusword: Slot,
    mode_display: Slot,
}

impl Slots {
    fn find(od: &DriveDictionary) -> Result<Self, FirmwareError> {
        let at = |index: u16, sub: u8| {
            od.slot_of(index, sub)
                .map_err(|a| FirmwareError::Parameter(index, sub, a))
        };
        Ok(Slots {
            cycle_period: at(0x1006, 0)?,
            target_position: at(0x607A, 0)?,
            velocity_offset: at(0x60B1, 0)?,
            position_limit_min: at(0x607D, 1)?,
            position_limit_max: at(0x607D, 2)?,
            target_velocity: at(0x60FF, 0)?,
            target_torque: at(0x6071, 0)?,
            torque_offset: at(0x60B2, 0)?,
            position_actual: at(0x6064, 0)?,
            velocity_actual: at(0x606C, 0)?,
            torque_actual: at(0x6077, 0)?,
            current_actual: at(0x6078, 0)?,
            supply_voltage: at(0x6079, 0)?,
            statusword: at(0x6041, 0)?,
            mode_display: at(0x6061, 0)?,
        })
    }
}

/// One drive's firmware.
pub struct DriveFirmware<B: Board> {
    node: SlaveNode<ENTRIES, 0>,
    drive: Drive402,
    cascade: Cascade,
    board: B,
    params: DriveParams,
    monitor: FaultMonitor,
    // Encoder unwrapping: the counter wraps at 2³², the position does not.
    last_raw_count: Option<u32>,
    position_counts: i64,
    // Time of the last SYNC: the CSP extrapolation origin.
    sync_time: Instant,
    // Speed reference of a running quick-stop / halt / fault-reaction ramp, rad/s.
    ramp_speed_rad_s: Option<f32>,
    // The statusword and mode display as last written to the dictionary; `None` when the
    // dictionary no longer holds them (before boot, after NMT reset node put 0x6041 back
    // at its table value), so the next publish writes them whatever they are.
    last_statusword: Option<u16>,
    // CSP interpolation segment: from, to (counts), start time, period.
    segment: Option<Segment>,
    // Host-loss quick stops end in Switch on disabled (option-2 behaviour) whatever 0x605A
    // says, so that stale enable commands from a zombie host cannot re-enable the drive.
    host_lost: bool,
    fault: Option<Fault>,
    // Actual values reach the dictionary every ACTUALS_EVERY ticks, and always right
    // before the bus can read them (a SYNC samples TPDOs, an SDO request may upload them,
    // an event timer or a statusword change sends an event-driven TPDO): a tick then
    // costs a fraction of the dictionary writes.
    last_measurement: Measurement,
    ticks: u32,
    // The cascade stages that limited their output at the last tick (Output::saturation).
    output_limits: u8,
    // The targets, re-read when `commands_stale` (see the module comment).
    commands: Commands,
    commands_stale: bool,
    // Event-queue drops seen so far: a lost event may have been a write.
    events_dropped: u32,
    // Encoder counts per motor radian (the resolution is fixed at build), derived once.
    counts_per_rad: f32,
    // The per-SYNC objects' places in the dictionary.
    at: Slots,
    // The node's earliest deadline, refreshed after every call that can move one (the
    // simulator asks at every physics step; the node's own answer walks all its timers).
    next_timeout: Option<Instant>,
}

/// Ticks between refreshes of the actual values in the dictionary when no frame asks.
const ACTUALS_EVERY: u32 = 100;

impl<B: Board> DriveFirmware<B> {
    /// A drive with node id `node` and its parameters, over `board`, not yet booted.
    pub fn new(node: NodeId, params: DriveParams, board: B) -> Result<Self, FirmwareError> {
        let mut od =
            DriveDictionary::new(&DRIVE_OBJECTS, node).map_err(|_| FirmwareError::Dictionary)?;
        od.set_validator(Some(super::objects::validate_write));
        let at = Slots::find(&od)?;
        let mut fw = DriveFirmware {
            node: SlaveNode::new(od),
            drive: Drive402::new(SUPPORTED_MODES, OperationMode::CyclicSyncPosition),
            cascade: Cascade::new(params.cascade),
            board,
            params,
            monitor: FaultMonitor::default(),
            last_raw_count: None,
            position_counts: 0,
            sync_time: Instant::ZERO,
            ramp_speed_rad_s: None,
            last_statusword: None,
            segment: None,
            host_lost: false,
            fault: None,
            last_measurement: Measurement::default(),
            ticks: 0,
            output_limits: 0,
            commands: Commands::NONE,
            commands_stale: true,
            events_dropped: 0,
            counts_per_rad: 1.0 / params.cascade.rad_per_count(),
            at,
            next_timeout: None,
        };
        fw.store_parameters()?;
        Ok(fw)
    }

    // ---- getters ----

    /// Which stages of the cascade limited their output at the last tick: bit 0 the
    /// position stage (speed limit), bit 1 the speed stage (current limit), bit 2 the
    /// current stage (its voltage limit), bit 3 the supply (full duty). 0 when off.
    pub fn output_limits(&self) -> u8 {
        self.output_limits
    }

    /// The CANopen node.
    pub fn node(&self) -> &SlaveNode<ENTRIES, 0> {
        &self.node
    }

    /// The CiA 402 state.
    pub fn state(&self) -> State402 {
        self.drive.state()
    }

    /// The statusword as last published.
    pub fn statusword(&self) -> u16 {
        self.last_statusword.unwrap_or(0)
    }

    /// The fault that put the drive in Fault, if any.
    pub fn fault(&self) -> Option<Fault> {
        self.fault
    }

    /// Unwrapped encoder position, counts.
    pub fn position_counts(&self) -> i64 {
        self.position_counts
    }

    /// The hardware.
    pub fn board(&self) -> &B {
        &self.board
    }

    /// The hardware, for the simulator to couple it to the plant.
    pub fn board_mut(&mut self) -> &mut B {
        &mut self.board
    }

    /// The parameters the drive was flashed with.
    pub fn params(&self) -> &DriveParams {
        &self.params
    }

    // ---- input ----

    /// Boot: boot-up message, Pre-operational, CiA 402 to Switch on disabled.
    pub fn boot(&mut self, now: Instant) {
        self.last_statusword = None;
        self.node.boot(now);
        self.drive = Drive402::new(SUPPORTED_MODES, OperationMode::CyclicSyncPosition);
        self.drive.set_quick_stop_option(self.od_i16(0x605A, 6));
        self.drive.init_done();
        self.process_events(now);
        self.publish_status(now);
        self.next_timeout = self.node.poll_timeout();
    }

    /// Feed a received frame.
    pub fn handle_frame<F: Frame>(&mut self, now: Instant, frame: &F) {
        if let Some(id) = tether_hal::can::standard_raw(frame.id()) {
            let sdo_request = 0x600 + u16::from(self.node.node_id().raw());
            if id == 0x080 || id == sdo_request {
                let m = self.last_measurement;
                self.write_actuals(&m);
            }
        }
        let concerned = self.node.handle_frame(now, frame);
        if !concerned && !self.node.has_events() {
            // Another drive's PDO or SDO request: the node is as it was, so are the
            // statusword and the deadlines (a rig's six drives see every frame).
            return;
        }
        self.process_events(now);
        self.publish_status(now);
        self.next_timeout = self.node.poll_timeout();
    }

    /// Wake up at or after [`Self::poll_timeout`].
    pub fn handle_timeout(&mut self, now: Instant) {
        // An event timer may sample a TPDO (status, current): give it the latest actuals.
        let m = self.last_measurement;
        self.write_actuals(&m);
        self.node.handle_timeout(now);
        self.process_events(now);
        self.publish_status(now);
        self.next_timeout = self.node.poll_timeout();
    }

    /// One current-loop period: sample, protect, control, actuate.
    pub fn tick(&mut self, now: Instant) {
        let raw = self.board.encoder_count();
        let current_a = self.board.current_a();
        let supply_v = self.board.supply_v();
        let (Ok(raw), Ok(current_a), Ok(supply_v)) = (raw, current_a, supply_v) else {
            self.enter_fault(now, Fault::Sensor);
            self.actuate(Stage::Off, &Setpoint::default(), 0.0, 0.0);
            self.output_limits = 0;
            self.publish_status(now);
            return;
        };
        match self.last_raw_count {
            // Two's-complement difference of the wrapping counter.
            Some(last) => self.position_counts += i64::from(raw.wrapping_sub(last) as i32),
            // The counter's value at the first reading is the position: the counter is
            // referenced (homed) to the axis zero, as the simulator's encoder is.
            None => self.position_counts = i64::from(raw as i32),
        }
        self.last_raw_count = Some(raw);
        let m = Measurement {
            position_counts: self.position_counts,
            current_a,
            supply_v,
        };

        let (stage, setpoint) = self.plan(now);
        let speed_ref = self.cascade_speed_ref(stage, &setpoint);
        if let Some(f) = self.monitor.check(
            now,
            &self.params,
            stage,
            &m,
            setpoint.position_counts,
            speed_ref,
            self.cascade.speed_estimate_rad_s(),
        ) {
            self.enter_fault(now, f);
        }
        let (stage, setpoint) = if self.fault.is_some() {
            self.plan(now)
        } else {
            (stage, setpoint)
        };
        let out = self.actuate(stage, &setpoint, current_a, supply_v);
        self.drive.flags.internal_limit = out != 0;
        self.output_limits = out;
        self.last_measurement = m;
        self.ticks = self.ticks.wrapping_add(1);
        if self.ticks.is_multiple_of(ACTUALS_EVERY) {
            self.write_actuals(&m);
        }
        self.publish_status(now);
    }

    // ---- output ----

    /// The next frame to send.
    pub fn poll_transmit<F: Frame>(&mut self) -> Option<F> {
        self.node.poll_transmit()
    }

    /// When to call [`Self::handle_timeout`].
    pub fn poll_timeout(&self) -> Option<Instant> {
        self.next_timeout
    }

    // ---- internals ----

    fn od(&mut self) -> &mut DriveDictionary {
        self.node.od_mut()
    }

    fn od_i16(&self, index: u16, default: i16) -> i16 {
        self.node.od().read_i16(index, 0).unwrap_or(default)
    }

    /// Write the flashed parameters into the dictionary (boot and NMT reset node): the
    /// [`power_on_values`] of the parameters, the same list the EDS's defaults come from.
    fn store_parameters(&mut self) -> Result<(), FirmwareError> {
        for (index, sub, v) in power_on_values(&self.params) {
            self.od()
                .set(index, sub, v)
                .map_err(|a| FirmwareError::Parameter(index, sub, a))?;
        }
        self.node.reload(Instant::ZERO);
        Ok(())
    }

    /// Re-read tuning from the dictionary into the cascade (after SDO writes).
    fn load_tuning(&mut self) {
        let od = self.node.od();
        let f = |i: u16, s: u8| od.read_f32(i, s).unwrap_or(0.0);
        let pid = |i: u16| PidGains {
            kp: f(i, 1),
            ki: f(i, 2),
            kd: f(i, 3),
            derivative_filter_s: f(i, 4),
            output_limit: f(i, 5),
        };
        let lag =
            (od.read_u8(0x2003, 1).unwrap_or(0) != 0 && f(0x2003, 3) > 0.0).then(|| LagParams {
                t1_s: f(0x2003, 2),
                t2_s: f(0x2003, 3),
            });
        let (current, speed, position) = (pid(0x2000), pid(0x2001), pid(0x2002));
        self.cascade.set_tuning(current, speed, position, lag);
        self.params.cascade = *self.cascade.config();
        self.params.protection.over_current_trip_a = f(0x2006, 1);
        self.params.protection.supply_min_v = f(0x2006, 2);
        self.params.protection.supply_max_v = f(0x2006, 3);
    }

    fn process_events(&mut self, now: Instant) {
        let (_, dropped) = self.node.dropped();
        if dropped != self.events_dropped {
            self.events_dropped = dropped;
            self.commands_stale = true;
        }
        while let Some(e) = self.node.poll_event() {
            if matches!(
                e,
                Event::ObjectWritten { .. }
                    | Event::RpdoApplied { .. }
                    | Event::ResetCommunication
                    | Event::ResetNode
            ) {
                self.commands_stale = true;
            }
            match e {
                Event::ObjectWritten { addr } => match addr.index {
                    0x6040 => self.apply_controlword(now),
                    0x6060 => {
                        let raw = self.node.od().read_i8(0x6060, 0).unwrap_or(0);
                        // The validator already refused unsupported modes.
                        let _ = self.drive.set_mode(raw);
                        let mode = self.drive.mode() as i8;
                        let _ = self.od().write_i8(0x6061, 0, mode);
                    }
                    0x605A => {
                        let code = self.od_i16(0x605A, 6);
                        self.drive.set_quick_stop_option(code);
                    }
                    0x2000..=0x2007 => self.load_tuning(),
                    _ => {}
                },
                Event::RpdoApplied { .. } => self.apply_controlword(now),
                Event::Sync { .. } => self.start_segment(now),
                Event::Heartbeat(tether_canopen::heartbeat::HeartbeatEvent::HeartbeatLost {
                    ..
                }) => {
                    self.host_lost_quick_stop();
                }
                Event::NmtStateChanged {
                    from: NmtState::Operational,
                    ..
                } => {
                    // PDOs stop outside Operational: the drive must not keep following a
                    // stale target.
                    self.host_lost_quick_stop();
                }
                Event::ResetCommunication => {
                    // 0x1000–0x1FFF went back to the table: restore the stored heartbeat.
                    let hb = self.params.heartbeat_ms;
                    let _ = self.od().write_u16(0x1017, 0, hb);
                    self.node.reload(now);
                }
                Event::ResetNode => {
                    // Restore the stored parameters, then start the drive afresh: Not ready
                    // to switch on, and at once (transition 1) Switch on disabled. The node
                    // put 0x6041 back at its table value 0: the statusword must be written
                    // again even where it equals the one before the reset.
                    let _ = self.store_parameters();
                    self.load_tuning();
                    self.drive = Drive402::new(SUPPORTED_MODES, OperationMode::CyclicSyncPosition);
                    self.drive.set_quick_stop_option(self.od_i16(0x605A, 6));
                    self.drive.init_done();
                    self.last_statusword = None;
                    self.fault = None;
                    self.ramp_speed_rad_s = None;
                    self.host_lost = false;
                    self.segment = None;
                }
                _ => {}
            }
        }
    }

    /// A SYNC: the targets just applied start a new interpolation segment.
    fn start_segment(&mut self, now: Instant) {
        self.sync_time = now;
        let od = self.node.od();
        let period_us = od.read_u32_at(self.at.cycle_period).unwrap_or(0);
        let to = od.read_i32_at(self.at.target_position).unwrap_or(0);
        if period_us == 0 {
            self.segment = None;
            return;
        }
        let from = match self.segment {
            Some(seg) => seg.at(now).0,
            None => f64::from(to),
        };
        self.segment = Some(Segment {
            from,
            to,
            start: now,
            period_s: period_us as f32 * 1e-6,
        });
    }

    fn host_lost_quick_stop(&mut self) {
        if self.drive.state() == State402::OperationEnabled {
            self.host_lost = true;
            // Controlword "quick stop" (bit 2 low): transition 11.
            self.drive.handle_controlword(0x0002);
        }
    }

    fn apply_controlword(&mut self, now: Instant) {
        let cw = self.node.od().read_u16(0x6040, 0).unwrap_or(0);
        let before = self.drive.state();
        if let Some(t) = self.drive.handle_controlword(cw) {
            if t.to == State402::OperationEnabled {
                self.host_lost = false;
                // Start from where the motor is: no jump to a stale target.
                self.cascade = Cascade::new(self.params.cascade);
                self.monitor = FaultMonitor::default();
                let here = self.position_counts as i32;
                let _ = self.od().write_i32(0x607A, 0, here);
            }
            if before == State402::Fault && t.to == State402::SwitchOnDisabled {
                self.fault = None;
                self.node.clear_errors(now);
                let _ = self.od().write_u16(0x603F, 0, 0);
            }
        }
    }

    /// What to run this tick, from the state, the mode and the targets.
    fn plan(&mut self, now: Instant) -> (Stage, Setpoint) {
        if self.commands_stale {
            self.commands = Commands::read(self.node.od(), &self.at);
            self.commands_stale = false;
        }
        let cmd = self.commands;
        let counts_per_rad = self.counts_per_rad;
        let decel = self
            .params
            .protection
            .quick_stop_deceleration_rad_s2
            .max(1.0);
        let dt = self.params.cascade.current_period_s;
        let ramp = |speed: f32| {
            let step = decel * dt;
            if speed.abs() <= step {
                0.0
            } else {
                speed - step * speed.signum()
            }
        };
        match self.drive.state() {
            State402::OperationEnabled if self.drive.halt() => {
                let v = ramp(
                    self.ramp_speed_rad_s
                        .unwrap_or(self.cascade.speed_estimate_rad_s()),
                );
                self.ramp_speed_rad_s = Some(v);
                (
                    Stage::Speed,
                    Setpoint {
                        speed_rad_s: v,
                        ..Setpoint::default()
                    },
                )
            }
            State402::OperationEnabled => {
                self.ramp_speed_rad_s = None;
                match self.drive.mode() {
                    OperationMode::CyclicSyncVelocity => {
                        let v = cmd.target_velocity as f32 / counts_per_rad;
                        (
                            Stage::Speed,
                            Setpoint {
                                speed_rad_s: v,
                                ..Setpoint::default()
                            },
                        )
                    }
                    OperationMode::CyclicSyncTorque => {
                        let per_mille = f32::from(cmd.target_torque_per_mille)
                            + f32::from(cmd.torque_offset_per_mille);
                        let i = per_mille / 1000.0 * self.params.motor.rated_current_a;
                        (
                            Stage::Current,
                            Setpoint {
                                current_a: i,
                                ..Setpoint::default()
                            },
                        )
                    }
                    _ => {
                        let target = cmd.target_position;
                        let offset = cmd.velocity_offset as f32;
                        let (lo, hi) = cmd.position_limits;
                        let (p, slope) = match self.segment {
                            // A target written outside the SYNC rhythm (SDO) is a jump.
                            Some(seg) if seg.to == target => seg.at(now),
                            _ => {
                                let since = (now - self.sync_time).as_secs_f32().min(0.1);
                                (f64::from(target) + f64::from(offset * since), 0.0)
                            }
                        };
                        // Round half away from zero without libm (`f64::round` is not in core).
                        let p = (if p >= 0.0 { p + 0.5 } else { p - 0.5 }) as i64;
                        let p = p.clamp(i64::from(lo), i64::from(hi));
                        let v = (slope + offset) / counts_per_rad;
                        (
                            Stage::Position,
                            Setpoint {
                                position_counts: p,
                                speed_rad_s: v,
                                current_a: 0.0,
                            },
                        )
                    }
                }
            }
            State402::QuickStopActive => {
                let v = ramp(
                    self.ramp_speed_rad_s
                        .unwrap_or(self.cascade.speed_estimate_rad_s()),
                );
                self.ramp_speed_rad_s = Some(v);
                if v == 0.0 && self.cascade.speed_estimate_rad_s().abs() < 0.05 * decel * 0.01 + 1.0
                {
                    if self.host_lost {
                        // Ramp done: disable voltage (transition 12).
                        self.drive.handle_controlword(0x0000);
                        self.ramp_speed_rad_s = None;
                        return (Stage::Off, Setpoint::default());
                    }
                    self.drive.quick_stop_done();
                }
                (
                    Stage::Speed,
                    Setpoint {
                        speed_rad_s: v,
                        ..Setpoint::default()
                    },
                )
            }
            State402::FaultReactionActive => {
                let rampable = matches!(self.fault, Some(f) if f.allows_ramp());
                let v = ramp(
                    self.ramp_speed_rad_s
                        .unwrap_or(self.cascade.speed_estimate_rad_s()),
                );
                self.ramp_speed_rad_s = Some(v);
                if !rampable || (v == 0.0 && self.cascade.speed_estimate_rad_s().abs() < 1.0) {
                    self.drive.fault_reaction_done();
                    self.ramp_speed_rad_s = None;
                    return (Stage::Off, Setpoint::default());
                }
                (
                    Stage::Speed,
                    Setpoint {
                        speed_rad_s: v,
                        ..Setpoint::default()
                    },
                )
            }
            _ => {
                self.ramp_speed_rad_s = None;
                (Stage::Off, Setpoint::default())
            }
        }
    }

    fn cascade_speed_ref(&self, stage: Stage, sp: &Setpoint) -> f32 {
        match stage {
            Stage::Speed => sp.speed_rad_s,
            Stage::Position => sp.speed_rad_s,
            _ => 0.0,
        }
    }

    fn actuate(&mut self, stage: Stage, sp: &Setpoint, current_a: f32, supply_v: f32) -> u8 {
        let m = Measurement {
            position_counts: self.position_counts,
            current_a,
            supply_v,
        };
        let out = self.cascade.tick(stage, sp, &m);
        self.board.enable_bridge(stage != Stage::Off);
        self.board
            .set_duty(if stage == Stage::Off { 0.0 } else { out.duty });
        out.saturation
    }

    fn enter_fault(&mut self, now: Instant, fault: Fault) {
        if self.fault.is_some() {
            return;
        }
        self.fault = Some(fault);
        self.drive.fault();
        let code = fault.emcy_code();
        let _ = self.od().write_u16(0x603F, 0, code as u16);
        self.node
            .signal_error(now, code, fault.manufacturer_bytes());
        self.next_timeout = self.node.poll_timeout();
    }

    fn write_actuals(&mut self, m: &Measurement) {
        let counts_per_rad = self.counts_per_rad;
        let rated_a = self.params.motor.rated_current_a.max(1e-6);
        let per_mille = |x: f32| (x * 1000.0).clamp(i16::MIN as f32, i16::MAX as f32) as i16;
        let v = self.cascade.speed_estimate_rad_s() * counts_per_rad;
        let i = per_mille(m.current_a / rated_a);
        let at = self.at;
        let od = self.od();
        // 0x6064 is INTEGER32: the unwrapped position wraps there like on any drive.
        let _ = od.write_i32_at(at.position_actual, m.position_counts as i32);
        let _ = od.write_i32_at(at.velocity_actual, v as i32);
        let _ = od.write_i16_at(at.current_actual, i);
        let _ = od.write_i16_at(at.torque_actual, i); // torque ∝ current: same ‰ of rated
        let _ = od.write_u32_at(at.supply_voltage, (m.supply_v.max(0.0) * 1000.0) as u32);
    }

    fn publish_status(&mut self, now: Instant) {
        self.drive.flags.voltage_enabled = self.fault != Some(Fault::Supply);
        self.drive.flags.oms13 = self.monitor.following_error_active();
        // Bit 12 in the cyclic synchronous modes: the drive follows the command value.
        self.drive.flags.oms12 =
            self.drive.state() == State402::OperationEnabled && !self.drive.halt();
        let sw = self.drive.statusword();
        if Some(sw) != self.last_statusword {
            let mode = self.drive.mode() as i8;
            let at = self.at;
            let _ = self.od().write_u16_at(at.statusword, sw);
            let _ = self.od().write_i8_at(at.mode_display, mode);
            self.last_statusword = Some(sw);
            // Event-driven TPDOs carry actual values too: bring them up to date first.
            let m = self.last_measurement;
            self.write_actuals(&m);
            for n in PdoNum::ALL {
                self.node.trigger_tpdo(now, n);
            }
            self.next_timeout = self.node.poll_timeout();
        }
    }
}
