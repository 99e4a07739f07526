//! Hot paths of a drive at a 1 kHz SYNC: one RPDO + SYNC (apply it, sample two TPDOs) on a
//! slave with a realistic object dictionary; an expedited SDO request; PDO packing.
#![allow(missing_docs)] // criterion_group! generates an undocumented pub fn

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use tether_canopen::cob::PdoNum;
use tether_canopen::nmt::{self, NmtCommand, Target};
use tether_canopen::od::{self, Access, DefaultValue, ObjectDesc, ObjectDictionary, Value};
use tether_canopen::pdo::{self, rpdo_objects, tpdo_objects, Direction, MapEntry};
use tether_canopen::pdo::{RPDO_OBJECTS, TPDO_OBJECTS};
use tether_canopen::sdo::SdoServer;
use tether_canopen::slave::{comm_objects, Identity, SlaveNode, COMM_OBJECTS};
use tether_canopen::{sync, CanMsg, Instant, NodeId};

const CW: u32 = MapEntry::new(0x6040, 0, 16).raw();
const SW: u32 = MapEntry::new(0x6041, 0, 16).raw();
const POS: u32 = MapEntry::new(0x6064, 0, 32).raw();
const VEL: u32 = MapEntry::new(0x606C, 0, 32).raw();
const TPOS: u32 = MapEntry::new(0x607A, 0, 32).raw();
const TQ: u32 = MapEntry::new(0x6077, 0, 16).raw();

const COMM: [ObjectDesc; COMM_OBJECTS] = comm_objects(
    0x0002_0192,
    Identity {
        vendor_id: 1,
        product_code: 2,
        revision: 3,
        serial: 4,
    },
    0,
);
const R1: [ObjectDesc; RPDO_OBJECTS] =
    rpdo_objects(PdoNum::P1, DefaultValue::NodeIdPlus(0x200), 1, &[CW, TPOS]);
const T1: [ObjectDesc; TPDO_OBJECTS] = tpdo_objects(
    PdoNum::P1,
    DefaultValue::NodeIdPlus(0x180),
    1,
    0,
    0,
    &[SW, POS, TQ],
);
const T2: [ObjectDesc; TPDO_OBJECTS] =
    tpdo_objects(PdoNum::P2, DefaultValue::NodeIdPlus(0x280), 1, 0, 0, &[VEL]);
const DRIVE: [ObjectDesc; 9] = [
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
    ObjectDesc::value(0x6077, "Torque actual value", Access::Ro, Value::I16(0)).mappable(),
    ObjectDesc::value(0x607A, "Target position", Access::Rw, Value::I32(0)).mappable(),
    ObjectDesc::value(
        0x6502,
        "Supported drive modes",
        Access::Ro,
        Value::U32(0x380),
    ),
];
const A: [ObjectDesc; COMM_OBJECTS + RPDO_OBJECTS] = od::concat(COMM, R1);
const B: [ObjectDesc; 2 * TPDO_OBJECTS] = od::concat(T1, T2);
const AB: [ObjectDesc; A.len() + B.len()] = od::concat(A, B);
const LEN: usize = AB.len() + DRIVE.len();
static TABLE: [ObjectDesc; LEN] = od::sorted(od::concat(AB, DRIVE));

fn node() -> SlaveNode<LEN, 0> {
    let id = NodeId::new(1).unwrap();
    let mut n = SlaveNode::new(ObjectDictionary::new(&TABLE, id).unwrap());
    n.boot(Instant::ZERO);
    n.handle_msg(
        Instant::ZERO,
        &nmt::encode_command(NmtCommand::Start, Target::All),
    );
    while n.poll_transmit_msg().is_some() {}
    while n.poll_event().is_some() {}
    n
}

fn bench(c: &mut Criterion) {
    let rpdo = CanMsg::new(0x201, &[0x0F, 0, 0x10, 0x27, 0, 0]).unwrap();
    let sync = sync::encode(None);
    let mut n = node();
    let mut t = 0u64;
    c.bench_function("slave: RPDO + SYNC -> 2 TPDOs (drained)", |b| {
        b.iter(|| {
            t += 1_000_000;
            let now = Instant::from_nanos(t);
            n.handle_msg(now, black_box(&rpdo));
            n.handle_msg(now, black_box(&sync));
            let mut frames = 0;
            while let Some(m) = n.poll_transmit_msg() {
                frames += m.len();
            }
            while n.poll_event().is_some() {}
            black_box(frames)
        })
    });

    let mut od = ObjectDictionary::<LEN, 0>::new(&TABLE, NodeId::new(1).unwrap()).unwrap();
    let mut server = SdoServer::new(NodeId::new(1).unwrap());
    let req = CanMsg::new(0x601, &[0x40, 0x64, 0x60, 0, 0, 0, 0, 0]).unwrap();
    c.bench_function("sdo server: expedited upload", |b| {
        b.iter(|| {
            server.handle(Instant::ZERO, black_box(&req), &mut od);
            black_box(server.poll_transmit())
        })
    });

    let cfg = pdo::read_config(&od, Direction::Tx, PdoNum::P1).unwrap();
    c.bench_function("pdo: pack 3 entries (64 bits)", |b| {
        b.iter(|| black_box(pdo::pack(black_box(&od), &cfg)))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
