//! PDO mapping through SDO (0x1400–0x1403, 0x1600–0x1603, 0x1800–0x1803, 0x1A00–0x1A03)
//! on a slave over the drive's dictionary, then PDO traffic: RPDOs, SYNC, event timers.
//!
//! Invariants: every SDO write is answered validly; no mapping write succeeds in
//! Operational or while its PDO is valid; the node's cached configuration always equals
//! what the dictionary says; an active PDO's mapping is always consistent (entries
//! mappable, ≤ 64 bits); an applied RPDO stores exactly the bits a reference unpacker
//! reads from the frame; every TPDO carries the dictionary's values by a reference packer,
//! in `len_bytes` bytes.

use crate::{check_sdo_response, drive_node, ref_get_bits, Bytes, NODE};
use tether_canopen::cob::PdoNum;
use tether_canopen::nmt::NmtState;
use tether_canopen::od::{DataType, ObjectDesc, Value};
use tether_canopen::pdo::{self, Direction, MapEntry, PdoConfig, PdoObject};
use tether_canopen::slave::{Event, SlaveNode};
use tether_canopen::{sync, CanMsg, Instant};
use tether_firmware_sim::drive::objects::ENTRIES;
use tether_hal::time::Duration;

type Node = SlaveNode<ENTRIES, 0>;

const RX: u16 = 0x600 + NODE as u16;
const TX: u16 = 0x580 + NODE as u16;
const BASES: [u16; 4] = [0x1400, 0x1600, 0x1800, 0x1A00];

fn mappable(node: &Node) -> Vec<&'static ObjectDesc> {
    node.od()
        .descriptors()
        .iter()
        .filter(|d| d.pdo_mappable && d.data_type.is_scalar())
        .collect()
}

fn all_configs() -> Vec<(Direction, PdoNum)> {
    let mut v = Vec::new();
    for dir in [Direction::Rx, Direction::Tx] {
        for n in PdoNum::ALL {
            v.push((dir, n));
        }
    }
    v
}

/// The cache equals the dictionary, and active mappings are consistent.
fn check_configs(node: &Node) {
    for (dir, n) in all_configs() {
        let from_od = pdo::read_config(node.od(), dir, n).ok();
        assert_eq!(
            node.pdo_config(dir, n),
            from_od,
            "cached {dir:?}{n:?} differs from the OD"
        );
        if let Some(cfg) = from_od.filter(|c| c.valid) {
            assert!(
                cfg.bits() <= 64,
                "valid {dir:?}{n:?} maps {} bits",
                cfg.bits()
            );
            for e in cfg.mapped() {
                assert_eq!(
                    pdo::check_entry(node.od(), dir, *e),
                    Ok(()),
                    "valid {dir:?}{n:?} maps {e:?}"
                );
            }
        }
    }
}

fn mask(bits: u8) -> u32 {
    if bits >= 32 {
        u32::MAX
    } else {
        (1u32 << bits) - 1
    }
}

/// A TPDO frame carries the dictionary's values.
fn check_tpdo(node: &Node, cfg: &PdoConfig, m: &CanMsg) {
    assert_eq!(m.len(), cfg.len_bytes(), "TPDO{} length", cfg.num.get());
    let mut pos = 0usize;
    for e in cfg.mapped() {
        let got = ref_get_bits(m.data(), pos, e.bits.into()) as u32;
        let want = if DataType::dummy(e.index).is_some() {
            0
        } else {
            node.od().raw(e.index, e.sub).expect("mapped object exists") & mask(e.bits)
        };
        assert_eq!(got, want, "TPDO{} entry {e:?} at bit {pos}", cfg.num.get());
        pos += usize::from(e.bits);
    }
}

/// The values applying `data` through `cfg` must leave, entry by entry.
fn rpdo_expect(node: &Node, cfg: &PdoConfig, data: &[u8], into: &mut Vec<((u16, u8), u32)>) {
    let mut pos = 0usize;
    for e in cfg.mapped() {
        if DataType::dummy(e.index).is_none() {
            let ty = node.od().desc(e.index, e.sub).expect("mapped").data_type;
            let raw = ref_get_bits(data, pos, e.bits.into()) as u32;
            let v = Value::from_raw(ty, raw).expect("scalar").to_raw();
            into.retain(|(k, _)| *k != (e.index, e.sub));
            into.push(((e.index, e.sub), v));
        }
        pos += usize::from(e.bits);
    }
}

struct Run {
    node: Node,
    now: Instant,
    /// Last RPDO frame received per RPDO (the latch of a synchronous one).
    rx_last: [Option<CanMsg>; 4],
}

