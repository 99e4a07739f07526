//! Bring-up: from drives in any state to a configured, Operational, *disabled* rig.
//!
//! 0. with a drive profile ([`super::DriveProfile`]): check the configuration and its PDO
//!    layout against it (mode, SYNC period, heartbeats, PDO limits, mapped objects,
//!    units) before anything is sent;
//! 1. NMT reset communication, wait for every boot-up (or "enter pre-operational" only);
//! 2. on every node, read and check: device type 0x1000 = 0x00020192 (servo drive, or the
//!    profile's), identity 0x1018 (if configured, and the profile's vendor, product codes
//!    and revision range), supported modes 0x6502 ∋ the rig's mode (and every mode of the
//!    profile), each object the profile requires, rated current/torque 0x6075/0x6076 (or
//!    the profile's objects and units: the unit scaling);
//! 3. only when every node passed: write 0x1006 (cycle period; 0x60C2 if the profile says
//!    so), 0x1017 (heartbeat producer), 0x1016:1 (the host's heartbeat, consumed), the PDO
//!    mapping by the CiA 301 procedure (a drive's abort is a profile mismatch naming the
//!    PDO, the entry and the code), 0x607D (soft limits in counts), 0x6060 (mode), and
//!    read back 0x6061;
//! 4. NMT start, and one SYNC whose feedback must come from every node.
//!
//! Nodes work in parallel (one SDO transfer in flight per node), steps in sequence. Every
//! wait has a timeout on tokio's clock (the protocol clock of a lock-step rig does not
//! move during bring-up), and every error names the bus, the node, the step, and what was
//! expected against what was found. Nothing is enabled: call
//! [`Cia402Rig::enable_all`] afterwards.

use tether_canopen::cia402::OperationMode;
use tether_canopen::master::WritePlan;
use tether_canopen::nmt::{NmtCommand, Target};
use tether_canopen::pdo::{Direction, COB_INVALID};
use tether_canopen::sdo::{ObjectAddr, SdoData};
use tether_hal::axis::Mode;
use tether_hal::time::Duration;
use tokio::time::Instant as TokioInstant;

use super::config::RigBusConfig;
use super::core::RigCore;
use super::error::{BringUpError, ConfigError, RigError, Step};
use super::layout::{NodeLayout, PdoSetup};
use super::profile::{DriveProfile, ProfileMismatch, TorqueUnit};
use super::rig::{Cia402Rig, Wake};
use crate::bus::CanBus;
use crate::clock::SharedClock;
use crate::error::BusError;

mod transfers;

/// CiA 402 servo drive (device type 0x1000).
pub const SERVO_DEVICE_TYPE: u32 = 0x0002_0192;

/// One SDO operation of a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Op {
    /// Read an object.
    Read(ObjectAddr),
    /// Write 1–4 bytes (little-endian `value`, `len` bytes).
    Write(ObjectAddr, u32, u8),
}

impl Op {
    fn addr(&self) -> ObjectAddr {
        match *self {
            Op::Read(a) | Op::Write(a, _, _) => a,
        }
    }
}

/// The mode's CiA 402 code.
pub fn operation_mode(mode: Mode) -> OperationMode {
    match mode {
        Mode::Position => OperationMode::CyclicSyncPosition,
        Mode::Velocity => OperationMode::CyclicSyncVelocity,
        Mode::Torque => OperationMode::CyclicSyncTorque,
    }
}

/// The SDO writes that configure one PDO (CiA 301 §7.5.2.35 for a mapped one).
pub(crate) fn pdo_writes(p: &PdoSetup) -> Result<Vec<Op>, ConfigError> {
    let ci = p.dir.comm_index(p.num);
    let cob = u32::from(p.cob_id & 0x7FF);
    if !p.enabled {
        return Ok(vec![Op::Write(
            ObjectAddr::new(ci, 1),
            COB_INVALID | cob,
            4,
        )]);
    }
    let mut plan = WritePlan::new();
    plan.map_pdo(
        p.dir,
        p.num,
        p.cob_id,
        p.transmission_type,
        &p.entries,
        false,
    )
    .map_err(|e| ConfigError {
        bus: String::new(),
        field: "layout".into(),
        why: e.to_string(),
    })?;
    let mut ops: Vec<Op> = (0..plan.len())
        .filter_map(|k| plan.get(k))
        .map(|w| Op::Write(w.addr, w.value, w.len))
        .collect();
    if p.dir == Direction::Tx {
        // Inhibit time may change only while the PDO is disabled, i.e. here.
        ops.push(Op::Write(ObjectAddr::new(ci, 3), p.inhibit_100us.into(), 2));
        ops.push(Op::Write(
            ObjectAddr::new(ci, 5),
            p.event_timer_ms.into(),
            2,
        ));
    }
    ops.push(Op::Write(ObjectAddr::new(ci, 1), cob, 4));
    Ok(ops)
}

