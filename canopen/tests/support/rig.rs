//! A drive-like slave node on a virtual bus with a master-side SDO client.

use tether_canopen::cob::PdoNum;
use tether_canopen::nmt::{self, NmtCommand, Target};
use tether_canopen::od::{self, Access, DefaultValue, ObjectDesc, ObjectDictionary, Value};
use tether_canopen::pdo::{rpdo_objects, tpdo_objects, MapEntry, RPDO_OBJECTS, TPDO_OBJECTS};
use tether_canopen::sdo::{ObjectAddr, SdoClient, SdoClientEvent};
use tether_canopen::slave::{comm_objects, Event, Identity, SlaveNode, COMM_OBJECTS};
use tether_canopen::{sync, CanMsg, Instant};
use tether_hal::time::Duration;

use super::{node, TestFrame};

pub const NODE: u8 = 3;

pub const CW: u32 = MapEntry::new(0x6040, 0, 16).raw();
pub const SW: u32 = MapEntry::new(0x6041, 0, 16).raw();
pub const POS: u32 = MapEntry::new(0x6064, 0, 32).raw();
pub const VEL: u32 = MapEntry::new(0x606C, 0, 32).raw();
pub const TPOS: u32 = MapEntry::new(0x607A, 0, 32).raw();
pub const TVEL: u32 = MapEntry::new(0x60FF, 0, 32).raw();
pub const TTQ: u32 = MapEntry::new(0x6071, 0, 16).raw();

const COMM: [ObjectDesc; COMM_OBJECTS] = comm_objects(
    0x0002_0192,
    Identity {
        vendor_id: 0x0000_1234,
        product_code: 402,
        revision: 1,
        serial: 7,
    },
    0,
);
const R1: [ObjectDesc; RPDO_OBJECTS] =
    rpdo_objects(PdoNum::P1, DefaultValue::NodeIdPlus(0x200), 1, &[CW, TPOS]);
const R2: [ObjectDesc; RPDO_OBJECTS] =
    rpdo_objects(PdoNum::P2, DefaultValue::NodeIdPlus(0x8000_0300), 255, &[]);
const T1: [ObjectDesc; TPDO_OBJECTS] = tpdo_objects(
    PdoNum::P1,
    DefaultValue::NodeIdPlus(0x180),
    1,
    0,
    0,
    &[SW, POS],
);
const T2: [ObjectDesc; TPDO_OBJECTS] = tpdo_objects(
    PdoNum::P2,
    DefaultValue::NodeIdPlus(0x8000_0280),
    255,
    0,
    0,
    &[],
);
const DRIVE: [ObjectDesc; 10] = [
    ObjectDesc::value(0x6040, "Controlword", Access::Rw, Value::U16(0)).mappable(),
    ObjectDesc::value(0x6041, "Statusword", Access::Ro, Value::U16(0)).mappable(),
    ObjectDesc::value(0x6060, "Modes of operation", Access::Rw, Value::I8(8)),
    ObjectDesc::value(
        0x6061,
        "Modes of operation display",
        Access::Ro,
        Value::I8(8),
    ),
    ObjectDesc::value(0x6064, "Position actual value", Access::Ro, Value::I32(0)).mappable(),
    ObjectDesc::value(0x606C, "Velocity actual value", Access::Ro, Value::I32(0)).mappable(),
    ObjectDesc::value(0x6071, "Target torque", Access::Rw, Value::I16(0)).mappable(),
    ObjectDesc::value(0x607A, "Target position", Access::Rw, Value::I32(0)).mappable(),
    ObjectDesc::value(0x60FF, "Target velocity", Access::Rw, Value::I32(0)).mappable(),
    ObjectDesc::value(
        0x6502,
        "Supported drive modes",
        Access::Ro,
        Value::U32(0x380),
    ),
];
const PDOS_R: [ObjectDesc; 2 * RPDO_OBJECTS] = od::concat(R1, R2);
const PDOS_T: [ObjectDesc; 2 * TPDO_OBJECTS] = od::concat(T1, T2);
const PDOS: [ObjectDesc; 2 * RPDO_OBJECTS + 2 * TPDO_OBJECTS] = od::concat(PDOS_R, PDOS_T);
const COMM_PDOS: [ObjectDesc; COMM_OBJECTS + PDOS.len()] = od::concat(COMM, PDOS);
pub const ENTRIES: usize = COMM_PDOS.len() + DRIVE.len();
pub static DRIVE_OD: [ObjectDesc; ENTRIES] = od::sorted(od::concat(COMM_PDOS, DRIVE));

