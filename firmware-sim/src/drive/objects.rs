//! The drive's object dictionary: one static table, the single source of truth for what the
//! firmware serves over SDO, what PDOs may map, and the EDS file generated from it.
//!
//! Units on the bus (CiA 402 conventions; the host's unit scaling reads the rated values):
//! - position (0x6064, 0x607A, 0x6065, 0x607D): encoder increments, motor side;
//! - velocity (0x606C, 0x60FF, 0x60B1): increments per second, motor side; 0x6080 in rpm;
//! - torque (0x6071, 0x6077, 0x60B2, 0x6072) in ‰ of the rated torque 0x6076 (mN·m);
//! - current (0x6078, 0x6073) in ‰ of the rated current 0x6075 (mA);
//! - DC link 0x6079 in mV;
//! - manufacturer objects 0x2000–0x2007 (cascade tuning, timing, protection): REAL32 in SI
//!   units on the motor side, named in each entry.
//!
//! Default PDO mapping follows CiA 402's habits (RPDO1 controlword + target position,
//! TPDO1 statusword + position actual, …); the host remaps at bring-up to its own layout.
//! The drive answers no remote frames, so every TPDO COB-ID has bit 30 (no RTR allowed)
//! set, and the slave keeps it set whatever a master writes (`tether_canopen::slave`).

use tether_canopen::cob::PdoNum;
use tether_canopen::od::{self, Access, DefaultValue, ObjectCode, ObjectDesc, Value};
use tether_canopen::pdo::{
    rpdo_objects, tpdo_objects, MapEntry, COB_INVALID, COB_NO_RTR, RPDO_OBJECTS, TPDO_OBJECTS,
};
use tether_canopen::slave::{comm_objects, Identity, COMM_OBJECTS};
use tether_canopen::AbortCode;

use super::params::DriveParams;

/// CiA 402 device type: servo drive (0x0192 profile, type 0x0002).
pub const DEVICE_TYPE: u32 = 0x0002_0192;

/// Identity of the simulated drive. The vendor id spells "TETH": not a CiA-assigned id.
pub const IDENTITY: Identity = Identity {
    vendor_id: 0x5445_5448,
    product_code: 0x0000_0402,
    revision: 0x0001_0000,
    serial: 0,
};

/// Producer heartbeat time at boot, ms.
pub const DEFAULT_HEARTBEAT_MS: u16 = 100;

/// Supported drive modes (0x6502): CSP (bit 7), CSV (bit 8), CST (bit 9).
pub const SUPPORTED_MODES: u32 = (1 << 7) | (1 << 8) | (1 << 9);

const fn map(index: u16, sub: u8, bits: u8) -> u32 {
    MapEntry::new(index, sub, bits).raw()
}

/// Controlword 0x6040.
pub const MAP_CONTROLWORD: u32 = map(0x6040, 0, 16);
/// Statusword 0x6041.
pub const MAP_STATUSWORD: u32 = map(0x6041, 0, 16);
/// Position actual value 0x6064.
pub const MAP_POSITION_ACTUAL: u32 = map(0x6064, 0, 32);
/// Velocity actual value 0x606C.
pub const MAP_VELOCITY_ACTUAL: u32 = map(0x606C, 0, 32);
/// Torque actual value 0x6077.
pub const MAP_TORQUE_ACTUAL: u32 = map(0x6077, 0, 16);
/// Current actual value 0x6078.
pub const MAP_CURRENT_ACTUAL: u32 = map(0x6078, 0, 16);
/// Target position 0x607A.
pub const MAP_TARGET_POSITION: u32 = map(0x607A, 0, 32);
/// Target velocity 0x60FF.
pub const MAP_TARGET_VELOCITY: u32 = map(0x60FF, 0, 32);
/// Target torque 0x6071.
pub const MAP_TARGET_TORQUE: u32 = map(0x6071, 0, 16);
/// Velocity offset 0x60B1.
pub const MAP_VELOCITY_OFFSET: u32 = map(0x60B1, 0, 32);

const COMM: [ObjectDesc; COMM_OBJECTS] = comm_objects(DEVICE_TYPE, IDENTITY, DEFAULT_HEARTBEAT_MS);