/// The mapping writes of one node, every PDO.
pub(crate) fn layout_writes(l: &NodeLayout) -> Result<Vec<Op>, ConfigError> {
    let mut ops = Vec::new();
    for p in &l.pdos {
        ops.extend(pdo_writes(p)?);
    }
    Ok(ops)
}

/// Drop the writes a profile's drive has no object for: PDOs beyond its count (disabled
/// ones; [`DriveProfile::check_rig`] refused enabled ones) and the TPDO event timer (zero
/// here, for the same reason).
fn fit_to_profile(mut ops: Vec<Op>, p: &DriveProfile) -> Vec<Op> {
    ops.retain(|op| !matches!(op, Op::Write(a, _, _) if !p.has_pdo_object(*a)));
    ops
}

struct Session<'r, B: CanBus> {
    rig: &'r mut Cia402Rig<B>,
    /// The operation whose SDO transfer failed last (axis, op), for error messages.
    failed: Option<(usize, Op)>,
}

fn u32_of(d: &SdoData) -> u32 {
    d.as_u32().unwrap_or(0)
}

impl<B: CanBus> Session<'_, B> {
    fn bus(&self) -> String {
        self.rig.name().to_string()
    }

    fn node(&self, axis: usize) -> u8 {
        self.rig.core.axes()[axis].node().raw()
    }

    fn bus_err(&self, step: Step, source: BusError) -> BringUpError {
        BringUpError::Bus {
            bus: self.bus(),
            step,
            source,
        }
    }

    fn profiled(&self, step: Step, m: ProfileMismatch) -> BringUpError {
        match &self.rig.config().profile {
            Some(p) => BringUpError::from_profile(&self.bus(), p, step, m),
            // Only profile checks make mismatches; without a profile there are none.
            None => BringUpError::Mismatch {
                bus: self.bus(),
                node: m.node.unwrap_or(0),
                step,
                expected: m.expected,
                found: m.found,
            },
        }
    }

    fn mismatch(&self, axis: usize, step: Step, expected: String, found: String) -> BringUpError {
        BringUpError::Mismatch {
            bus: self.bus(),
            node: self.node(axis),
            step,
            expected,
            found,
        }
    }

    /// Wait for one frame or `until`, and feed it.
    async fn pump(&mut self, step: Step, until: TokioInstant) -> Result<bool, BringUpError> {
        let now = self.rig.protocol_now();
        self.rig.flush().await.map_err(|e| self.bus_err(step, e))?;
        match self.rig.recv_until(until).await {
            Ok(Wake::Frame(rx)) => {
                self.rig.feed(now, &rx);
                Ok(true)
            }
            Ok(Wake::Timeout) => Ok(false),
            Err(e) => Err(self.bus_err(step, e)),
        }
    }

    /// Read one object from every node.
    async fn read_all(
        &mut self,
        step: Step,
        index: u16,
        sub: u8,
    ) -> Result<Vec<SdoData>, BringUpError> {
        let n = self.rig.core.axes().len();
        let ops = vec![vec![Op::Read(ObjectAddr::new(index, sub))]; n];
        let r = self.run(step, ops).await?;
        Ok(r.into_iter()
            .map(|v| v.first().copied().unwrap_or(SdoData::new(&[])))
            .collect())
    }

    async fn reset(&mut self) -> Result<(), BringUpError> {
        let step = Step::ResetCommunication;
        let opts = self.rig.config().bring_up;
        if !opts.reset_communication {
            self.rig
                .core
                .master_mut()
                .nmt(NmtCommand::EnterPreOperational, Target::All);
            self.rig.core.handle_timeout(self.rig.now());
            let until = TokioInstant::now();
            self.pump(step, until).await?;
            return Ok(());
        }
        self.rig.core.clear_boot_seen();
        self.rig
            .core
            .master_mut()
            .nmt(NmtCommand::ResetCommunication, Target::All);
        let now = self.rig.protocol_now();
        self.rig.core.handle_timeout(now);
        let waited = Duration::from_millis(opts.boot_timeout_ms.into());
        let mut until = TokioInstant::now() + waited;
        let n = self.rig.core.axes().len();
        let mut retries = 0u8;
        loop {
            if (0..n).all(|i| self.rig.core.boot_seen(i)) {
                return Ok(());
            }
            if self.pump(step, until).await? {
                continue;
            }
            let silent: Vec<usize> = (0..n).filter(|&i| !self.rig.core.boot_seen(i)).collect();
            if retries >= opts.nmt_retries {
                return Err(BringUpError::Silent {
                    bus: self.bus(),
                    step,
                    nodes: silent.iter().map(|&i| self.node(i)).collect(),
                    waited_ms: waited.as_millis() as u64,
                    retries,
                });
            }
            // The command or the boot-up was lost: reset those nodes again. Nothing is
            // configured yet, so a second reset undoes nothing.
            retries += 1;
            self.rig.stats_mut().nmt_retries += 1;
            tracing::warn!(bus = %self.bus(), ?silent, "no boot-up heard: NMT reset sent again");
            for i in silent {
                let node = self.rig.core.axes()[i].node();
                self.rig
                    .core
                    .master_mut()
                    .nmt(NmtCommand::ResetCommunication, Target::Node(node));
            }
            let now = self.rig.protocol_now();
            self.rig.core.handle_timeout(now);
            until = TokioInstant::now() + waited;
        }
    }

    async fn check(&mut self) -> Result<(), BringUpError> {
        let cfg: RigBusConfig = self.rig.config().clone();
        let profile = cfg.profile.as_ref();
        let n = cfg.axes.len();
        let found = self.read_all(Step::DeviceType, 0x1000, 0).await?;
        for (i, d) in found.iter().enumerate() {
            if let Some(p) = profile {
                p.check_device_type(self.node(i), u32_of(d))
                    .map_err(|m| self.profiled(Step::DeviceType, m))?;
            } else if u32_of(d) != SERVO_DEVICE_TYPE {
                return Err(self.mismatch(
                    i,
                    Step::DeviceType,
                    format!("0x{SERVO_DEVICE_TYPE:08X} (CiA 402 servo drive)"),
                    format!("0x{:08X}", u32_of(d)),
                ));
            }
        }
        if cfg.identity.is_some() || profile.is_some() {
            let vendors = self.read_all(Step::Identity, 0x1018, 1).await?;
            let products = self.read_all(Step::Identity, 0x1018, 2).await?;
            let revisions = match profile {
                Some(p) if p.bounds_revision() => {
                    Some(self.read_all(Step::Identity, 0x1018, 3).await?)
                }
                _ => None,
            };
            for i in 0..n {
                let (v, p) = (u32_of(&vendors[i]), u32_of(&products[i]));
                if let Some(id) = cfg.identity {
                    if (v, p) != (id.vendor_id, id.product_code) {
                        return Err(self.mismatch(
                            i,
                            Step::Identity,
                            format!(
                                "vendor id 0x{:08X}, product code 0x{:08X}",
                                id.vendor_id, id.product_code
                            ),
                            format!("vendor id 0x{v:08X}, product code 0x{p:08X}"),
                        ));
                    }
                }
                if let Some(prof) = profile {
                    let r = revisions.as_ref().map(|r| u32_of(&r[i]));
                    prof.check_identity(self.node(i), v, p, r)
                        .map_err(|m| self.profiled(Step::Identity, m))?;
                }
            }
        }
        let mode = operation_mode(cfg.mode);
        let supported = self.read_all(Step::SupportedModes, 0x6502, 0).await?;
        for (i, d) in supported.iter().enumerate() {
            if u32_of(d) & mode.supported_bit() == 0 {
                return Err(self.mismatch(
                    i,
                    Step::SupportedModes,
                    format!("{mode:?} (bit 0x{:X})", mode.supported_bit()),
                    format!("supported modes 0x{:08X}", u32_of(d)),
                ));
            }
            if let Some(p) = profile {
                p.check_supported_modes(self.node(i), u32_of(d))
                    .map_err(|m| self.profiled(Step::SupportedModes, m))?;
            }
        }
        if let Some(p) = profile {
            // What the steps above read already needs no second read.
            let mut seen = vec![(0x1000, 0), (0x1018, 1), (0x1018, 2), (0x6502, 0)];
            if p.bounds_revision() {
                seen.push((0x1018, 3));
            }
            let reads: Vec<Op> = p
                .objects
                .required
                .iter()
                .filter(|o| !seen.contains(&(o.0.index, o.0.sub)))
                .map(|o| Op::Read(o.0))
                .collect();
            if let Err(e) = self.run(Step::RequiredObjects, vec![reads; n]).await {
                return Err(match &e {
                    BringUpError::Sdo {
                        node,
                        addr,
                        failure,
                        ..
                    } => match p.missing_object(*node, *addr, failure) {
                        Some(m) => self.profiled(Step::RequiredObjects, m),
                        None => e,
                    },
                    _ => e,
                });
            }
        }
        let (cur, tq) = match profile {
            Some(p) => (
                p.units.rated_current_object.0,
                p.units.rated_torque_object.0,
            ),
            None => (ObjectAddr::new(0x6075, 0), ObjectAddr::new(0x6076, 0)),
        };
        let currents = self.read_all(Step::RatedValues, cur.index, cur.sub).await?;
        let torques = self.read_all(Step::RatedValues, tq.index, tq.sub).await?;
        for (i, (c, t)) in currents.iter().zip(&torques).enumerate() {
            let (c, raw) = (u32_of(c), u32_of(t));
            let t = match profile {
                Some(p) => p
                    .rated_torque_mnm(self.node(i), raw)
                    .map_err(|m| self.profiled(Step::RatedValues, m))?,
                None => raw,
            };
            if c == 0 || t == 0 {
                let unit = match profile.map(|p| p.units.rated_torque) {
                    Some(TorqueUnit::MicroNewtonMetre) => "µN·m",
                    _ => "mN·m",
                };
                return Err(self.mismatch(
                    i,
                    Step::RatedValues,
                    format!("non-zero rated current ({cur}) and torque ({tq})"),
                    format!("{c} mA, {raw} {unit}"),
                ));
            }
            self.rig.core.set_rating(i, c, t);
        }
        Ok(())
    }

    async fn configure(&mut self) -> Result<(), BringUpError> {
        let cfg: RigBusConfig = self.rig.config().clone();
        let hb = cfg.heartbeat;
        let host = (u32::from(hb.host_node_id) << 16) | u32::from(hb.host_timeout_ms);
        let mut comm: Vec<Op> = match &cfg.profile {
            Some(p) => p
                .cycle_period_writes(cfg.cycle_period_us)
                .into_iter()
                .map(|(a, v, len)| Op::Write(a, v, len))
                .collect(),
            None => vec![Op::Write(
                ObjectAddr::new(0x1006, 0),
                cfg.cycle_period_us,
                4,
            )],
        };
        comm.push(Op::Write(
            ObjectAddr::new(0x1017, 0),
            hb.drive_period_ms.into(),
            2,
        ));
        comm.push(Op::Write(ObjectAddr::new(0x1016, 1), host, 4));
        let n = cfg.axes.len();
        self.run(Step::Communication, vec![comm; n]).await?;
        let mut maps = Vec::with_capacity(n);
        for l in self.rig.core.layouts() {
            let ops = layout_writes(l).map_err(|mut e| {
                e.bus = cfg.name.clone();
                e
            })?;
            maps.push(match &cfg.profile {
                Some(p) => fit_to_profile(ops, p),
                None => ops,
            });
        }
        if let Err(e) = self.run(Step::PdoMapping, maps).await {
            // With a profile, a drive refusing its mapping is a profile mismatch.
            let refused = match (&e, &cfg.profile, self.failed) {
                (
                    BringUpError::Sdo { node, failure, .. },
                    Some(_),
                    Some((_, Op::Write(addr, value, _))),
                ) => DriveProfile::mapping_refused(*node, addr, value, failure),
                _ => None,
            };
            return Err(match refused {
                Some(m) => self.profiled(Step::PdoMapping, m),
                None => e,
            });
        }
        if cfg.bring_up.write_position_limits {
            let mut ops = Vec::with_capacity(n);
            for (i, a) in self.rig.core.axes().iter().enumerate() {
                let l = a.config().soft_limits;
                let (lo, hi) =
                    a.scaling()
                        .limits_counts(l.min, l.max)
                        .map_err(|_| ConfigError {
                            bus: cfg.name.clone(),
                            field: format!("axes[{i}].soft_limits"),
                            why: "the limits do not fit the drive's 32-bit position".into(),
                        })?;
                ops.push(vec![
                    Op::Write(ObjectAddr::new(0x607D, 1), lo as u32, 4),
                    Op::Write(ObjectAddr::new(0x607D, 2), hi as u32, 4),
                ]);
            }
            self.run(Step::PositionLimits, ops).await?;
        }
        let mode = operation_mode(cfg.mode) as i8;
        let ops = vec![
            vec![
                Op::Write(ObjectAddr::new(0x6060, 0), u32::from(mode as u8), 1),
                Op::Read(ObjectAddr::new(0x6061, 0)),
            ];
            n
        ];
        let shown = self.run(Step::Mode, ops).await?;
        for (i, r) in shown.iter().enumerate() {
            let got = r
                .first()
                .map(|d| d.as_slice().first().copied().unwrap_or(0) as i8);
            if got != Some(mode) {
                return Err(self.mismatch(
                    i,
                    Step::Mode,
                    format!("modes of operation display {mode}"),
                    format!("{got:?}"),
                ));
            }
        }
        Ok(())
    }

    async fn start(&mut self) -> Result<(), BringUpError> {
        self.rig
            .core
            .master_mut()
            .nmt(NmtCommand::Start, Target::All);
        let now = self.rig.protocol_now();
        self.rig.core.handle_timeout(now);
        let max_retries = self.rig.config().bring_up.nmt_retries;
        // The first cycles prove every node is Operational: only then do TPDOs flow.
        let mut missing = u64::MAX;
        let mut retries = 0u8;
        loop {
            for _ in 0..3 {
                match self.rig.run_cycle().await {
                    Ok(r) => missing &= r.missing_feedback,
                    Err(RigError::Bus { source, .. }) => {
                        return Err(self.bus_err(Step::Start, source))
                    }
                    Err(RigError::Stalled { waited_ms, .. }) => {
                        let nodes = (0..self.rig.core.axes().len())
                            .map(|i| self.node(i))
                            .collect();
                        return Err(BringUpError::Silent {
                            bus: self.bus(),
                            step: Step::Start,
                            nodes,
                            waited_ms,
                            retries,
                        });
                    }
                    Err(e) => {
                        return Err(self.mismatch(
                            0,
                            Step::Start,
                            "a first cycle".into(),
                            e.to_string(),
                        ))
                    }
                }
                if missing == 0 {
                    return Ok(());
                }
            }
            if retries >= max_retries {
                break;
            }
            // A node that never answered may have lost its NMT start: send it again (an
            // Operational node ignores it).
            retries += 1;
            self.rig.stats_mut().nmt_retries += 1;
            for i in (0..self.rig.core.axes().len()).filter(|i| missing & (1 << i) != 0) {
                let node = self.rig.core.axes()[i].node();
                self.rig
                    .core
                    .master_mut()
                    .nmt(NmtCommand::Start, Target::Node(node));
            }
            let now = self.rig.protocol_now();
            self.rig.core.handle_timeout(now);
        }
        let i = missing.trailing_zeros() as usize;
        let cycles = 3 * (u32::from(retries) + 1);
        Err(self.mismatch(
            i,
            Step::Start,
            "cyclic feedback (TPDOs) after NMT start".into(),
            format!(
                "none in {cycles} cycles (NMT start sent {} times)",
                retries + 1
            ),
        ))
    }
}