pub type DriveOd = ObjectDictionary<ENTRIES, 0>;
pub type Node = SlaveNode<ENTRIES, 0>;

pub fn drive_od() -> DriveOd {
    ObjectDictionary::new(&DRIVE_OD, node(NODE)).unwrap()
}

/// One slave, an SDO client for it, and a log of everything the slave sent.
pub struct Rig {
    pub time: Instant,
    pub node: Node,
    pub client: SdoClient,
    /// Frames from the slave, with send time.
    pub sent: Vec<(Instant, CanMsg)>,
    pub events: Vec<Event>,
}

impl Rig {
    /// A booted node (Pre-operational), logs cleared of the boot-up.
    pub fn new() -> Self {
        let mut r = Rig::unbooted();
        r.node.boot(r.time);
        r.drain();
        r.clear();
        r
    }

    pub fn unbooted() -> Self {
        Rig {
            time: Instant::ZERO,
            node: SlaveNode::new(drive_od()),
            client: SdoClient::new(node(NODE)),
            sent: Vec::new(),
            events: Vec::new(),
        }
    }

    /// Collect the node's frames and events; hand SDO responses to the client.
    pub fn drain(&mut self) {
        loop {
            let mut any = false;
            while let Some(f) = self.node.poll_transmit::<TestFrame>() {
                let m = CanMsg::from_frame(&f).unwrap();
                self.sent.push((self.time, m));
                self.client.handle(self.time, &m);
                any = true;
            }
            while let Some(m) = self.client.poll_transmit() {
                self.node
                    .handle_frame(self.time, &m.to_frame::<TestFrame>().unwrap());
                any = true;
            }
            while let Some(e) = self.node.poll_event() {
                self.events.push(e);
            }
            if !any {
                break;
            }
        }
    }

    /// Deliver a master frame to the node.
    pub fn send(&mut self, m: CanMsg) {
        self.node
            .handle_frame(self.time, &m.to_frame::<TestFrame>().unwrap());
        self.drain();
    }

    pub fn nmt(&mut self, c: NmtCommand) {
        self.send(nmt::encode_command(c, Target::Node(node(NODE))));
    }

    pub fn sync(&mut self) {
        self.send(sync::encode(None));
    }

    /// Advance virtual time to `t`, firing every node and client deadline on the way.
    pub fn advance_to(&mut self, t: Instant) {
        loop {
            let next = [self.node.poll_timeout(), self.client.poll_timeout()]
                .into_iter()
                .flatten()
                .min();
            match next {
                Some(d) if d <= t => {
                    self.time = self.time.max(d);
                    self.node.handle_timeout(self.time);
                    self.client.handle_timeout(self.time);
                    self.drain();
                }
                _ => break,
            }
        }
        self.time = t;
    }

    pub fn advance(&mut self, d: Duration) {
        let t = self.time + d;
        self.advance_to(t);
    }

    fn sdo(&mut self) -> SdoClientEvent {
        self.drain();
        loop {
            if let Some(e) = self.client.poll_event() {
                return e;
            }
            let t = self.client.poll_timeout().expect("transfer open");
            self.advance_to(t);
        }
    }

    pub fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> SdoClientEvent {
        self.client
            .write(self.time, ObjectAddr::new(index, sub), data)
            .unwrap();
        self.sdo()
    }

    pub fn write_u32(&mut self, index: u16, sub: u8, v: u32) -> SdoClientEvent {
        self.write(index, sub, &v.to_le_bytes())
    }

    pub fn write_u8(&mut self, index: u16, sub: u8, v: u8) -> SdoClientEvent {
        self.write(index, sub, &[v])
    }

    pub fn read(&mut self, index: u16, sub: u8) -> SdoClientEvent {
        self.client
            .read(self.time, ObjectAddr::new(index, sub))
            .unwrap();
        self.sdo()
    }

    /// Frames sent since the log was last cleared with the given COB-ID.
    pub fn sent_with_id(&self, id: u16) -> Vec<CanMsg> {
        self.sent
            .iter()
            .filter(|(_, m)| m.id() == id)
            .map(|(_, m)| *m)
            .collect()
    }

    pub fn clear(&mut self) {
        self.sent.clear();
        self.events.clear();
    }
}
