use tether_canopen::od::{Access, DataType, DefaultValue, ObjectCode, ObjectDesc, Value};

use super::*;

const ID: &str = "Identity object";

const fn id(sub: u8, v: u32) -> ObjectDesc {
    ObjectDesc::member(
        0x1018,
        sub,
        ObjectCode::Record,
        ID,
        "x",
        Access::Ro,
        Value::U32(v),
    )
}

/// The smallest table CiA 306 accepts, plus one object of each category.
const MINIMAL: [ObjectDesc; 8] = [
    ObjectDesc::value(0x1000, "Device type", Access::Const, Value::U32(0x20192)),
    ObjectDesc::value(0x1001, "Error register", Access::Ro, Value::U8(0)),
    ObjectDesc::highest_sub(0x1018, ObjectCode::Record, ID, 3),
    id(1, 0xAB),
    id(2, 0xCD),
    id(3, 0xEF),
    ObjectDesc::value(0x2000, "Gain", Access::Rw, Value::F32(1.5)),
    ObjectDesc::value(0x6041, "Statusword", Access::Ro, Value::U16(0)).mappable(),
];

fn info() -> EdsInfo<'static> {
    EdsInfo {
        comments: &[],
        ..DRIVE_EDS_INFO
    }
}

fn eds(table: &[ObjectDesc]) -> Result<String, EdsError> {
    let mut s = String::new();
    write_eds(&mut s, table, &info()).map(|()| s)
}

/// The lines of section `[name]`, without the header.
fn section<'a>(text: &'a str, name: &str) -> Vec<&'a str> {
    let header = format!("[{name}]");
    text.lines()
        .skip_while(|l| *l != header)
        .skip(1)
        .take_while(|l| !l.is_empty())
        .collect()
}

#[test]
fn categories_list_their_objects_in_index_order() {
    let s = eds(&MINIMAL).unwrap();
    assert_eq!(
        section(&s, "MandatoryObjects"),
        ["SupportedObjects=3", "1=0x1000", "2=0x1001", "3=0x1018"]
    );
    assert_eq!(
        section(&s, "OptionalObjects"),
        ["SupportedObjects=1", "1=0x6041"]
    );
    assert_eq!(
        section(&s, "ManufacturerObjects"),
        ["SupportedObjects=1", "1=0x2000"]
    );
    let order: Vec<usize> = ["[1000]", "[1018]", "[1018sub3]", "[6041]", "[2000]"]
        .iter()
        .map(|h| s.find(h).unwrap())
        .collect();
    assert!(order.windows(2).all(|w| w[0] < w[1]), "{order:?}");
}

#[test]
fn identity_comes_from_the_table() {
    let s = eds(&MINIMAL).unwrap();
    let dev = section(&s, "DeviceInfo");
    for want in [
        "VendorNumber=0x000000AB",
        "ProductNumber=0x000000CD",
        "RevisionNumber=0x000000EF",
        "NrOfRXPDO=0",
        "BaudRate_1000=1",
        "BaudRate_800=0",
    ] {
        assert!(dev.contains(&want), "{want} missing in {dev:?}");
    }
}

#[test]
fn entries_carry_type_access_default_and_mapping() {
    let s = eds(&MINIMAL).unwrap();
    assert_eq!(
        section(&s, "1000"),
        [
            "ParameterName=Device type",
            "ObjectType=0x7",
            "DataType=0x0007",
            "AccessType=const",
            "DefaultValue=0x00020192",
            "PDOMapping=0",
        ]
    );
    assert_eq!(
        section(&s, "1018"),
        [
            "ParameterName=Identity object",
            "ObjectType=0x9",
            "SubNumber=4"
        ]
    );
    assert!(section(&s, "1018sub0").contains(&"DefaultValue=3"));
    assert!(section(&s, "6041").contains(&"PDOMapping=1"));
    assert!(section(&s, "2000").contains(&"DefaultValue=1.5"));
}

