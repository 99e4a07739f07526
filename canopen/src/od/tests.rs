use super::*;

const REC: &str = "TPDO1 communication";

static TABLE: [ObjectDesc; 9] = [
    ObjectDesc::value(
        0x1000,
        "Device type",
        Access::Const,
        Value::U32(0x0002_0192),
    ),
    ObjectDesc::var(
        0x1008,
        "Manufacturer device name",
        DataType::VisibleString,
        Access::Const,
        DefaultValue::Bytes(b"tether"),
    ),
    ObjectDesc::var(
        0x100A,
        "Note",
        DataType::VisibleString,
        Access::Rw,
        DefaultValue::Bytes(b""),
    )
    .with_capacity(16),
    ObjectDesc::highest_sub(0x1800, ObjectCode::Record, REC, 2),
    ObjectDesc::member(
        0x1800,
        1,
        ObjectCode::Record,
        REC,
        "COB-ID",
        Access::Rw,
        Value::U32(0),
    )
    .with_default(DefaultValue::NodeIdPlus(0x180)),
    ObjectDesc::member(
        0x1800,
        2,
        ObjectCode::Record,
        REC,
        "Type",
        Access::Rw,
        Value::U8(1),
    ),
    ObjectDesc::value(0x6040, "Controlword", Access::Wo, Value::U16(0)).mappable(),
    ObjectDesc::value(0x6060, "Modes of operation", Access::Rw, Value::I8(8))
        .limits(Value::I8(-1), Value::I8(10)),
    ObjectDesc::value(0x6071, "Target torque", Access::Rw, Value::F32(0.0))
        .limits(Value::F32(-2.0), Value::F32(2.0)),
];

fn od() -> ObjectDictionary<9, 22> {
    ObjectDictionary::new(&TABLE, NodeId::new(5).unwrap()).unwrap()
}

#[test]
fn defaults_apply_node_id_and_bytes() {
    let od = od();
    assert_eq!(od.read_u32(0x1000, 0), Ok(0x0002_0192));
    assert_eq!(od.read_u32(0x1800, 1), Ok(0x185));
    assert_eq!(od.bytes(0x1008, 0), Ok(&b"tether"[..]));
    assert_eq!(od.bytes(0x100A, 0), Ok(&b""[..]));
    assert_eq!(od.read_i8(0x6060, 0), Ok(8));
}

#[test]
fn lookups_tell_missing_object_from_missing_sub_index() {
    let od = od();
    assert_eq!(od.raw(0x1801, 0), Err(AbortCode::NoSuchObject));
    assert_eq!(od.raw(0x1800, 3), Err(AbortCode::NoSuchSubIndex));
    assert_eq!(od.raw(0x6060, 1), Err(AbortCode::NoSuchSubIndex));
    assert_eq!(od.raw(0x0000, 0), Err(AbortCode::NoSuchObject));
    assert_eq!(od.raw(0xFFFF, 0xFF), Err(AbortCode::NoSuchObject));
    assert!(od.contains(0x1800, 2));
}

