use super::*;
use crate::cob::NodeId;
use crate::nmt::NmtState;
use crate::od::{self, Access, DefaultValue, ObjectDesc, Value};

const CW: u32 = MapEntry::new(0x6040, 0, 16).raw();
const TP: u32 = MapEntry::new(0x607A, 0, 32).raw();
const SW: u32 = MapEntry::new(0x6041, 0, 16).raw();
const POS: u32 = MapEntry::new(0x6064, 0, 32).raw();

const DRIVE: [ObjectDesc; 5] = [
    ObjectDesc::value(0x6040, "Controlword", Access::Rw, Value::U16(0)).mappable(),
    ObjectDesc::value(0x6041, "Statusword", Access::Ro, Value::U16(0)).mappable(),
    ObjectDesc::value(0x6060, "Modes of operation", Access::Rw, Value::I8(8)),
    ObjectDesc::value(0x6064, "Position actual value", Access::Ro, Value::I32(0)).mappable(),
    ObjectDesc::value(0x607A, "Target position", Access::Rw, Value::I32(0)).mappable(),
];
const R1: [ObjectDesc; RPDO_OBJECTS] =
    rpdo_objects(PdoNum::P1, DefaultValue::NodeIdPlus(0x200), 1, &[CW, TP]);
const T1: [ObjectDesc; TPDO_OBJECTS] = tpdo_objects(
    PdoNum::P1,
    DefaultValue::NodeIdPlus(0x180),
    1,
    0,
    0,
    &[SW, POS],
);
const PDOS: [ObjectDesc; RPDO_OBJECTS + TPDO_OBJECTS] = od::concat(R1, T1);
static TABLE: [ObjectDesc; RPDO_OBJECTS + TPDO_OBJECTS + 5] = od::sorted(od::concat(PDOS, DRIVE));

type Od = od::ObjectDictionary<31, 0>;

fn od() -> Od {
    Od::new(&TABLE, NodeId::new(3).unwrap()).unwrap()
}

#[test]
fn builders_make_a_valid_table_and_config_reads_back() {
    let od = od();
    let r = read_config(&od, Direction::Rx, PdoNum::P1).unwrap();
    assert_eq!(r.cob_id, 0x203);
    assert!(r.valid && r.active());
    assert_eq!(r.ttype, TransmissionType::SyncEvery(1));
    assert_eq!(
        r.mapped(),
        &[MapEntry::from_raw(CW), MapEntry::from_raw(TP)]
    );
    assert_eq!((r.bits(), r.len_bytes()), (48, 6));
    let t = read_config(&od, Direction::Tx, PdoNum::P1).unwrap();
    assert_eq!(t.cob_id, 0x183);
    assert_eq!(
        read_config(&od, Direction::Tx, PdoNum::P2),
        Err(PdoError::Object(AbortCode::NoSuchObject))
    );
    // The EDS sees record objects with names.
    let o = od.objects().find(|o| o.index == 0x1A00).unwrap();
    assert_eq!(o.name, "TPDO1 mapping parameter");
    assert_eq!(o.entries.len(), 9);
}

#[test]
fn pack_and_unpack_round_trip_through_the_od() {
    let mut od = od();
    od.write_u16(0x6041, 0, 0x0237).unwrap();
    od.write_i32(0x6064, 0, -123_456).unwrap();
    let t = read_config(&od, Direction::Tx, PdoNum::P1).unwrap();
    let (buf, len) = pack(&od, &t).unwrap();
    assert_eq!(len, 6);
    assert_eq!(buf[..2], 0x0237u16.to_le_bytes());
    assert_eq!(buf[2..6], (-123_456i32).to_le_bytes());

    let r = read_config(&od, Direction::Rx, PdoNum::P1).unwrap();
    let mut frame = [0u8; 6];
    frame[..2].copy_from_slice(&0x000Fu16.to_le_bytes());
    frame[2..].copy_from_slice(&77_000i32.to_le_bytes());
    unpack(&mut od, &r, &frame).unwrap();
    assert_eq!(od.read_u16(0x6040, 0), Ok(0x0F));
    assert_eq!(od.read_i32(0x607A, 0), Ok(77_000));
    assert_eq!(
        unpack(&mut od, &r, &frame[..5]),
        Err(PdoError::TooShort { mapped: 6, got: 5 })
    );
    assert_eq!(
        od.read_i32(0x607A, 0),
        Ok(77_000),
        "short frames change nothing"
    );
}

#[test]
fn dummy_entries_skip_bytes_on_receive() {
    let mut od = od();
    let mut r = read_config(&od, Direction::Rx, PdoNum::P1).unwrap();
    // Skip 4 bytes (another axis' target), then this axis' target.
    r.entries[0] = MapEntry::new(0x0007, 0, 32);
    r.entries[1] = MapEntry::from_raw(TP);
    let mut frame = [0xEEu8; 8];
    frame[4..].copy_from_slice(&(-5i32).to_le_bytes());
    unpack(&mut od, &r, &frame).unwrap();
    assert_eq!(od.read_i32(0x607A, 0), Ok(-5));
    assert_eq!(od.read_u16(0x6040, 0), Ok(0), "dummy wrote nothing");
}