#[test]
fn number_formats() {
    let cases = [
        (Value::I32(i32::MIN), "-2147483648"),
        (Value::I8(-5), "-5"),
        (Value::U16(60_000), "60000"),
        (Value::U32(0x8000_0400), "0x80000400"),
        (Value::Bool(true), "1"),
        (Value::F32(1e-7), "0.0000001"),
        (Value::F32(-0.25), "-0.25"),
    ];
    for (v, want) in cases {
        assert_eq!(Formatted(v).to_string(), want);
    }
}

#[test]
fn node_id_defaults_and_limits() {
    let mut t = MINIMAL;
    t[7] = ObjectDesc::value(0x6060, "Modes", Access::Rw, Value::I8(8))
        .limits(Value::I8(-2), Value::I8(10));
    let cob = ObjectDesc::value(0x1014, "COB-ID EMCY", Access::Rw, Value::U32(0))
        .with_default(DefaultValue::NodeIdPlus(0x80));
    let table = [&t[..2], &[cob], &t[2..]].concat();
    let s = eds(&table).unwrap();
    assert!(section(&s, "1014").contains(&"DefaultValue=$NODEID+0x80"));
    let modes = section(&s, "6060");
    assert!(modes.contains(&"LowLimit=-2") && modes.contains(&"HighLimit=10"));
    assert!(!section(&s, "1000").iter().any(|l| l.contains("Limit")));
}

#[test]
fn unsorted_or_duplicate_tables_are_refused() {
    let mut t = MINIMAL;
    t.swap(0, 1);
    assert_eq!(
        eds(&t),
        Err(EdsError::Unsorted {
            index: 0x1000,
            sub: 0
        })
    );
    let mut t = MINIMAL;
    t[1] = t[0];
    assert!(matches!(eds(&t), Err(EdsError::Unsorted { .. })));
}

#[test]
fn structural_errors() {
    let mut t = MINIMAL;
    t[3].object_name = "Other";
    assert_eq!(eds(&t), Err(EdsError::InconsistentObject { index: 0x1018 }));

    let mut t = MINIMAL;
    t[2] = ObjectDesc::member(
        0x1018,
        0,
        ObjectCode::Record,
        ID,
        "n",
        Access::Const,
        Value::U16(3),
    );
    assert_eq!(eds(&t), Err(EdsError::BadSubIndexZero { index: 0x1018 }));

    let mut t = MINIMAL;
    for d in &mut t[2..6] {
        d.object_code = ObjectCode::Array;
    }
    t[5] = ObjectDesc {
        data_type: DataType::Unsigned16,
        default: DefaultValue::Value(Value::U16(1)),
        ..t[5]
    };
    assert_eq!(eds(&t), Err(EdsError::MixedArray { index: 0x1018 }));

    let mut t = MINIMAL;
    t[7].sub = 1;
    assert_eq!(eds(&t), Err(EdsError::VarWithSubIndex { index: 0x6041 }));
}

#[test]
fn missing_mandatory_objects() {
    assert_eq!(
        eds(&MINIMAL[1..]),
        Err(EdsError::MissingMandatory { index: 0x1000 })
    );
    let without_revision = [&MINIMAL[..5], &MINIMAL[6..]].concat();
    assert_eq!(
        eds(&without_revision),
        Err(EdsError::MissingMandatory { index: 0x1018 })
    );
}

#[test]
fn values_must_fit_their_type() {
    let mut t = MINIMAL;
    t[7].default = DefaultValue::Value(Value::I16(0));
    assert_eq!(
        eds(&t),
        Err(EdsError::BadValue {
            index: 0x6041,
            sub: 0
        })
    );
    let mut t = MINIMAL;
    t[7].default = DefaultValue::NodeIdPlus(0x180);
    assert!(matches!(eds(&t), Err(EdsError::BadValue { .. })));
    let mut t = MINIMAL;
    t[6].high = Some(Value::F32(f32::NAN));
    assert!(matches!(eds(&t), Err(EdsError::BadValue { .. })));
}