const R1: [ObjectDesc; RPDO_OBJECTS] = rpdo_objects(
    PdoNum::P1,
    DefaultValue::NodeIdPlus(0x200),
    1,
    &[MAP_CONTROLWORD, MAP_TARGET_POSITION],
);
const R2: [ObjectDesc; RPDO_OBJECTS] = rpdo_objects(
    PdoNum::P2,
    DefaultValue::NodeIdPlus(0x300),
    1,
    &[MAP_CONTROLWORD, MAP_TARGET_VELOCITY],
);
const R3: [ObjectDesc; RPDO_OBJECTS] = rpdo_objects(
    PdoNum::P3,
    DefaultValue::NodeIdPlus(COB_INVALID | 0x400),
    1,
    &[MAP_CONTROLWORD, MAP_TARGET_TORQUE],
);
const R4: [ObjectDesc; RPDO_OBJECTS] = rpdo_objects(
    PdoNum::P4,
    DefaultValue::NodeIdPlus(COB_INVALID | 0x500),
    1,
    &[MAP_VELOCITY_OFFSET],
);
const T1: [ObjectDesc; TPDO_OBJECTS] = tpdo_objects(
    PdoNum::P1,
    DefaultValue::NodeIdPlus(COB_NO_RTR | 0x180),
    1,
    0,
    0,
    &[MAP_STATUSWORD, MAP_POSITION_ACTUAL],
);
const T2: [ObjectDesc; TPDO_OBJECTS] = tpdo_objects(
    PdoNum::P2,
    DefaultValue::NodeIdPlus(COB_NO_RTR | 0x280),
    1,
    0,
    0,
    &[MAP_VELOCITY_ACTUAL, MAP_CURRENT_ACTUAL],
);
const T3: [ObjectDesc; TPDO_OBJECTS] = tpdo_objects(
    PdoNum::P3,
    DefaultValue::NodeIdPlus(COB_INVALID | COB_NO_RTR | 0x380),
    255,
    0,
    0,
    &[MAP_TORQUE_ACTUAL],
);
const T4: [ObjectDesc; TPDO_OBJECTS] = tpdo_objects(
    PdoNum::P4,
    DefaultValue::NodeIdPlus(COB_INVALID | COB_NO_RTR | 0x480),
    255,
    0,
    0,
    &[],
);

const fn rw(index: u16, name: &'static str, v: Value) -> ObjectDesc {
    ObjectDesc::value(index, name, Access::Rw, v)
}
const fn ro(index: u16, name: &'static str, v: Value) -> ObjectDesc {
    ObjectDesc::value(index, name, Access::Ro, v)
}

/// CiA 402 objects, and 0x1006, which the drive uses to interpolate CSP targets between
/// SYNCs. Where the parameters a drive is flashed with decide a value (0x6065, 0x6066,
/// 0x6075, 0x6076, 0x6080, 0x6085), the default here is a placeholder that
/// [`power_on_values`] replaces at boot and in the EDS.
const PROFILE: [ObjectDesc; 29] = [
    rw(0x1006, "Communication cycle period", Value::U32(0)),
    ro(0x603F, "Error code", Value::U16(0)).mappable(),
    rw(0x6040, "Controlword", Value::U16(0)).mappable(),
    ro(0x6041, "Statusword", Value::U16(0)).mappable(),
    rw(0x605A, "Quick stop option code", Value::I16(6)).limits(Value::I16(0), Value::I16(8)),
    rw(0x6060, "Modes of operation", Value::I8(8)).mappable(),
    ro(0x6061, "Modes of operation display", Value::I8(8)).mappable(),
    ro(0x6064, "Position actual value", Value::I32(0)).mappable(),
    rw(0x6065, "Following error window", Value::U32(0)),
    rw(0x6066, "Following error time out", Value::U16(50)),
    ro(0x606C, "Velocity actual value", Value::I32(0)).mappable(),
    rw(0x6071, "Target torque", Value::I16(0)).mappable(),
    rw(0x6072, "Max torque", Value::U16(1000)),
    rw(0x6073, "Max current", Value::U16(1000)),
    rw(0x6075, "Motor rated current", Value::U32(1000)).limits(Value::U32(1), Value::U32(u32::MAX)),
    rw(0x6076, "Motor rated torque", Value::U32(1000)).limits(Value::U32(1), Value::U32(u32::MAX)),
    ro(0x6077, "Torque actual value", Value::I16(0)).mappable(),
    ro(0x6078, "Current actual value", Value::I16(0)).mappable(),
    ro(0x6079, "DC link circuit voltage", Value::U32(0)).mappable(),
    rw(0x607A, "Target position", Value::I32(0)).mappable(),
    ObjectDesc::highest_sub(0x607D, ObjectCode::Array, "Software position limit", 2),
    ObjectDesc::member(
        0x607D,
        1,
        ObjectCode::Array,
        "Software position limit",
        "Min position limit",
        Access::Rw,
        Value::I32(i32::MIN),
    ),
    ObjectDesc::member(
        0x607D,
        2,
        ObjectCode::Array,
        "Software position limit",
        "Max position limit",
        Access::Rw,
        Value::I32(i32::MAX),
    ),
    rw(0x6080, "Max motor speed", Value::U32(20_000)),
    rw(0x6085, "Quick stop deceleration", Value::U32(0)),
    rw(0x60B1, "Velocity offset", Value::I32(0)).mappable(),
    rw(0x60B2, "Torque offset", Value::I16(0)).mappable(),
    rw(0x60FF, "Target velocity", Value::I32(0)).mappable(),
    ObjectDesc::value(
        0x6502,
        "Supported drive modes",
        Access::Const,
        Value::U32(SUPPORTED_MODES),
    ),
];