#[test]
fn bus_access_rules_give_cia_abort_codes() {
    let mut od = od();
    let mut buf = [0u8; 8];
    assert_eq!(od.sdo_read(0x6040, 0, &mut buf), Err(AbortCode::WriteOnly));
    assert_eq!(od.sdo_write(0x1000, 0, &[0; 4]), Err(AbortCode::ReadOnly));
    assert_eq!(od.sdo_write(0x1008, 0, b"x"), Err(AbortCode::ReadOnly));
    assert_eq!(
        od.sdo_write(0x1800, 2, &[1, 0]),
        Err(AbortCode::LengthTooHigh)
    );
    assert_eq!(
        od.sdo_write(0x1800, 1, &[1, 0]),
        Err(AbortCode::LengthTooLow)
    );
    assert_eq!(od.sdo_write(0x6060, 0, &[11]), Err(AbortCode::ValueTooHigh));
    assert_eq!(
        od.sdo_write(0x6060, 0, &[(-2i8) as u8]),
        Err(AbortCode::ValueTooLow)
    );
    assert_eq!(
        od.sdo_write(0x6071, 0, &f32::NAN.to_le_bytes()),
        Err(AbortCode::InvalidValue)
    );
    assert_eq!(
        od.sdo_write(0x100A, 0, &[b'a'; 17]),
        Err(AbortCode::LengthTooHigh)
    );
    assert_eq!(
        od.read_i8(0x6060, 0),
        Ok(8),
        "refused writes change nothing"
    );
    od.sdo_write(0x100A, 0, b"hello").unwrap();
    assert_eq!(od.sdo_read(0x100A, 0, &mut buf), Ok(5));
    assert_eq!(&buf[..5], b"hello");
    od.sdo_write(0x6040, 0, &0x000Fu16.to_le_bytes()).unwrap();
    assert_eq!(od.read_u16(0x6040, 0), Ok(0x0F));
    assert_eq!(
        od.sdo_read(0x1800, 1, &mut buf[..2]),
        Err(AbortCode::OutOfMemory)
    );
    assert_eq!(od.sdo_read(0x1800, 1, &mut buf), Ok(4));
    assert_eq!(&buf[..4], &0x185u32.to_le_bytes());
}

#[test]
fn application_access_is_type_checked_but_not_access_checked() {
    let mut od = od();
    od.write_u32(0x1000, 0, 7).unwrap(); // const to the bus, not to the firmware
    assert_eq!(od.write_u16(0x1000, 0, 7), Err(AbortCode::LengthMismatch));
    assert_eq!(od.read_u16(0x6060, 0), Err(AbortCode::LengthMismatch));
    assert_eq!(od.bytes(0x6060, 0), Err(AbortCode::LengthMismatch));
    od.write_i8(0x6060, 0, 42).unwrap(); // limits are for the bus
    assert_eq!(od.set_raw(0x6060, 0, 0xFFFF_FFFE), Ok(()));
    assert_eq!(od.read_i8(0x6060, 0), Ok(-2));
}

#[test]
fn slots_read_and_write_what_index_and_sub_index_do() {
    let mut od = od();
    let mode = od.slot_of(0x6060, 0).unwrap();
    let cob = od.slot_of(0x1800, 1).unwrap();
    assert_eq!(od.slot_of(0x6060, 1), Err(AbortCode::NoSuchSubIndex));
    assert_eq!(od.slot_of(0x2000, 0), Err(AbortCode::NoSuchObject));
    assert_eq!(od.read_i8_at(mode), od.read_i8(0x6060, 0));
    assert_eq!(od.read_u32_at(cob), Ok(0x185));
    od.write_i8_at(mode, -1).unwrap();
    assert_eq!(od.read_i8(0x6060, 0), Ok(-1));
    od.write_u32(0x1800, 1, 0x285).unwrap();
    assert_eq!(od.get_at(cob), Ok(Value::U32(0x285)));
    // Type-checked like the by-index accessors.
    assert_eq!(od.write_u16_at(mode, 1), Err(AbortCode::LengthMismatch));
    assert_eq!(od.read_u16_at(cob), Err(AbortCode::LengthMismatch));
    // Non-scalars have no value.
    let note = od.slot_of(0x100A, 0).unwrap();
    assert_eq!(od.get_at(note), Err(AbortCode::LengthMismatch));
    // A slot of a longer table than this one's is refused, not a panic.
    static LONGER: [ObjectDesc; 10] = {
        let mut t = [ObjectDesc::value(0x1000, "x", Access::Ro, Value::U8(0)); 10];
        let mut i = 0;
        while i < 10 {
            t[i] = ObjectDesc::value(0x2000 + i as u16, "x", Access::Ro, Value::U8(0));
            i += 1;
        }
        t
    };
    let longer = ObjectDictionary::<10, 0>::new(&LONGER, NodeId::new(5).unwrap()).unwrap();
    let last = longer.slot_of(0x2009, 0).unwrap();
    assert_eq!(od.get_at(last), Err(AbortCode::NoSuchObject));
}