#[test]
fn text_an_ini_line_cannot_carry_is_refused() {
    for bad in ["a;b", " lead", "trail ", "", "line\nbreak", "caf\u{e9}"] {
        let mut t = MINIMAL;
        t[7].name = bad;
        t[7].object_name = bad;
        assert_eq!(
            eds(&t),
            Err(EdsError::BadText {
                index: Some((0x6041, 0))
            }),
            "{bad:?}"
        );
    }
    let mut s = String::new();
    let bad_info = EdsInfo {
        vendor_name: "x;y",
        ..info()
    };
    assert_eq!(
        write_eds(&mut s, &MINIMAL, &bad_info),
        Err(EdsError::BadText { index: None })
    );
    assert!(s.is_empty(), "nothing written on an error");
    let bad_rate = EdsInfo {
        baud_rates_kbit: &[1000, 333],
        ..info()
    };
    assert_eq!(
        write_eds(&mut s, &MINIMAL, &bad_rate),
        Err(EdsError::UnsupportedBaudRate(333))
    );
}

#[test]
fn strings_and_domains() {
    let name = ObjectDesc::var(
        0x1008,
        "Manufacturer device name",
        DataType::VisibleString,
        Access::Const,
        DefaultValue::Bytes(b"Tether drive"),
    );
    let blob = ObjectDesc::var(
        0x1009,
        "Blob",
        DataType::Domain,
        Access::Rw,
        DefaultValue::Bytes(&[0x01, 0xAB]),
    );
    let table = [&MINIMAL[..2], &[name, blob], &MINIMAL[2..]].concat();
    let s = eds(&table).unwrap();
    assert!(section(&s, "1008").contains(&"DefaultValue=Tether drive"));
    assert!(section(&s, "1009").contains(&"DefaultValue=01AB"));
}

#[test]
fn writer_failure_is_reported() {
    struct Full;
    impl core::fmt::Write for Full {
        fn write_str(&mut self, _: &str) -> core::fmt::Result {
            Err(core::fmt::Error)
        }
    }
    assert_eq!(
        write_eds(&mut Full, &MINIMAL, &info()),
        Err(EdsError::Write)
    );
}

#[test]
fn drive_table_generates() {
    let s = drive_eds().unwrap();
    assert!(s.contains("[1A00sub2]"));
    assert!(section(&s, "DeviceInfo").contains(&"NrOfRXPDO=4"));
    assert_eq!(
        section(&s, "DummyUsage"),
        (1..=7)
            .map(|i| format!("Dummy000{i}=1"))
            .collect::<Vec<_>>()
    );
}

#[test]
fn power_on_values_replace_the_defaults_they_name_and_nothing_else() {
    let mut s = String::new();
    let values = [
        (0x2000, 0, Value::F32(2.25)),
        (0x6041, 0, Value::U16(0x240)),
    ];
    write_eds_with(&mut s, &MINIMAL, &values, &info()).unwrap();
    assert!(section(&s, "2000").contains(&"DefaultValue=2.25"));
    assert!(section(&s, "6041").contains(&"DefaultValue=576"));
    assert!(section(&s, "1001").contains(&"DefaultValue=0"), "untouched");
    let plain = eds(&MINIMAL).unwrap();
    let changed = plain.lines().zip(s.lines()).filter(|(a, b)| a != b).count();
    assert_eq!(
        (changed, plain.lines().count()),
        (2, s.lines().count()),
        "two lines"
    );
}

#[test]
fn power_on_values_must_name_an_entry_and_fit_its_type() {
    let mut s = String::new();
    assert_eq!(
        write_eds_with(&mut s, &MINIMAL, &[(0x2001, 0, Value::F32(1.0))], &info()),
        Err(EdsError::NoSuchEntry {
            index: 0x2001,
            sub: 0
        })
    );
    assert_eq!(
        write_eds_with(&mut s, &MINIMAL, &[(0x2000, 0, Value::U32(1))], &info()),
        Err(EdsError::BadValue {
            index: 0x2000,
            sub: 0
        })
    );
    assert_eq!(
        write_eds_with(
            &mut s,
            &MINIMAL,
            &[(0x2000, 0, Value::F32(f32::NAN))],
            &info()
        ),
        Err(EdsError::BadValue {
            index: 0x2000,
            sub: 0
        })
    );
    assert!(s.is_empty(), "nothing written on an error");
}