fn write(od: &mut Od, state: NmtState, index: u16, sub: u8, v: Value) -> Result<(), AbortCode> {
    let checked = od.check_sdo_write(
        index,
        sub,
        &v.to_raw().to_le_bytes()[..v.data_type().size().unwrap()],
    )?;
    check_write(od, state, index, sub, checked.unwrap_or(v))?;
    od.set(index, sub, v)
}

#[test]
fn remap_procedure_and_its_abort_codes() {
    let mut od = od();
    let pre = NmtState::PreOperational;
    let tm = 0x1A00;
    // In Operational nothing about the mapping may change.
    assert_eq!(
        write(&mut od, NmtState::Operational, tm, 0, Value::U8(0)),
        Err(AbortCode::DeviceState)
    );
    // While the PDO is valid: refused.
    assert_eq!(
        write(&mut od, pre, tm, 0, Value::U8(0)),
        Err(AbortCode::UnsupportedAccess)
    );
    // Step 1: disable.
    write(&mut od, pre, 0x1800, 1, Value::U32(COB_INVALID | 0x183)).unwrap();
    // Entries while sub 0 ≠ 0: refused.
    assert_eq!(
        write(&mut od, pre, tm, 1, Value::U32(POS)),
        Err(AbortCode::UnsupportedAccess)
    );
    // Step 2.
    write(&mut od, pre, tm, 0, Value::U8(0)).unwrap();
    // Step 3, with the bad entries first.
    assert_eq!(
        write(
            &mut od,
            pre,
            tm,
            1,
            Value::U32(MapEntry::new(0x6099, 0, 32).raw())
        ),
        Err(AbortCode::NoSuchObject)
    );
    assert_eq!(
        write(
            &mut od,
            pre,
            tm,
            1,
            Value::U32(MapEntry::new(0x6040, 1, 16).raw())
        ),
        Err(AbortCode::NoSuchSubIndex)
    );
    assert_eq!(
        write(
            &mut od,
            pre,
            tm,
            1,
            Value::U32(MapEntry::new(0x6060, 0, 8).raw())
        ),
        Err(AbortCode::NotMappable)
    );
    assert_eq!(
        write(
            &mut od,
            pre,
            tm,
            1,
            Value::U32(MapEntry::new(0x6064, 0, 16).raw())
        ),
        Err(AbortCode::NotMappable)
    );
    // Write-only-for-the-master objects cannot be sent: a TPDO needs readable, RPDO writable.
    assert_eq!(
        check_entry(&od, Direction::Rx, MapEntry::from_raw(SW)),
        Err(AbortCode::NotMappable)
    );
    assert_eq!(
        check_entry(&od, Direction::Tx, MapEntry::new(0x0005, 0, 8)),
        Ok(())
    );
    assert_eq!(
        check_entry(&od, Direction::Rx, MapEntry::new(0x0005, 0, 16)),
        Err(AbortCode::NotMappable)
    );
    for k in 1..=3 {
        write(&mut od, pre, tm, k, Value::U32(POS)).unwrap();
    }
    // Step 4: three 32-bit entries are 96 bits.
    assert_eq!(
        write(&mut od, pre, tm, 0, Value::U8(3)),
        Err(AbortCode::MappingTooLong)
    );
    assert_eq!(
        write(&mut od, pre, tm, 0, Value::U8(9)),
        Err(AbortCode::ValueTooHigh)
    );
    write(&mut od, pre, tm, 0, Value::U8(2)).unwrap();
    // Step 5.
    write(&mut od, pre, 0x1800, 1, Value::U32(0x183)).unwrap();
    let t = read_config(&od, Direction::Tx, PdoNum::P1).unwrap();
    assert!(t.valid);
    assert_eq!(
        t.mapped(),
        &[MapEntry::from_raw(POS), MapEntry::from_raw(POS)]
    );
}

