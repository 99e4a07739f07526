//! PDO layouts: what each drive maps, written at bring-up, and the host-side view of the
//! same mapping (which bytes of which frame are whose controlword, target or feedback).
//! Both come from one [`NodeLayout`] list, so the host packs exactly what the drives
//! unpack.
//!
//! The bus budget is physics (docs/design.md §4): at 1 Mbit/s classic CAN, SYNC + 6
//! eight-byte TPDOs + 6 RPDOs per node does not fit 1 kHz. [`PdoLayout::Packed`] puts two
//! axes' targets into one RPDO with dummy entries and moves the controlword and status to
//! event-driven PDOs, which fits a 2 ms cycle with margin. [`frame_budget`] says so in
//! numbers a bus-load calculator takes.

use serde::{Deserialize, Serialize};
use tether_canopen::cob::{self, PdoNum};
use tether_canopen::pdo::{Direction, MapEntry};
use tether_canopen::NodeId;
use tether_hal::axis::Mode;

/// How the cyclic data is spread over PDOs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PdoLayout {
    /// For a 2 ms cycle on one classic bus. Per drive: TPDO1 (SYNC) position + velocity
    /// actual; TPDO2 (event, timer) statusword + current + error code; RPDO2 (event)
    /// controlword, sent when it changes. RPDO1 (SYNC) carries the targets of two axes:
    /// nodes a and b share COB-ID 0x200 + a, a maps [target, dummy], b [dummy, target].
    #[default]
    Packed,
    /// CiA 402 habits, one of each per node: RPDO1 (SYNC) controlword + target; TPDO1
    /// statusword + position; TPDO2 velocity + current (both SYNC). Simple, and needs
    /// about 1.5× the bits of `Packed`.
    PerNode,
}

/// What a mapped entry means to the host.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Signal {
    /// 0x6040.
    Controlword,
    /// 0x607A, 0x60FF or 0x6071, by mode.
    Target,
    /// 0x6041.
    Statusword,
    /// 0x6064.
    PositionActual,
    /// 0x606C.
    VelocityActual,
    /// 0x6078.
    CurrentActual,
    /// 0x603F.
    ErrorCode,
}

impl Signal {
    fn of(index: u16) -> Option<Signal> {
        Some(match index {
            0x6040 => Signal::Controlword,
            0x607A | 0x60FF | 0x6071 => Signal::Target,
            0x6041 => Signal::Statusword,
            0x6064 => Signal::PositionActual,
            0x606C => Signal::VelocityActual,
            0x6078 => Signal::CurrentActual,
            0x603F => Signal::ErrorCode,
            _ => return None,
        })
    }

    fn label(self) -> &'static str {
        match self {
            Signal::Controlword => "controlword",
            Signal::Target => "target",
            Signal::Statusword => "statusword",
            Signal::PositionActual => "position",
            Signal::VelocityActual => "velocity",
            Signal::CurrentActual => "current",
            Signal::ErrorCode => "error code",
        }
    }
}

/// One PDO of one drive as bring-up configures it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PdoSetup {
    /// RPDO or TPDO.
    pub dir: Direction,
    /// 1..=4.
    pub num: PdoNum,
    /// 11-bit COB-ID.
    pub cob_id: u16,
    /// False: COB-ID bit 31 set, the PDO is off.
    pub enabled: bool,
    /// 1 (every SYNC) or 255 (event-driven).
    pub transmission_type: u8,
    /// TPDO inhibit time, 100 µs.
    pub inhibit_100us: u16,
    /// TPDO event timer, ms (0: none).
    pub event_timer_ms: u16,
    /// Mapping, in frame order.
    pub entries: Vec<MapEntry>,
}

impl PdoSetup {
    fn off(dir: Direction, num: PdoNum, node: NodeId) -> Self {
        let cob_id = match dir {
            Direction::Rx => cob::rpdo(num, node),
            Direction::Tx => cob::tpdo(num, node),
        };
        PdoSetup {
            dir,
            num,
            cob_id,
            enabled: false,
            transmission_type: 255,
            inhibit_100us: 0,
            event_timer_ms: 0,
            entries: Vec::new(),
        }
    }