impl Run {
    fn drain(&mut self) -> (Vec<CanMsg>, Vec<Event>) {
        let out = std::iter::from_fn(|| self.node.poll_transmit_msg()).collect();
        let ev = std::iter::from_fn(|| self.node.poll_event()).collect();
        (out, ev)
    }

    /// Check frames and RPDO events of one input.
    fn after(&mut self, out: &[CanMsg], events: &[Event]) {
        let mut expect = Vec::new();
        for e in events {
            match e {
                Event::RpdoApplied { pdo } => {
                    let cfg = self.node.pdo_config(Direction::Rx, *pdo).expect("applied");
                    let m = self.rx_last[pdo.index()].expect("applied a frame never received");
                    rpdo_expect(&self.node, &cfg, m.data(), &mut expect);
                }
                Event::ResetNode | Event::ResetCommunication => self.rx_last = [None; 4],
                _ => {}
            }
        }
        for ((index, sub), v) in expect {
            assert_eq!(
                self.node.od().raw(index, sub),
                Ok(v),
                "RPDO into 0x{index:04X}:{sub}"
            );
        }
        let emcy = 0x080 + u16::from(NODE);
        let tx: Vec<PdoConfig> = PdoNum::ALL
            .iter()
            .filter_map(|n| self.node.pdo_config(Direction::Tx, *n))
            .filter(|c| c.active())
            .collect();
        for m in out {
            let owners: Vec<&PdoConfig> = tx.iter().filter(|c| c.cob_id == m.id()).collect();
            if owners.len() == 1 && m.id() != emcy && m.id() & 0x780 != 0x700 {
                check_tpdo(&self.node, owners[0], m);
            }
            if m.id() == TX {
                panic!("SDO response {m:?} outside an SDO request");
            }
        }
        check_configs(&self.node);
    }

    fn sdo_write(&mut self, index: u16, sub: u8, value: u32, len: usize) {
        let state = self.node.nmt_state();
        let before = pdo::read_config(self.node.od(), dir_of(index), num_of(index)).ok();
        let mut d = [0u8; 8];
        d[0] = 0x23 | (((4 - len) as u8) << 2);
        d[1..3].copy_from_slice(&index.to_le_bytes());
        d[3] = sub;
        d[4..8].copy_from_slice(&value.to_le_bytes());
        let m = CanMsg::new(RX, &d).expect("8 bytes");
        self.node.handle_msg(self.now, &m);
        let (out, events) = self.drain();
        let rs: Vec<&CanMsg> = out.iter().filter(|m| m.id() == TX).collect();
        if !state.allows_sdo() {
            // Stopped (an RPDO id the fuzzer moved to 0x000 can carry an NMT stop).
            assert!(rs.is_empty(), "SDO answered in {state:?}");
            return;
        }
        assert_eq!(
            rs.len(),
            1,
            "write 0x{index:04X}:{sub}: {} responses",
            rs.len()
        );
        if let Err(e) = check_sdo_response(&d, rs[0], TX) {
            panic!("write 0x{index:04X}:{sub} = 0x{value:08X}: {e}");
        }
        let ok = rs[0].padded()[0] == 0x60;
        if ok {
            if let Some(PdoObject::Map(..)) = PdoObject::of(index) {
                assert_ne!(
                    state,
                    NmtState::Operational,
                    "mapping written in Operational"
                );
                assert!(
                    !before.is_some_and(|c| c.valid),
                    "mapping of a valid PDO written"
                );
            }
            let mut back = [0u8; 4];
            let n = self
                .node
                .od()
                .sdo_read(index, sub, &mut back)
                .expect("written, readable");
            // A TPDO COB-ID keeps bit 30 ("no RTR allowed") set: the node answers no remote
            // frames, so the bit is read-only 1 (the slave's `keep_no_rtr`).
            let expected = match PdoObject::of(index) {
                Some(PdoObject::Comm(Direction::Tx, _)) if sub == 1 => value | pdo::COB_NO_RTR,
                _ => value,
            };
            assert_eq!(
                back[..n],
                expected.to_le_bytes()[..len],
                "0x{index:04X}:{sub} reads back"
            );
        }
        let rest: Vec<CanMsg> = out.into_iter().filter(|m| m.id() != TX).collect();
        self.after(&rest, &events);
    }
}

fn dir_of(index: u16) -> Direction {
    if index < 0x1800 {
        Direction::Rx
    } else {
        Direction::Tx
    }
}

fn num_of(index: u16) -> PdoNum {
    PdoNum::new((index & 3) as u8 + 1).expect("1..=4")
}