const fn gain(index: u16, sub: u8, object: &'static str, name: &'static str) -> ObjectDesc {
    ObjectDesc::member(
        index,
        sub,
        ObjectCode::Record,
        object,
        name,
        Access::Rw,
        Value::F32(0.0),
    )
}

const fn pid(index: u16, object: &'static str, limit: &'static str) -> [ObjectDesc; 6] {
    [
        ObjectDesc::highest_sub(index, ObjectCode::Record, object, 5),
        gain(index, 1, object, "Kp"),
        gain(index, 2, object, "Ki per s"),
        gain(index, 3, object, "Kd s"),
        gain(index, 4, object, "Derivative filter s"),
        gain(index, 5, object, limit),
    ]
}

const CURRENT_LOOP: &str = "Current loop (A to V)";
const SPEED_LOOP: &str = "Speed loop (rad/s to A)";
const POSITION_LOOP: &str = "Position loop (rad to rad/s)";
const LAG: &str = "Lag compensator (1+T1 s)/(1+T2 s)";
const TIMING: &str = "Loop timing";
const ENCODER: &str = "Encoder";
const PROTECTION: &str = "Protection";
const FEEDBACK: &str = "Feedback shaping";

const LOOP_CURRENT: [ObjectDesc; 6] = pid(0x2000, CURRENT_LOOP, "Output limit V");
const LOOP_SPEED: [ObjectDesc; 6] = pid(0x2001, SPEED_LOOP, "Output limit A");
const LOOP_POSITION: [ObjectDesc; 6] = pid(0x2002, POSITION_LOOP, "Output limit rad per s");
const LOOPS_CS: [ObjectDesc; 12] = od::concat(LOOP_CURRENT, LOOP_SPEED);
const LOOPS: [ObjectDesc; 18] = od::concat(LOOPS_CS, LOOP_POSITION);

const fn member(
    index: u16,
    sub: u8,
    object: &'static str,
    name: &'static str,
    access: Access,
    v: Value,
) -> ObjectDesc {
    ObjectDesc::member(index, sub, ObjectCode::Record, object, name, access, v)
}

/// Manufacturer objects 0x2003–0x2007.
const MANUFACTURER: [ObjectDesc; 18] = [
    ObjectDesc::highest_sub(0x2003, ObjectCode::Record, LAG, 3),
    member(0x2003, 1, LAG, "Enabled", Access::Rw, Value::U8(0)).limits(Value::U8(0), Value::U8(1)),
    member(0x2003, 2, LAG, "T1 s", Access::Rw, Value::F32(0.0)),
    member(0x2003, 3, LAG, "T2 s", Access::Rw, Value::F32(0.0)),
    ObjectDesc::highest_sub(0x2004, ObjectCode::Record, TIMING, 3),
    member(
        0x2004,
        1,
        TIMING,
        "Current loop period us",
        Access::Ro,
        Value::U32(100),
    ),
    member(
        0x2004,
        2,
        TIMING,
        "Speed loop divider",
        Access::Ro,
        Value::U16(1),
    ),
    member(
        0x2004,
        3,
        TIMING,
        "Position loop divider",
        Access::Ro,
        Value::U16(1),
    ),
    ObjectDesc::highest_sub(0x2005, ObjectCode::Record, ENCODER, 1),
    member(
        0x2005,
        1,
        ENCODER,
        "Counts per revolution",
        Access::Ro,
        Value::U32(4096),
    ),
    ObjectDesc::highest_sub(0x2006, ObjectCode::Record, PROTECTION, 3),
    member(
        0x2006,
        1,
        PROTECTION,
        "Over-current trip A",
        Access::Rw,
        Value::F32(0.0),
    ),
    member(
        0x2006,
        2,
        PROTECTION,
        "Supply minimum V",
        Access::Rw,
        Value::F32(0.0),
    ),
    member(
        0x2006,
        3,
        PROTECTION,
        "Supply maximum V",
        Access::Rw,
        Value::F32(0.0),
    ),
    ObjectDesc::highest_sub(0x2007, ObjectCode::Record, FEEDBACK, 3),
    member(
        0x2007,
        1,
        FEEDBACK,
        "Speed filter s",
        Access::Rw,
        Value::F32(0.0),
    ),
    member(
        0x2007,
        2,
        FEEDBACK,
        "Back-EMF feed-forward V s per rad",
        Access::Rw,
        Value::F32(0.0),
    ),
    member(
        0x2007,
        3,
        FEEDBACK,
        "Motor torque constant N m per A",
        Access::Ro,
        Value::F32(0.0),
    ),
];