#[test]
fn validator_sees_checked_values_and_can_refuse() {
    fn only_csp_csv_cst(
        _: &ObjectDictionary<9, 22>,
        d: &ObjectDesc,
        v: WriteValue<'_>,
    ) -> Result<(), AbortCode> {
        match (d.index, v) {
            (0x6060, WriteValue::Scalar(Value::I8(8..=10))) => Ok(()),
            (0x6060, _) => Err(AbortCode::InvalidValue),
            _ => Ok(()),
        }
    }
    let mut od = od();
    od.set_validator(Some(only_csp_csv_cst));
    assert_eq!(od.sdo_write(0x6060, 0, &[3]), Err(AbortCode::InvalidValue));
    od.sdo_write(0x6060, 0, &[9]).unwrap();
    assert_eq!(od.read_i8(0x6060, 0), Ok(9));
}

#[test]
fn restore_defaults_by_range() {
    let mut od = od();
    od.write_u32(0x1800, 1, 0x8000_0185).unwrap();
    od.write_i8(0x6060, 0, 10).unwrap();
    od.restore_defaults(0x1000, 0x1FFF);
    assert_eq!(od.read_u32(0x1800, 1), Ok(0x185));
    assert_eq!(od.read_i8(0x6060, 0), Ok(10));
    od.restore_defaults(0, 0xFFFF);
    assert_eq!(od.read_i8(0x6060, 0), Ok(8));
}

#[test]
fn objects_group_entries_for_an_eds() {
    let od = od();
    let objs: [(u16, ObjectCode, usize); 7] = [
        (0x1000, ObjectCode::Var, 1),
        (0x1008, ObjectCode::Var, 1),
        (0x100A, ObjectCode::Var, 1),
        (0x1800, ObjectCode::Record, 3),
        (0x6040, ObjectCode::Var, 1),
        (0x6060, ObjectCode::Var, 1),
        (0x6071, ObjectCode::Var, 1),
    ];
    let mut it = od.objects();
    for (index, code, n) in objs {
        let o = it.next().unwrap();
        assert_eq!((o.index, o.code, o.entries.len()), (index, code, n));
    }
    assert!(it.next().is_none());
    let rec = od.objects().nth(3).unwrap();
    assert_eq!(rec.name, REC);
    assert_eq!(rec.entries[1].default, DefaultValue::NodeIdPlus(0x180));
}

#[test]
fn bad_tables_are_refused() {
    static UNSORTED: [ObjectDesc; 2] = [
        ObjectDesc::value(0x2000, "b", Access::Rw, Value::U8(0)),
        ObjectDesc::value(0x1000, "a", Access::Rw, Value::U8(0)),
    ];
    static BAD_DEFAULT: [ObjectDesc; 1] =
        [ObjectDesc::value(0x2000, "b", Access::Rw, Value::U8(0))
            .limits(Value::U16(0), Value::U16(1))];
    let node = NodeId::new(1).unwrap();
    assert!(matches!(
        ObjectDictionary::<2, 0>::new(&UNSORTED, node),
        Err(OdBuildError::Unsorted { index: 0x1000, .. })
    ));
    assert!(matches!(
        ObjectDictionary::<1, 0>::new(&BAD_DEFAULT, node),
        Err(OdBuildError::BadDefault { .. })
    ));
    assert!(matches!(
        ObjectDictionary::<8, 0>::new(&TABLE, node),
        Err(OdBuildError::TooManyEntries { .. })
    ));
    assert!(matches!(
        ObjectDictionary::<9, 21>::new(&TABLE, node),
        Err(OdBuildError::ArenaTooSmall { needed: 22, .. })
    ));
}