    /// Frame length in bytes.
    pub fn len_bytes(&self) -> usize {
        let bits: usize = self.entries.iter().map(|e| usize::from(e.bits)).sum();
        bits.div_ceil(8)
    }

    /// Driven by SYNC.
    pub fn is_synchronous(&self) -> bool {
        self.transmission_type <= 240
    }
}

/// Every PDO of one drive (all four of each direction; unused ones disabled).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NodeLayout {
    /// The drive.
    pub node: NodeId,
    /// RPDO1–4 then TPDO1–4.
    pub pdos: Vec<PdoSetup>,
}

/// Timing a layout needs from the configuration.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LayoutTiming {
    /// Status TPDO event timer, ms.
    pub status_event_timer_ms: u16,
    /// Status TPDO inhibit time, 100 µs.
    pub status_inhibit_100us: u16,
}

const DUMMY_I16: MapEntry = MapEntry::new(0x0003, 0, 16);
const DUMMY_I32: MapEntry = MapEntry::new(0x0004, 0, 32);

fn target_entry(mode: Mode) -> MapEntry {
    match mode {
        Mode::Position => MapEntry::new(0x607A, 0, 32),
        Mode::Velocity => MapEntry::new(0x60FF, 0, 32),
        Mode::Torque => MapEntry::new(0x6071, 0, 16),
    }
}

fn dummy_like(e: MapEntry) -> MapEntry {
    if e.bits == 16 {
        DUMMY_I16
    } else {
        DUMMY_I32
    }
}

const CONTROLWORD: MapEntry = MapEntry::new(0x6040, 0, 16);
const STATUSWORD: MapEntry = MapEntry::new(0x6041, 0, 16);
const POSITION: MapEntry = MapEntry::new(0x6064, 0, 32);
const VELOCITY: MapEntry = MapEntry::new(0x606C, 0, 32);
const CURRENT: MapEntry = MapEntry::new(0x6078, 0, 16);
const ERROR_CODE: MapEntry = MapEntry::new(0x603F, 0, 16);

fn on(dir: Direction, num: PdoNum, cob_id: u16, ttype: u8, entries: Vec<MapEntry>) -> PdoSetup {
    PdoSetup {
        dir,
        num,
        cob_id,
        enabled: true,
        transmission_type: ttype,
        inhibit_100us: 0,
        event_timer_ms: 0,
        entries,
    }
}

impl PdoLayout {
    /// The PDOs of every drive, in axis order.
    pub fn node_layouts(self, mode: Mode, nodes: &[NodeId], t: LayoutTiming) -> Vec<NodeLayout> {
        nodes
            .iter()
            .enumerate()
            .map(|(i, &node)| NodeLayout {
                node,
                pdos: self.node_pdos(mode, nodes, i, t),
            })
            .collect()
    }