const R12: [ObjectDesc; 2 * RPDO_OBJECTS] = od::concat(R1, R2);
const R34: [ObjectDesc; 2 * RPDO_OBJECTS] = od::concat(R3, R4);
const T12: [ObjectDesc; 2 * TPDO_OBJECTS] = od::concat(T1, T2);
const T34: [ObjectDesc; 2 * TPDO_OBJECTS] = od::concat(T3, T4);
const PDOS_R: [ObjectDesc; 4 * RPDO_OBJECTS] = od::concat(R12, R34);
const PDOS_T: [ObjectDesc; 4 * TPDO_OBJECTS] = od::concat(T12, T34);
const PDOS: [ObjectDesc; PDOS_R.len() + PDOS_T.len()] = od::concat(PDOS_R, PDOS_T);
const COMM_PDOS: [ObjectDesc; COMM.len() + PDOS.len()] = od::concat(COMM, PDOS);
const VENDOR: [ObjectDesc; LOOPS.len() + MANUFACTURER.len()] = od::concat(LOOPS, MANUFACTURER);
const DEVICE: [ObjectDesc; VENDOR.len() + PROFILE.len()] = od::concat(VENDOR, PROFILE);

/// Number of entries in the drive's dictionary.
pub const ENTRIES: usize = COMM_PDOS.len() + DEVICE.len();

/// The drive's dictionary, sorted by (index, sub).
pub static DRIVE_OBJECTS: [ObjectDesc; ENTRIES] = od::sorted(od::concat(COMM_PDOS, DEVICE));

/// The drive's object dictionary type (no string or domain storage).
pub type DriveDictionary = od::ObjectDictionary<ENTRIES, 0>;

/// How many entries [`power_on_values`] sets.
pub const POWER_ON_VALUES: usize = 35;

/// The entries a drive flashed with `p` holds at power-on where they differ from the
/// table's placeholders: what the firmware writes at boot and after NMT reset node (the
/// way a real drive restores its stored parameters), and what the EDS gives as their
/// `DefaultValue` ([`crate::eds::write_drive_eds`]): one list, so the two cannot drift.
/// Units as in the module docs: 0x6065 in increments, 0x6080 in rpm (from the position
/// loop's speed limit), 0x6085 in increments/s², 0x6075 in mA, 0x6076 in mN·m.
pub fn power_on_values(p: &DriveParams) -> [(u16, u8, Value); POWER_ON_VALUES] {
    let c = p.cascade;
    let counts_per_rad = 1.0 / c.rad_per_count();
    let rated_torque_mnm = p.motor.torque_constant_n_m_per_a * p.motor.rated_current_a * 1000.0;
    let following_window = p.protection.following_error_window_rad * counts_per_rad;
    let decel = p.protection.quick_stop_deceleration_rad_s2 * counts_per_rad;
    let max_rpm = c.position.output_limit * 60.0 / core::f32::consts::TAU;
    [
        (0x1017, 0, Value::U16(p.heartbeat_ms)),
        (0x2000, 1, Value::F32(c.current.kp)),
        (0x2000, 2, Value::F32(c.current.ki)),
        (0x2000, 3, Value::F32(c.current.kd)),
        (0x2000, 4, Value::F32(c.current.derivative_filter_s)),
        (0x2000, 5, Value::F32(c.current.output_limit)),
        (0x2001, 1, Value::F32(c.speed.kp)),
        (0x2001, 2, Value::F32(c.speed.ki)),
        (0x2001, 3, Value::F32(c.speed.kd)),
        (0x2001, 4, Value::F32(c.speed.derivative_filter_s)),
        (0x2001, 5, Value::F32(c.speed.output_limit)),
        (0x2002, 1, Value::F32(c.position.kp)),
        (0x2002, 2, Value::F32(c.position.ki)),
        (0x2002, 3, Value::F32(c.position.kd)),
        (0x2002, 4, Value::F32(c.position.derivative_filter_s)),
        (0x2002, 5, Value::F32(c.position.output_limit)),
        (0x2003, 1, Value::U8(c.lag.is_some() as u8)),
        (0x2003, 2, Value::F32(c.lag.map_or(0.0, |l| l.t1_s))),
        (0x2003, 3, Value::F32(c.lag.map_or(0.0, |l| l.t2_s))),
        (
            0x2004,
            1,
            Value::U32((c.current_period_s * 1e6 + 0.5) as u32),
        ),
        (0x2004, 2, Value::U16(c.speed_divider)),
        (0x2004, 3, Value::U16(c.position_divider)),
        (0x2005, 1, Value::U32(c.counts_per_revolution)),
        (0x2006, 1, Value::F32(p.protection.over_current_trip_a)),
        (0x2006, 2, Value::F32(p.protection.supply_min_v)),
        (0x2006, 3, Value::F32(p.protection.supply_max_v)),
        (0x2007, 1, Value::F32(c.speed_filter_s)),
        (0x2007, 2, Value::F32(c.back_emf_feedforward_v_s_per_rad)),
        (0x2007, 3, Value::F32(p.motor.torque_constant_n_m_per_a)),
        (0x6065, 0, Value::U32(following_window as u32)),
        (
            0x6066,
            0,
            Value::U16(p.protection.following_error_timeout_ms),
        ),
        (
            0x6075,
            0,
            Value::U32(((p.motor.rated_current_a * 1000.0) as u32).max(1)),
        ),
        (0x6076, 0, Value::U32((rated_torque_mnm as u32).max(1))),
        (0x6080, 0, Value::U32(max_rpm as u32)),
        (0x6085, 0, Value::U32(decel as u32)),
    ]
}

