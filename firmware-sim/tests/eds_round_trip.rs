//! The generated EDS, read back with a small INI reader of its own, says exactly what
//! `DRIVE_OBJECTS` says: every entry once, with its type, access, mapping flag, default
//! and limits, and the object lists of CiA 306 covering every index once.

use std::collections::BTreeMap;

use tether_canopen::od::{DefaultValue, ObjectCode, Value};
use tether_firmware_sim::drive::objects::DRIVE_OBJECTS;
use tether_firmware_sim::eds::drive_eds;

type Ini = BTreeMap<String, BTreeMap<String, String>>;

fn parse(text: &str) -> Ini {
    let mut ini = Ini::new();
    let mut current = None;
    for line in text.lines() {
        if line.is_empty() {
            continue;
        }
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            assert!(
                ini.insert(name.to_owned(), BTreeMap::new()).is_none(),
                "section [{name}] twice"
            );
            current = Some(name.to_owned());
            continue;
        }
        let (k, v) = line.split_once('=').expect("key=value");
        let section = ini.get_mut(current.as_ref().expect("a section")).unwrap();
        assert!(
            section.insert(k.to_owned(), v.to_owned()).is_none(),
            "{k} twice"
        );
    }
    ini
}

fn int(s: &str) -> i64 {
    match s.strip_prefix("0x") {
        Some(hex) => i64::from_str_radix(hex, 16).unwrap(),
        None => s.parse().unwrap(),
    }
}

/// The value an EDS number denotes, as the descriptor's raw u32 bits.
fn raw_of(text: &str, like: Value) -> u32 {
    match like {
        Value::F32(_) => text.parse::<f32>().unwrap().to_bits(),
        _ => Value::from_raw(like.data_type(), int(text) as u32)
            .unwrap()
            .to_raw(),
    }
}

fn section_name(index: u16, sub: u8, code: ObjectCode) -> String {
    match code {
        ObjectCode::Var => format!("{index:04X}"),
        _ => format!("{index:04X}sub{sub:X}"),
    }
}

#[test]
fn every_entry_reads_back_as_described() {
    let ini = parse(&drive_eds().unwrap());
    let mut seen_sections = vec![
        "FileInfo",
        "DeviceInfo",
        "DummyUsage",
        "Comments",
        "MandatoryObjects",
        "OptionalObjects",
        "ManufacturerObjects",
    ]
    .into_iter()
    .map(String::from)
    .collect::<Vec<_>>();
    for d in &DRIVE_OBJECTS {
        let name = section_name(d.index, d.sub, d.object_code);
        let s = ini.get(&name).unwrap_or_else(|| panic!("[{name}] missing"));
        seen_sections.push(name.clone());
        assert_eq!(s["ParameterName"], d.name, "[{name}]");
        assert_eq!(s["ObjectType"], "0x7", "[{name}]");
        assert_eq!(int(&s["DataType"]), d.data_type as i64, "[{name}]");
        assert_eq!(s["AccessType"], d.access.eds(), "[{name}]");
        assert_eq!(s["PDOMapping"], if d.pdo_mappable { "1" } else { "0" });
        match d.default {
            DefaultValue::Value(v) => {
                assert_eq!(raw_of(&s["DefaultValue"], v), v.to_raw(), "[{name}]")
            }
            DefaultValue::NodeIdPlus(base) => {
                let rest = s["DefaultValue"].strip_prefix("$NODEID+").unwrap();
                assert_eq!(int(rest), i64::from(base), "[{name}]");
            }
            DefaultValue::Bytes(_) => panic!("the drive has no strings"),
        }
        for (key, limit) in [("LowLimit", d.low), ("HighLimit", d.high)] {
            match limit {
                Some(v) => assert_eq!(raw_of(&s[key], v), v.to_raw(), "[{name}] {key}"),
                None => assert!(!s.contains_key(key), "[{name}] has {key}"),
            }
        }
    }
    // The object sections of ARRAYs and RECORDs.
    let mut listed = Vec::new();
    for list in ["MandatoryObjects", "OptionalObjects", "ManufacturerObjects"] {
        let l = &ini[list];
        let n = int(&l["SupportedObjects"]);
        assert_eq!(l.len() as i64, n + 1, "[{list}] count");
        listed.extend((1..=n).map(|k| int(&l[&k.to_string()]) as u16));
    }
    let mut indices: Vec<u16> = DRIVE_OBJECTS.iter().map(|d| d.index).collect();
    indices.dedup();
    listed.sort();
    assert_eq!(listed, indices, "each index listed exactly once");
    for &index in &indices {
        let entries: Vec<_> = DRIVE_OBJECTS.iter().filter(|d| d.index == index).collect();
        let code = entries[0].object_code;
        let s = &ini[&format!("{index:04X}")];
        assert_eq!(s["ParameterName"], entries[0].object_name);
        assert_eq!(int(&s["ObjectType"]), code as i64);
        if code != ObjectCode::Var {
            assert_eq!(int(&s["SubNumber"]), entries.len() as i64, "0x{index:04X}");
            seen_sections.push(format!("{index:04X}"));
        }
    }
    seen_sections.sort();
    let all: Vec<_> = ini.keys().cloned().collect();
    assert_eq!(all, seen_sections, "no section beyond the table's");
}

#[test]
fn device_info_matches_the_identity_object() {
    let ini = parse(&drive_eds().unwrap());
    let dev = &ini["DeviceInfo"];
    let id = |sub| {
        DRIVE_OBJECTS
            .iter()
            .find(|d| d.index == 0x1018 && d.sub == sub)
            .map(|d| d.default)
    };
    for (key, sub) in [
        ("VendorNumber", 1),
        ("ProductNumber", 2),
        ("RevisionNumber", 3),
    ] {
        let Some(DefaultValue::Value(Value::U32(v))) = id(sub) else {
            panic!("0x1018:{sub}")
        };
        assert_eq!(int(&dev[key]), i64::from(v), "{key}");
    }
    for (key, want) in [
        ("SimpleBootUpSlave", "1"),
        ("NrOfRXPDO", "4"),
        ("NrOfTXPDO", "4"),
        ("LSS_Supported", "0"),
        ("BaudRate_1000", "1"),
    ] {
        assert_eq!(dev[key], want, "{key}");
    }
}