    fn node_pdos(self, mode: Mode, nodes: &[NodeId], i: usize, t: LayoutTiming) -> Vec<PdoSetup> {
        use Direction::{Rx, Tx};
        let node = nodes[i];
        let mut pdos: Vec<PdoSetup> = [Rx, Tx]
            .into_iter()
            .flat_map(|d| PdoNum::ALL.map(|n| PdoSetup::off(d, n, node)))
            .collect();
        let target = target_entry(mode);
        match self {
            PdoLayout::Packed => {
                // Pairs (0,1), (2,3), …; the frame belongs to the pair's first node.
                let first = nodes[i & !1];
                let partner = nodes.get(i ^ 1).is_some();
                let entries = match (i % 2, partner) {
                    (_, false) => vec![target],
                    (0, true) => vec![target, dummy_like(target)],
                    _ => vec![dummy_like(target), target],
                };
                pdos[0] = on(Rx, PdoNum::P1, cob::rpdo(PdoNum::P1, first), 1, entries);
                pdos[1] = on(
                    Rx,
                    PdoNum::P2,
                    cob::rpdo(PdoNum::P2, node),
                    255,
                    vec![CONTROLWORD],
                );
                pdos[4] = on(
                    Tx,
                    PdoNum::P1,
                    cob::tpdo(PdoNum::P1, node),
                    1,
                    vec![POSITION, VELOCITY],
                );
                let mut status = on(
                    Tx,
                    PdoNum::P2,
                    cob::tpdo(PdoNum::P2, node),
                    255,
                    vec![STATUSWORD, CURRENT, ERROR_CODE],
                );
                status.event_timer_ms = t.status_event_timer_ms;
                status.inhibit_100us = t.status_inhibit_100us;
                pdos[5] = status;
            }
            PdoLayout::PerNode => {
                pdos[0] = on(
                    Rx,
                    PdoNum::P1,
                    cob::rpdo(PdoNum::P1, node),
                    1,
                    vec![CONTROLWORD, target],
                );
                pdos[4] = on(
                    Tx,
                    PdoNum::P1,
                    cob::tpdo(PdoNum::P1, node),
                    1,
                    vec![STATUSWORD, POSITION],
                );
                pdos[5] = on(
                    Tx,
                    PdoNum::P2,
                    cob::tpdo(PdoNum::P2, node),
                    1,
                    vec![VELOCITY, CURRENT],
                );
            }
        }
        pdos
    }
}

/// A mapped value in a frame, for the host.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Field {
    /// Axis index.
    pub axis: usize,
    /// What it is.
    pub signal: Signal,
    /// First byte.
    pub byte: usize,
    /// Length in bytes (2 or 4).
    pub len: usize,
}

/// A frame the host sends.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct RxFrame {
    pub cob: u16,
    pub len: usize,
    pub fields: Vec<Field>,
    /// Every cycle (SYNC RPDO); otherwise on change (controlword).
    pub cyclic: bool,
}

/// A frame the host receives.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct TxFrame {
    pub cob: u16,
    pub axis: usize,
    pub fields: Vec<Field>,
    /// Sent on every SYNC: the cycle waits for it.
    pub feedback: bool,
}

/// The host side of a layout.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Wiring {
    pub rx: Vec<RxFrame>,
    pub tx: Vec<TxFrame>,
}

fn fields(axis: usize, entries: &[MapEntry]) -> Vec<Field> {
    let mut out = Vec::new();
    let mut bit = 0usize;
    for e in entries {
        let bits = usize::from(e.bits);
        // Every layout here maps whole bytes (8/16/32-bit entries).
        if let Some(signal) = Signal::of(e.index) {
            out.push(Field {
                axis,
                signal,
                byte: bit / 8,
                len: bits / 8,
            });
        }
        bit += bits;
    }
    out
}

impl Wiring {
    /// The host view of `layouts` (axis i is `layouts[i]`).
    pub fn new(layouts: &[NodeLayout]) -> Wiring {
        let mut rx: Vec<RxFrame> = Vec::new();
        let mut tx = Vec::new();
        for (axis, l) in layouts.iter().enumerate() {
            for p in l.pdos.iter().filter(|p| p.enabled) {
                let f = fields(axis, &p.entries);
                match p.dir {
                    Direction::Rx => match rx.iter_mut().find(|r| r.cob == p.cob_id) {
                        Some(r) => {
                            r.len = r.len.max(p.len_bytes());
                            r.fields.extend(f);
                        }
                        None => rx.push(RxFrame {
                            cob: p.cob_id,
                            len: p.len_bytes(),
                            fields: f,
                            cyclic: p.is_synchronous(),
                        }),
                    },
                    Direction::Tx => tx.push(TxFrame {
                        cob: p.cob_id,
                        axis,
                        fields: f,
                        feedback: p.is_synchronous(),
                    }),
                }
            }
        }
        // Cyclic frames first, so targets always precede controlwords in a cycle.
        rx.sort_by_key(|r| (!r.cyclic, r.cob));
        Wiring { rx, tx }
    }
}