/// The drive's check on bus writes: CiA 402's (0x6060 names a mode 0x6502 lists), and a
/// communication cycle period 0x1006 that is 0 or a whole number of current-loop periods
/// 0x2004:1. The firmware runs its loops, and the simulator its physics, in current-loop
/// steps: a period between two of them would run each SYNC cycle short of the host's clock
/// (real drives refuse cycle times their loops cannot divide the same way), so it is
/// refused with [`AbortCode::InvalidValue`] at bring-up instead.
pub fn validate_write(
    od: &DriveDictionary,
    desc: &ObjectDesc,
    value: od::WriteValue<'_>,
) -> Result<(), AbortCode> {
    tether_canopen::cia402::validate_write(od, desc, value)?;
    if (desc.index, desc.sub) != (0x1006, 0) {
        return Ok(());
    }
    let od::WriteValue::Scalar(Value::U32(period_us)) = value else {
        return Err(AbortCode::LengthMismatch);
    };
    let loop_us = od.read_u32(0x2004, 1).unwrap_or(0);
    match period_us {
        0 => Ok(()),
        _ if loop_us > 0 && period_us % loop_us == 0 => Ok(()),
        _ => Err(AbortCode::InvalidValue),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tether_canopen::NodeId;

    fn dictionary() -> DriveDictionary {
        let mut od = DriveDictionary::new(&DRIVE_OBJECTS, NodeId::new(1).unwrap()).unwrap();
        od.set_validator(Some(validate_write));
        od
    }

    #[test]
    fn a_cycle_period_must_be_whole_current_loop_periods() {
        let mut od = dictionary();
        assert_eq!(
            od.read_u32(0x2004, 1),
            Ok(100),
            "the table's current-loop period"
        );
        for ok_us in [0u32, 100, 1000, 2000, 2500] {
            assert_eq!(
                od.sdo_write(0x1006, 0, &ok_us.to_le_bytes()),
                Ok(()),
                "{ok_us}"
            );
            assert_eq!(od.read_u32(0x1006, 0), Ok(ok_us));
        }
        for bad_us in [1u32, 50, 1050, 2001] {
            assert_eq!(
                od.sdo_write(0x1006, 0, &bad_us.to_le_bytes()),
                Err(AbortCode::InvalidValue),
                "{bad_us}"
            );
            assert_eq!(
                od.read_u32(0x1006, 0),
                Ok(2500),
                "a refused write stores nothing"
            );
        }
    }

    #[test]
    fn the_cia_402_mode_check_still_applies() {
        let mut od = dictionary();
        assert_eq!(od.sdo_write(0x6060, 0, &[8]), Ok(()), "CSP");
        assert_eq!(od.sdo_write(0x6060, 0, &[1]), Err(AbortCode::InvalidValue));
    }
}