#[test]
fn communication_parameter_rules() {
    let mut od = od();
    let pre = NmtState::PreOperational;
    // Changing the id of a valid PDO.
    assert_eq!(
        write(&mut od, pre, 0x1800, 1, Value::U32(0x190)),
        Err(AbortCode::InvalidValue)
    );
    // Same id, valid: a no-op that is allowed (also in Operational).
    write(&mut od, NmtState::Operational, 0x1800, 1, Value::U32(0x183)).unwrap();
    // Extended frames and restricted ids.
    assert_eq!(
        write(
            &mut od,
            pre,
            0x1800,
            1,
            Value::U32(COB_INVALID | COB_EXTENDED | 0x183)
        ),
        Err(AbortCode::InvalidValue)
    );
    write(&mut od, pre, 0x1800, 1, Value::U32(COB_INVALID | 0x183)).unwrap();
    assert_eq!(
        write(&mut od, pre, 0x1800, 1, Value::U32(0x701)),
        Err(AbortCode::InvalidValue)
    );
    write(&mut od, pre, 0x1800, 1, Value::U32(0x190)).unwrap();
    // Transmission types.
    for t in [0u8, 1, 240, 254, 255] {
        write(&mut od, pre, 0x1800, 2, Value::U8(t)).unwrap();
    }
    for t in [241u8, 251, 252, 253] {
        assert_eq!(
            write(&mut od, pre, 0x1800, 2, Value::U8(t)),
            Err(AbortCode::InvalidValue)
        );
    }
    // Inhibit time only while invalid.
    assert_eq!(
        write(&mut od, pre, 0x1800, 3, Value::U16(10)),
        Err(AbortCode::InvalidValue)
    );
    write(&mut od, pre, 0x1800, 1, Value::U32(COB_INVALID | 0x190)).unwrap();
    write(&mut od, pre, 0x1800, 3, Value::U16(10)).unwrap();
    // Objects outside the PDO range pass.
    assert_eq!(check_write(&od, pre, 0x6060, 0, Value::I8(3)), Ok(()));
}

#[test]
fn transmission_type_codes() {
    assert_eq!(
        TransmissionType::try_from(0),
        Ok(TransmissionType::SyncAcyclic)
    );
    assert_eq!(
        TransmissionType::try_from(17),
        Ok(TransmissionType::SyncEvery(17))
    );
    assert_eq!(
        TransmissionType::try_from(245),
        Err(PdoError::ReservedTransmissionType(245))
    );
    for raw in [0u8, 1, 240, 252, 253, 254, 255] {
        assert_eq!(TransmissionType::try_from(raw).unwrap().raw(), raw);
    }
    assert_eq!(
        PdoObject::of(0x1A03),
        Some(PdoObject::Map(Direction::Tx, PdoNum::P4))
    );
    assert_eq!(PdoObject::of(0x1404), None);
    assert_eq!(
        MapEntry::from_raw(0x6064_0020),
        MapEntry::new(0x6064, 0, 32)
    );
}

#[test]
fn pdo_object_of_any_index_never_overflows() {
    // Regression: 0x60FF (target velocity) made `off + 1` overflow.
    for index in 0..=u16::MAX {
        let _ = PdoObject::of(index);
    }
    assert_eq!(PdoObject::of(0x60FF), None);
    assert_eq!(PdoObject::of(0x14FF), None);
}

#[test]
fn entries_located_once_serve_whatever_the_values() {
    // Mappings of every kind: real objects, dummies, a missing object, a missing
    // sub-index, a non-scalar... at odd bit lengths and offsets, with short frames.
    let entries = [
        MapEntry::new(0x6040, 0, 16),
        MapEntry::new(0x607A, 0, 32),
        MapEntry::new(0x0005, 0, 8), // dummy UNSIGNED8
        MapEntry::new(0x6064, 0, 13),
        MapEntry::new(0x6041, 0, 3),
        MapEntry::new(0x6099, 0, 16), // no such object
        MapEntry::new(0x6040, 7, 8),  // no such sub-index
        MapEntry::new(0x1A00, 1, 32), // a mapping entry: scalar, not mappable, still packs
    ];
    let mut state = 0x1234_5678_9ABC_DEF0u64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    for _ in 0..5000 {
        let mut cfg = read_config(&od(), Direction::Rx, PdoNum::P1).unwrap();
        cfg.count = (next() % 5) as u8;
        for k in 0..usize::from(cfg.count) {
            cfg.entries[k] = entries[next() as usize % entries.len()];
        }
        // Found on a dictionary at its defaults, used on one with other values.
        let at = Located::find(&od(), &cfg);
        let mut a = od();
        a.write_i32(0x6064, 0, next() as i32).unwrap();
        a.write_u16(0x6041, 0, next() as u16).unwrap();
        let mut b = a.clone();
        assert_eq!(pack_located(&a, &cfg, &at), pack(&a, &cfg), "{cfg:?}");
        let mut frame = [0u8; 8];
        frame.iter_mut().for_each(|x| *x = next() as u8);
        let data = &frame[..(next() % 9) as usize];
        assert_eq!(
            unpack_located(&mut a, &cfg, &at, data),
            unpack(&mut b, &cfg, data),
            "{cfg:?} {data:02X?}"
        );
        for d in TABLE.iter() {
            assert_eq!(a.raw(d.index, d.sub), b.raw(d.index, d.sub), "{cfg:?}");
        }
    }
}