/// One kind of frame in a cycle, for a bus-load calculator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameBudget {
    /// What the frames are.
    pub name: String,
    /// Payload bytes.
    pub data_len: usize,
    /// Frames per cycle in steady state (fractions for frames sent every n-th cycle).
    pub per_cycle: f64,
    /// Frames per cycle at worst (event-driven frames at their highest allowed rate).
    pub worst_per_cycle: f64,
}

fn push(out: &mut Vec<FrameBudget>, name: String, data_len: usize, per: f64, worst: f64) {
    match out
        .iter_mut()
        .find(|b| b.name == name && b.data_len == data_len)
    {
        Some(b) => {
            b.per_cycle += per;
            b.worst_per_cycle += worst;
        }
        None => out.push(FrameBudget {
            name,
            data_len,
            per_cycle: per,
            worst_per_cycle: worst,
        }),
    }
}

/// Cycle facts [`frame_budget`] needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BudgetInputs {
    /// SYNC period, s.
    pub period_s: f64,
    /// Controlword refresh, cycles (0: never).
    pub controlword_refresh_cycles: u32,
    /// Host heartbeat period, s.
    pub host_heartbeat_s: f64,
    /// Drive heartbeat period, s.
    pub drive_heartbeat_s: f64,
}

/// The frames of one cycle of `layouts`: SYNC, PDOs, heartbeats (SDO traffic excluded).
pub fn frame_budget(layouts: &[NodeLayout], b: BudgetInputs) -> Vec<FrameBudget> {
    let mut out = Vec::new();
    push(&mut out, "SYNC".into(), 0, 1.0, 1.0);
    let w = Wiring::new(layouts);
    for r in &w.rx {
        let mut signals: Vec<&str> = r.fields.iter().map(|f| f.signal.label()).collect();
        signals.dedup();
        let axes = r.fields.len();
        let per_axes = if axes > 1 && signals.len() == 1 {
            format!(" ({axes} axes per frame)")
        } else {
            String::new()
        };
        let name = format!("RPDO {}{per_axes}", signals.join(", "));
        let (per, worst) = if r.cyclic {
            (1.0, 1.0)
        } else if b.controlword_refresh_cycles > 0 {
            (1.0 / f64::from(b.controlword_refresh_cycles), 1.0)
        } else {
            (0.0, 1.0)
        };
        push(&mut out, name, r.len, per, worst);
    }
    for l in layouts {
        for p in l
            .pdos
            .iter()
            .filter(|p| p.enabled && p.dir == Direction::Tx)
        {
            let labels: Vec<&str> = fields(0, &p.entries)
                .iter()
                .map(|f| f.signal.label())
                .collect();
            let name = format!("TPDO{} {}", p.num.get(), labels.join(", "));
            let (per, worst) = if p.is_synchronous() {
                (1.0, 1.0)
            } else {
                let timer = if p.event_timer_ms > 0 {
                    b.period_s / (f64::from(p.event_timer_ms) * 1e-3)
                } else {
                    0.0
                };
                let worst = if p.inhibit_100us > 0 {
                    (b.period_s / (f64::from(p.inhibit_100us) * 1e-4)).max(timer)
                } else {
                    f64::INFINITY
                };
                (timer, worst)
            };
            push(&mut out, name, p.len_bytes(), per, worst);
        }
    }
    let hb = |s: f64| if s > 0.0 { b.period_s / s } else { 0.0 };
    push(
        &mut out,
        "heartbeat host".into(),
        1,
        hb(b.host_heartbeat_s),
        hb(b.host_heartbeat_s),
    );
    let n = layouts.len() as f64;
    push(
        &mut out,
        "heartbeat drives".into(),
        1,
        n * hb(b.drive_heartbeat_s),
        n * hb(b.drive_heartbeat_s),
    );
    out
}
