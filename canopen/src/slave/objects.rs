//! Descriptors of the CiA 301 communication objects a [`super::SlaveNode`] runs.

use crate::od::{Access, DefaultValue, ObjectCode, ObjectDesc, Value};

use super::HB_CONSUMER_SLOTS;

/// Identity object 0x1018.
#[derive(Clone, Copy, PartialEq, Eq, Debug, Default)]
pub struct Identity {
    /// Vendor-ID (sub 1).
    pub vendor_id: u32,
    /// Product code (sub 2).
    pub product_code: u32,
    /// Revision number (sub 3).
    pub revision: u32,
    /// Serial number (sub 4).
    pub serial: u32,
}

/// Number of descriptors [`comm_objects`] returns.
pub const COMM_OBJECTS: usize = 5 + (1 + HB_CONSUMER_SLOTS) + 1 + 5 + 3;

// The table in `comm_objects` lists four consumer slots.
const _: () = assert!(HB_CONSUMER_SLOTS == 4);

const HB: &str = "Consumer heartbeat time";
const ID: &str = "Identity object";
const SDO: &str = "SDO server parameter";

const fn hb(sub: u8) -> ObjectDesc {
    ObjectDesc::member(
        0x1016,
        sub,
        ObjectCode::Array,
        HB,
        HB,
        Access::Rw,
        Value::U32(0),
    )
}

const fn id(sub: u8, name: &'static str, v: u32) -> ObjectDesc {
    ObjectDesc::member(
        0x1018,
        sub,
        ObjectCode::Record,
        ID,
        name,
        Access::Ro,
        Value::U32(v),
    )
}

const fn sdo(sub: u8, name: &'static str, base: u32) -> ObjectDesc {
    ObjectDesc::member(
        0x1200,
        sub,
        ObjectCode::Record,
        SDO,
        name,
        Access::Ro,
        Value::U32(0),
    )
    .with_default(DefaultValue::NodeIdPlus(base))
}

/// 0x1000 device type, 0x1001 error register, 0x1005 COB-ID SYNC, 0x1014 COB-ID EMCY,
/// 0x1015 inhibit time EMCY, 0x1016 consumer heartbeat time, 0x1017 producer heartbeat
/// time, 0x1018 identity, 0x1200 SDO server parameter. Sorted.
pub const fn comm_objects(
    device_type: u32,
    identity: Identity,
    heartbeat_ms: u16,
) -> [ObjectDesc; COMM_OBJECTS] {
    [
        ObjectDesc::value(
            0x1000,
            "Device type",
            Access::Const,
            Value::U32(device_type),
        ),
        ObjectDesc::value(0x1001, "Error register", Access::Ro, Value::U8(0)).mappable(),
        ObjectDesc::value(0x1005, "COB-ID SYNC", Access::Rw, Value::U32(0x80)),
        ObjectDesc::value(0x1014, "COB-ID EMCY", Access::Rw, Value::U32(0))
            .with_default(DefaultValue::NodeIdPlus(0x80)),
        ObjectDesc::value(0x1015, "Inhibit time EMCY", Access::Rw, Value::U16(0)),
        ObjectDesc::highest_sub(0x1016, ObjectCode::Array, HB, HB_CONSUMER_SLOTS as u8),
        hb(1),
        hb(2),
        hb(3),
        hb(4),
        ObjectDesc::value(
            0x1017,
            "Producer heartbeat time",
            Access::Rw,
            Value::U16(heartbeat_ms),
        ),
        ObjectDesc::highest_sub(0x1018, ObjectCode::Record, ID, 4),
        id(1, "Vendor-ID", identity.vendor_id),
        id(2, "Product code", identity.product_code),
        id(3, "Revision number", identity.revision),
        id(4, "Serial number", identity.serial),
        ObjectDesc::highest_sub(0x1200, ObjectCode::Record, SDO, 2),
        sdo(1, "COB-ID client to server", 0x600),
        sdo(2, "COB-ID server to client", 0x580),
    ]
}