/// Bring a rig bus up: check every drive, configure it, start it; nothing is enabled.
///
/// `clock` is the protocol clock of a real-time rig (and the origin of a lock-step rig's
/// virtual time).
pub async fn bring_up<B: CanBus>(
    bus: B,
    config: RigBusConfig,
    clock: SharedClock,
) -> Result<Cia402Rig<B>, BringUpError> {
    let core = RigCore::new(config)?;
    if let Some(p) = &core.config().profile {
        p.check_rig(core.config(), core.layouts()).map_err(|m| {
            BringUpError::from_profile(&core.config().name, p, Step::ProfileCheck, m)
        })?;
    }
    let name = core.config().name.clone();
    let mut rig = Cia402Rig::new(bus, core, clock);
    tracing::info!(rig = %name, bus = %rig.bus().name(), "bring-up: reset communication");
    let mut s = Session {
        rig: &mut rig,
        failed: None,
    };
    let logged = |r: Result<(), BringUpError>| {
        if let Err(e) = &r {
            tracing::error!(rig = %name, "bring-up failed: {e}");
        }
        r
    };
    logged(s.reset().await)?;
    tracing::info!(rig = %name, "bring-up: identity, device type, required objects");
    logged(s.check().await)?;
    tracing::info!(rig = %name, "bring-up: PDO mapping, mode, cycle period");
    logged(s.configure().await)?;
    tracing::info!(rig = %name, "bring-up: NMT start, first feedback");
    logged(s.start().await)?;
    rig.core.start_running();
    tracing::info!(rig = %name, "bring-up: done, every drive validated (none enabled)");
    Ok(rig)
}