/// One fuzz input through the target (panics on a broken invariant).
pub fn run(data: &[u8]) {
    let node = drive_node();
    let objs = mappable(&node);
    let mut run = Run {
        node,
        now: Instant::ZERO,
        rx_last: [None; 4],
    };
    check_configs(&run.node);
    let mut b = Bytes::new(data);
    while !b.is_empty() {
        let op = b.u8();
        match op {
            0x00..=0x3F => {
                let sel = b.u8();
                let sub_raw = b.u8();
                let kind = b.u8();
                let v = b.u32();
                let index = BASES[usize::from(sel & 3)] + u16::from((sel >> 2) & 3);
                let sub = if sel & 0x80 != 0 {
                    sub_raw
                } else {
                    sub_raw % 9
                };
                let is_map = index & 0x0200 != 0;
                let value = if is_map && sub >= 1 && kind & 1 != 0 {
                    // A plausible entry: a mappable object at its size, or a dummy.
                    if kind & 2 != 0 {
                        let ty = (v % 7) as u16 + 1;
                        let bits = [8, 8, 16, 32, 8, 16, 32][usize::from(ty - 1)];
                        MapEntry::new(ty, 0, bits).raw()
                    } else {
                        let d = objs[(v as usize) % objs.len()];
                        let bits = d.data_type.size().unwrap_or(4) as u8 * 8;
                        MapEntry::new(d.index, d.sub, bits).raw()
                    }
                } else if !is_map && sub == 1 && kind & 1 != 0 {
                    // A COB-ID: valid or not, default-like id.
                    let base = [0x200, 0x300, 0x400, 0x500, 0x180, 0x280, 0x380, 0x480]
                        [usize::from(sel & 3) + if index >= 0x1800 { 4 } else { 0 }];
                    (v & 0x8000_0000) | (base + (v >> 8 & 0x7F))
                } else {
                    v
                };
                let len = run
                    .node
                    .od()
                    .desc(index, sub)
                    .ok()
                    .and_then(|d| d.data_type.size())
                    .unwrap_or(4)
                    .min(4);
                let len = if kind & 0x80 != 0 {
                    usize::from(kind & 3) + 1
                } else {
                    len
                };
                run.sdo_write(index, sub, value, len);
            }
            0x40..=0x5F => {
                let cmd = if op < 0x50 { 0x01 } else { 0x80 };
                let m = CanMsg::new(0, &[cmd, NODE]).expect("2 bytes");
                run.node.handle_msg(run.now, &m);
                let (out, ev) = run.drain();
                run.after(&out, &ev);
            }
            0x60..=0x9F => {
                let which = usize::from(op & 3);
                let n = usize::from(b.u8() % 9);
                let d: [u8; 8] = b.array();
                let pn = PdoNum::new(which as u8 + 1).expect("1..=4");
                let cob = run
                    .node
                    .pdo_config(Direction::Rx, pn)
                    .map_or(0x200 + u16::from(NODE), |c| c.cob_id);
                // A disabled RPDO may keep any id, the SDO server's too: that would be
                // an SDO request, which this target checks elsewhere.
                let cob = if cob == RX {
                    0x200 + u16::from(NODE)
                } else {
                    cob
                };
                let m = CanMsg::new(cob, &d[..n]).expect("≤ 8 bytes");
                // Every RPDO listening on this id latches or applies it, unless it is too
                // short for the mapping or the SYNC consumer takes it first.
                let sync_cob = run.node.od().read_u32(0x1005, 0).unwrap_or(0x80) & 0x7FF;
                let is_sync = u32::from(cob) == sync_cob && n <= 1;
                for k in PdoNum::ALL {
                    if run
                        .node
                        .pdo_config(Direction::Rx, k)
                        .is_some_and(|c| c.active() && c.cob_id == cob && n >= c.len_bytes())
                        && run.node.nmt_state() == NmtState::Operational
                        && !is_sync
                    {
                        run.rx_last[k.index()] = Some(m);
                    }
                }
                run.node.handle_msg(run.now, &m);
                let (out, ev) = run.drain();
                run.after(&out, &ev);
            }
            0xA0..=0xBF => {
                let m = sync::encode((op & 1 != 0).then_some(op));
                run.node.handle_msg(run.now, &m);
                let (out, ev) = run.drain();
                run.after(&out, &ev);
            }
            0xC0..=0xDF => {
                let k = usize::from(b.u8());
                let raw = b.u32();
                let d = objs[k % objs.len()];
                let _ = run.node.od_mut().set_raw(d.index, d.sub, raw);
            }
            0xE0..=0xEF => {
                run.now += Duration::from_micros(u64::from(b.u32() % 5_000_000));
                run.node.handle_timeout(run.now);
                let (out, ev) = run.drain();
                run.after(&out, &ev);
            }
            0xF0..=0xFF => {
                let n = PdoNum::new((op & 3) + 1).expect("1..=4");
                run.node.trigger_tpdo(run.now, n);
                let (out, ev) = run.drain();
                run.after(&out, &ev);
            }
        }
    }
}
