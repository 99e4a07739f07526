//! The generated EDS, read back with a small INI reader of its own, says exactly what
//! `DRIVE_OBJECTS` says: every entry once, with its type, access, mapping flag, default
//! (the power-on value of the drives it describes) and limits, and the object lists of
//! CiA 306 covering every index once; and a freshly built and booted drive of that rig
//! holds every default the EDS gives (python canopen checks the same over the bus:
//! `tests/python/test_canopen_defects.py`).

use std::collections::BTreeMap;

use tether_canopen::od::{DefaultValue, ObjectCode, ObjectDesc, Value};
use tether_firmware_sim::drive::objects::{power_on_values, DRIVE_OBJECTS};
use tether_firmware_sim::eds::{drive_eds, drive_eds_params};
use tether_firmware_sim::sim::config::{BuiltRig, RigKind, SimRigConfig};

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

/// The default the EDS must give: the power-on value where the flashed parameters set one.
fn power_on(d: &ObjectDesc) -> DefaultValue {
    let params = drive_eds_params().unwrap();
    power_on_values(&params)
        .into_iter()
        .find(|&(i, s, _)| (i, s) == (d.index, d.sub))
        .map_or(d.default, |(_, _, v)| DefaultValue::Value(v))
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
        match power_on(d) {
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

/// The EDS's `DefaultValue` of `d` for node `node`, as raw bits.
fn eds_default(ini: &Ini, d: &ObjectDesc, node: u8) -> u32 {
    let text = &ini[&section_name(d.index, d.sub, d.object_code)]["DefaultValue"];
    match text.strip_prefix("$NODEID+") {
        Some(base) => int(base) as u32 + u32::from(node),
        None => raw_of(text, Value::from_raw(d.data_type, 0).unwrap()),
    }
}

/// Objects whose value is the drive's state or a measurement, not a parameter.
const STATE_AND_ACTUALS: [u16; 6] = [0x6041, 0x6064, 0x606C, 0x6077, 0x6078, 0x6079];

#[test]
fn every_drive_of_the_leader_rig_holds_the_eds_defaults_at_power_on() {
    let ini = parse(&drive_eds().unwrap());
    let BuiltRig::Leader(mut rig) = SimRigConfig::builtin(RigKind::Leader)
        .unwrap()
        .build()
        .unwrap()
    else {
        panic!("the leader description builds a leader rig")
    };
    let differing = |rig: &tether_firmware_sim::sim::rig::SimRig<_>| {
        let mut out = Vec::new();
        for drive in rig.drives() {
            let node = drive.node().node_id().raw();
            for d in &DRIVE_OBJECTS {
                let held = drive.node().od().get(d.index, d.sub).unwrap().to_raw();
                if held != eds_default(&ini, d, node) {
                    out.push((node, d.index, d.sub, held));
                }
            }
        }
        out
    };
    // Flashed, not yet booted: every entry of all six drives.
    assert_eq!(differing(&rig), [], "(node, index, sub, value held)");
    rig.boot();
    // Booted: Switch on disabled; any other difference only in state and actual values.
    for (node, index, sub, held) in differing(&rig) {
        assert!(
            STATE_AND_ACTUALS.contains(&index),
            "node {node} 0x{index:04X}:{sub} holds 0x{held:08X} after boot"
        );
        if index == 0x6041 {
            assert_eq!(held & 0x4F, 0x40, "node {node}: Switch on disabled");
        }
    }
}

#[test]
fn the_eds_says_no_rtr_on_every_tpdo() {
    let ini = parse(&drive_eds().unwrap());
    for n in 0..4 {
        let text = &ini[&format!("{:04X}sub1", 0x1800 + n)]["DefaultValue"];
        let base = int(text.strip_prefix("$NODEID+").unwrap());
        assert_ne!(base & (1 << 30), 0, "TPDO{}: {text}", n + 1);
    }
}
