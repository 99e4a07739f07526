//! Descriptor builders for the PDO communication and mapping objects, for use in a
//! firmware's `static` object dictionary table.

use crate::cob::PdoNum;
use crate::od::{Access, DefaultValue, ObjectCode, ObjectDesc, Value};

use super::Direction;

/// Descriptors [`rpdo_objects`] returns: comm sub 0–2, mapping sub 0–8.
pub const RPDO_OBJECTS: usize = 3 + 9;
/// Descriptors [`tpdo_objects`] returns: comm sub 0, 1, 2, 3, 5, mapping sub 0–8.
pub const TPDO_OBJECTS: usize = 5 + 9;

const RPDO_COMM: [&str; 4] = [
    "RPDO1 communication parameter",
    "RPDO2 communication parameter",
    "RPDO3 communication parameter",
    "RPDO4 communication parameter",
];
const RPDO_MAP: [&str; 4] = [
    "RPDO1 mapping parameter",
    "RPDO2 mapping parameter",
    "RPDO3 mapping parameter",
    "RPDO4 mapping parameter",
];
const TPDO_COMM: [&str; 4] = [
    "TPDO1 communication parameter",
    "TPDO2 communication parameter",
    "TPDO3 communication parameter",
    "TPDO4 communication parameter",
];
const TPDO_MAP: [&str; 4] = [
    "TPDO1 mapping parameter",
    "TPDO2 mapping parameter",
    "TPDO3 mapping parameter",
    "TPDO4 mapping parameter",
];
const ENTRY: [&str; 8] = [
    "Mapped object 1",
    "Mapped object 2",
    "Mapped object 3",
    "Mapped object 4",
    "Mapped object 5",
    "Mapped object 6",
    "Mapped object 7",
    "Mapped object 8",
];

const fn comm(
    index: u16,
    sub: u8,
    object: &'static str,
    name: &'static str,
    v: Value,
) -> ObjectDesc {
    ObjectDesc::member(index, sub, ObjectCode::Record, object, name, Access::Rw, v)
}

/// The nine mapping descriptors (sub 0 = count, rw 0..=8; sub 1–8 entries, rw).
const fn mapping(index: u16, object: &'static str, map: &[u32]) -> [ObjectDesc; 9] {
    assert!(map.len() <= 8, "a PDO maps at most 8 entries");
    let count = ObjectDesc::member(
        index,
        0,
        ObjectCode::Record,
        object,
        "Number of mapped objects",
        Access::Rw,
        Value::U8(map.len() as u8),
    )
    .limits(Value::U8(0), Value::U8(8));
    let mut out = [count; 9];
    let mut k = 0;
    while k < 8 {
        let v = if k < map.len() { map[k] } else { 0 };
        out[k + 1] = comm(index, k as u8 + 1, object, ENTRY[k], Value::U32(v));
        k += 1;
    }
    out
}

/// RPDO `n`: communication 0x1400+ (sub 1 COB-ID, 2 transmission type) and mapping 0x1600+
/// with the given default entries (`MapEntry::raw` values).
///
/// `cob_id` is usually `DefaultValue::NodeIdPlus(0x200)` for RPDO1 (add [`super::COB_INVALID`]
/// to the base to start the PDO disabled).
pub const fn rpdo_objects(
    n: PdoNum,
    cob_id: DefaultValue,
    ttype: u8,
    map: &[u32],
) -> [ObjectDesc; RPDO_OBJECTS] {
    let ci = Direction::Rx.comm_index(n);
    let obj = RPDO_COMM[n.index()];
    let m = mapping(Direction::Rx.map_index(n), RPDO_MAP[n.index()], map);
    [
        ObjectDesc::highest_sub(ci, ObjectCode::Record, obj, 2),
        comm(ci, 1, obj, "COB-ID used by RPDO", Value::U32(0)).with_default(cob_id),
        comm(ci, 2, obj, "Transmission type", Value::U8(ttype)),
        m[0],
        m[1],
        m[2],
        m[3],
        m[4],
        m[5],
        m[6],
        m[7],
        m[8],
    ]
}

/// TPDO `n`: communication 0x1800+ (sub 1 COB-ID, 2 transmission type, 3 inhibit time in
/// 100 µs, 5 event timer in ms) and mapping 0x1A00+ with the given default entries.
pub const fn tpdo_objects(
    n: PdoNum,
    cob_id: DefaultValue,
    ttype: u8,
    inhibit_100us: u16,
    event_ms: u16,
    map: &[u32],
) -> [ObjectDesc; TPDO_OBJECTS] {
    let ci = Direction::Tx.comm_index(n);
    let obj = TPDO_COMM[n.index()];
    let m = mapping(Direction::Tx.map_index(n), TPDO_MAP[n.index()], map);
    [
        ObjectDesc::highest_sub(ci, ObjectCode::Record, obj, 5),
        comm(ci, 1, obj, "COB-ID used by TPDO", Value::U32(0)).with_default(cob_id),
        comm(ci, 2, obj, "Transmission type", Value::U8(ttype)),
        comm(ci, 3, obj, "Inhibit time", Value::U16(inhibit_100us)),
        comm(ci, 5, obj, "Event timer", Value::U16(event_ms)),
        m[0],
        m[1],
        m[2],
        m[3],
        m[4],
        m[5],
        m[6],
        m[7],
        m[8],
    ]
}
