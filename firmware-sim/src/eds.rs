//! EDS (CiA 306 electronic data sheet) generation from an object-dictionary table.
//!
//! The drive's EDS, `docs/eds/tether-drive.eds`, is generated from
//! [`DRIVE_OBJECTS`](crate::drive::objects::DRIVE_OBJECTS) and
//! [`power_on_values`](crate::drive::objects::power_on_values) of the parameters the
//! drives of `tether-sim --rig leader` are flashed with: the table and the list the
//! firmware itself loads at boot, so the file CANopen tools read and the dictionary a
//! freshly booted drive serves cannot drift apart (`DefaultValue` = what a fresh drive
//! holds; the statusword and actual values are what it holds before its first update):
//!
//! ```sh
//! cargo run -p tether-cli -- gen eds -o docs/eds/tether-drive.eds
//! ```
//!
//! What the table does not say (file and vendor names, baud rates) comes from an
//! [`EdsInfo`]; vendor number, product code and revision come from the table's identity
//! object 0x1018, the PDO counts from its 0x1400/0x1800 objects. Output is deterministic:
//! sections in the CiA 306 order (file and device info, dummy usage, comments, then
//! mandatory, optional and manufacturer objects, each in index order), no clock, fixed
//! number formats:
//!
//! - signed integers, UNSIGNED8/16 in decimal; UNSIGNED32 as `0x` and eight hex digits;
//!   BOOLEAN as 0/1; REAL32 in shortest round-trip decimal (`0`, `1.5`, `0.0000001`);
//! - [`DefaultValue::NodeIdPlus`] as `$NODEID+0x180` (`$NODEID+0x40000180` with bit 30);
//! - DOMAIN defaults as hex bytes, VISIBLE_STRING as the text.
//!
//! The table is checked before anything is written (sorted, one name and object code per
//! index, ARRAY/RECORD with an UNSIGNED8 sub-index 0, text an INI file can carry), so a
//! bad table gives an [`EdsError`], never a half-written file that tools misread.
//!
//! `no_std`: the writer is any [`core::fmt::Write`].

use core::fmt::{self, Write};

use tether_canopen::od::{DataType, DefaultValue, ObjectCode, ObjectDesc, Value};

use crate::drive::objects::power_on_values;
use crate::drive::DriveParams;

/// What an EDS says that the object table does not.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EdsInfo<'a> {
    /// `[FileInfo] FileName`.
    pub file_name: &'a str,
    /// `FileVersion` (bump when the table changes).
    pub file_version: u8,
    /// `FileRevision`.
    pub file_revision: u8,
    /// `Description`.
    pub description: &'a str,
    /// `CreatedBy` and `ModifiedBy`.
    pub created_by: &'a str,
    /// `CreationDate`/`ModificationDate`, CiA 306 `mm-dd-yyyy`. Fixed text, not the clock,
    /// so that regenerating an unchanged table gives an identical file.
    pub date: &'a str,
    /// `CreationTime`/`ModificationTime`, CiA 306 `hh:mmAM` or `hh:mmPM`.
    pub time: &'a str,
    /// `[DeviceInfo] VendorName`.
    pub vendor_name: &'a str,
    /// `ProductName`.
    pub product_name: &'a str,
    /// `OrderCode`.
    pub order_code: &'a str,
    /// Supported bit rates, kbit/s, among 10, 20, 50, 125, 250, 500, 800, 1000.
    pub baud_rates_kbit: &'a [u16],
    /// `Granularity`: the bit granularity of PDO mapping (0: mapping is fixed).
    pub granularity: u8,
    /// `[Comments]` lines.
    pub comments: &'a [&'a str],
}

/// The bit rates CiA 306 lists, kbit/s, in the order of its `BaudRate_*` keys.
pub const CIA306_BAUD_RATES_KBIT: [u16; 8] = [10, 20, 50, 125, 250, 500, 800, 1000];

/// The command that regenerates the committed drive EDS.
pub const REGENERATE_COMMAND: &str =
    "cargo run -p tether-cli -- gen eds -o docs/eds/tether-drive.eds";

/// The drive's EDS description.
pub const DRIVE_EDS_INFO: EdsInfo<'static> = EdsInfo {
    file_name: "tether-drive.eds",
    file_version: 2,
    file_revision: 0,
    description: "Tether CiA 402 servo drive (tether-firmware-sim)",
    created_by: "tether gen eds",
    date: "12-13-2026",
    time: "12:00PM",
    vendor_name: "Tether project (vendor id 0x54455448 is not CiA-assigned)",
    product_name: "Tether simulated servo drive",
    order_code: "tether-firmware-sim",
    baud_rates_kbit: &[125, 250, 500, 1000],
    // Entries pack at bit positions (BOOLEAN and dummy 0x0001 map with 1 bit).
    granularity: 1,
    comments: &[
        "Generated from tether_firmware_sim::drive::objects::DRIVE_OBJECTS. Do not edit.",
        "Regenerate: cargo run -p tether-cli -- gen eds -o docs/eds/tether-drive.eds",
        "DefaultValue is what a drive of tether-sim --rig leader (rigs/leader-sim.toml) holds at",
        "power-on and after NMT reset node: the table with the parameters it is flashed with",
        "(drive::objects::power_on_values). Drives flashed with other parameters (the follower's)",
        "differ in 0x1017, 0x2000-0x2007, 0x6065, 0x6066, 0x6075, 0x6076, 0x6080 and 0x6085.",
        "Statusword and actual values (0x6041, 0x6064, 0x606C, 0x6077-0x6079) change once booted.",
        "TPDO COB-IDs have bit 30 set: the drive answers no RTR.",
    ],
};

/// Why a table or an [`EdsInfo`] cannot become an EDS.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EdsError {
    /// The table is not strictly sorted by (index, sub-index) at this entry.
    Unsorted {
        /// Index.
        index: u16,
        /// Sub-index.
        sub: u8,
    },
    /// Entries of one index disagree on the object's name or object code.
    InconsistentObject {
        /// Index.
        index: u16,
    },
    /// A VAR has an entry at a sub-index other than 0.
    VarWithSubIndex {
        /// Index.
        index: u16,
    },
    /// An ARRAY or RECORD lacks an UNSIGNED8 sub-index 0.
    BadSubIndexZero {
        /// Index.
        index: u16,
    },
    /// The sub-entries of an ARRAY are not all of one type.
    MixedArray {
        /// Index.
        index: u16,
    },
    /// A default or limit does not fit the entry's data type.
    BadValue {
        /// Index.
        index: u16,
        /// Sub-index.
        sub: u8,
    },
    /// A value given to replace a default names no entry of the table.
    NoSuchEntry {
        /// Index.
        index: u16,
        /// Sub-index.
        sub: u8,
    },
    /// A CiA 306 mandatory object (0x1000, 0x1001, 0x1018 sub 1-3) is missing.
    MissingMandatory {
        /// Index.
        index: u16,
    },
    /// A name or other text an INI line cannot carry (empty, not printable ASCII, `;`,
    /// leading or trailing blanks). `index` is `None` for an [`EdsInfo`] field.
    BadText {
        /// The entry whose name it is, or `None`.
        index: Option<(u16, u8)>,
    },
    /// A bit rate CiA 306 does not list.
    UnsupportedBaudRate(u16),
    /// The built-in leader rig description does not build (a build error of the crate).
    BuiltInRig,
    /// The writer failed.
    Write,
}

impl fmt::Display for EdsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            EdsError::Unsorted { index, sub } => write!(
                f,
                "descriptor 0x{index:04X}:{sub} is out of order or duplicated"
            ),
            EdsError::InconsistentObject { index } => write!(
                f,
                "entries of 0x{index:04X} disagree on the object name or code"
            ),
            EdsError::VarWithSubIndex { index } => {
                write!(f, "VAR 0x{index:04X} has a sub-index other than 0")
            }
            EdsError::BadSubIndexZero { index } => {
                write!(f, "ARRAY/RECORD 0x{index:04X} has no UNSIGNED8 sub-index 0")
            }
            EdsError::MixedArray { index } => {
                write!(f, "ARRAY 0x{index:04X} has sub-entries of different types")
            }
            EdsError::BadValue { index, sub } => write!(
                f,
                "default or limit of 0x{index:04X}:{sub} does not fit its data type"
            ),
            EdsError::NoSuchEntry { index, sub } => {
                write!(
                    f,
                    "a default is given for 0x{index:04X}:{sub}, which the table lacks"
                )
            }
            EdsError::MissingMandatory { index } => {
                write!(f, "mandatory object 0x{index:04X} is missing or incomplete")
            }
            EdsError::BadText {
                index: Some((i, s)),
            } => write!(
                f,
                "name of 0x{i:04X}:{s} is empty, has ';', blanks at an end or non-printable ASCII"
            ),
            EdsError::BadText { index: None } => f.write_str(
                "an EdsInfo text is empty, has ';', blanks at an end or non-printable ASCII",
            ),
            EdsError::UnsupportedBaudRate(r) => {
                write!(f, "{r} kbit/s is not a CiA 306 bit rate")
            }
            EdsError::BuiltInRig => {
                f.write_str("the built-in leader rig (rigs/leader-sim.toml) does not build")
            }
            EdsError::Write => f.write_str("the output writer failed"),
        }
    }
}

impl core::error::Error for EdsError {}

impl From<fmt::Error> for EdsError {
    fn from(_: fmt::Error) -> Self {
        EdsError::Write
    }
}

/// The EDS of a drive flashed with `params`: [`write_eds_with`] of `DRIVE_OBJECTS`, the
/// [`power_on_values`] of `params` and [`DRIVE_EDS_INFO`].
pub fn write_drive_eds<W: Write>(out: &mut W, params: &DriveParams) -> Result<(), EdsError> {
    write_eds_with(
        out,
        &crate::drive::objects::DRIVE_OBJECTS,
        &power_on_values(params),
        &DRIVE_EDS_INFO,
    )
}

/// The parameters the committed EDS describes: those node 1 of the built-in leader rig
/// (`tether-sim --rig leader`, `rigs/leader-sim.toml`) is flashed with, as the rig flashes
/// it (with the rig's encoder resolution and current-loop period).
#[cfg(feature = "std")]
pub fn drive_eds_params() -> Result<DriveParams, EdsError> {
    use crate::sim::config::{BuiltRig, RigKind, SimRigConfig};
    let rig = SimRigConfig::builtin(RigKind::Leader).and_then(|c| c.build());
    let params = match &rig {
        Ok(BuiltRig::Leader(r)) => r.drives().first().map(|d| *d.params()),
        _ => None,
    };
    params.ok_or(EdsError::BuiltInRig)
}

/// The drive's EDS as a string: [`write_drive_eds`] of [`drive_eds_params`].
#[cfg(feature = "std")]
pub fn drive_eds() -> Result<String, EdsError> {
    let mut s = String::new();
    write_drive_eds(&mut s, &drive_eds_params()?)?;
    Ok(s)
}

/// Write the EDS of `table` (sorted by index, then sub-index) described by `info`, its
/// defaults as the table gives them. Checks everything first: on an error nothing has
/// been written.
pub fn write_eds<W: Write>(
    out: &mut W,
    table: &[ObjectDesc],
    info: &EdsInfo<'_>,
) -> Result<(), EdsError> {
    write_eds_with(out, table, &[], info)
}

/// [`write_eds`] with `values` (index, sub-index, value) as the `DefaultValue` of their
/// entries in place of the table's: what a device that loads them at power-on holds. Each
/// must name an entry of the table and fit its data type.
pub fn write_eds_with<W: Write>(
    out: &mut W,
    table: &[ObjectDesc],
    values: &[(u16, u8, Value)],
    info: &EdsInfo<'_>,
) -> Result<(), EdsError> {
    check_table(table)?;
    for &(index, sub, v) in values {
        let d = table
            .iter()
            .find(|d| (d.index, d.sub) == (index, sub))
            .ok_or(EdsError::NoSuchEntry { index, sub })?;
        if !value_fits(d, Some(v)) {
            return Err(EdsError::BadValue { index, sub });
        }
    }
    let power_on = |d: &ObjectDesc| {
        let mut d = *d;
        if let Some(&(_, _, v)) = values.iter().find(|w| (w.0, w.1) == (d.index, d.sub)) {
            d.default = DefaultValue::Value(v);
        }
        d
    };
    let identity = identity(table)?;
    check_info(info)?;
    write_header(out, table, info, identity)?;
    let groups = [
        ("MandatoryObjects", Category::Mandatory),
        ("OptionalObjects", Category::Optional),
        ("ManufacturerObjects", Category::Manufacturer),
    ];
    for (section, cat) in groups {
        let of_cat = || objects(table).filter(move |o| category(o[0].index) == cat);
        writeln!(out, "[{section}]")?;
        writeln!(out, "SupportedObjects={}", of_cat().count())?;
        for (k, o) in of_cat().enumerate() {
            writeln!(out, "{}=0x{:04X}", k + 1, o[0].index)?;
        }
        writeln!(out)?;
        for o in of_cat() {
            write_object(out, o, power_on)?;
        }
    }
    Ok(())
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Category {
    Mandatory,
    Optional,
    Manufacturer,
}

/// CiA 306 §4.6.2: 0x1000, 0x1001 and 0x1018 are mandatory; 0x2000-0x5FFF belong to the
/// manufacturer; everything else is optional.
fn category(index: u16) -> Category {
    match index {
        0x1000 | 0x1001 | 0x1018 => Category::Mandatory,
        0x2000..=0x5FFF => Category::Manufacturer,
        _ => Category::Optional,
    }
}

/// The table split into objects (runs of one index).
fn objects(table: &[ObjectDesc]) -> impl Iterator<Item = &[ObjectDesc]> + Clone {
    table.chunk_by(|a, b| a.index == b.index)
}

fn text_ok(s: &str) -> bool {
    !s.is_empty() && s.trim() == s && s.bytes().all(|b| (0x20..0x7F).contains(&b) && b != b';')
}

fn value_fits(d: &ObjectDesc, v: Option<Value>) -> bool {
    v.is_none_or(|v| v.data_type() == d.data_type && !matches!(v, Value::F32(x) if x.is_nan()))
}

fn check_entry(d: &ObjectDesc) -> Result<(), EdsError> {
    let (index, sub) = (d.index, d.sub);
    if !text_ok(d.name) || !text_ok(d.object_name) {
        return Err(EdsError::BadText {
            index: Some((index, sub)),
        });
    }
    let default_ok = match d.default {
        DefaultValue::Value(v) => value_fits(d, Some(v)),
        DefaultValue::NodeIdPlus(_) => d.data_type == DataType::Unsigned32,
        DefaultValue::Bytes(b) => match d.data_type {
            DataType::VisibleString => b.iter().all(|c| (0x20..0x7F).contains(c) && *c != b';'),
            DataType::Domain => true,
            _ => false,
        },
    };
    if !default_ok || !value_fits(d, d.low) || !value_fits(d, d.high) {
        return Err(EdsError::BadValue { index, sub });
    }
    Ok(())
}

fn check_table(table: &[ObjectDesc]) -> Result<(), EdsError> {
    for pair in table.windows(2) {
        if pair[0].key() >= pair[1].key() {
            return Err(EdsError::Unsorted {
                index: pair[1].index,
                sub: pair[1].sub,
            });
        }
    }
    table.iter().try_for_each(check_entry)?;
    for o in objects(table) {
        let first = &o[0];
        let index = first.index;
        if o.iter()
            .any(|d| d.object_code != first.object_code || d.object_name != first.object_name)
        {
            return Err(EdsError::InconsistentObject { index });
        }
        match first.object_code {
            ObjectCode::Var if o.len() != 1 || first.sub != 0 => {
                return Err(EdsError::VarWithSubIndex { index })
            }
            ObjectCode::Var => {}
            ObjectCode::Array | ObjectCode::Record => {
                if first.sub != 0 || first.data_type != DataType::Unsigned8 {
                    return Err(EdsError::BadSubIndexZero { index });
                }
                let array = first.object_code == ObjectCode::Array;
                if array && o[1..].iter().any(|d| d.data_type != o[1].data_type) {
                    return Err(EdsError::MixedArray { index });
                }
            }
        }
    }
    Ok(())
}

/// Vendor-ID, product code, revision: 0x1018 sub 1-3 defaults. Also checks 0x1000 and
/// 0x1001 exist.
fn identity(table: &[ObjectDesc]) -> Result<[u32; 3], EdsError> {
    for index in [0x1000, 0x1001] {
        if !table.iter().any(|d| d.index == index) {
            return Err(EdsError::MissingMandatory { index });
        }
    }
    let mut id = [0u32; 3];
    for (sub, slot) in (1u8..).zip(id.iter_mut()) {
        let d = table.iter().find(|d| d.index == 0x1018 && d.sub == sub);
        match d.map(|d| d.default) {
            Some(DefaultValue::Value(Value::U32(v))) => *slot = v,
            _ => return Err(EdsError::MissingMandatory { index: 0x1018 }),
        }
    }
    Ok(id)
}

fn check_info(info: &EdsInfo<'_>) -> Result<(), EdsError> {
    let texts = [
        info.file_name,
        info.description,
        info.created_by,
        info.date,
        info.time,
        info.vendor_name,
        info.product_name,
        info.order_code,
    ];
    if !texts.iter().chain(info.comments).all(|t| text_ok(t)) {
        return Err(EdsError::BadText { index: None });
    }
    if let Some(&r) = info
        .baud_rates_kbit
        .iter()
        .find(|r| !CIA306_BAUD_RATES_KBIT.contains(r))
    {
        return Err(EdsError::UnsupportedBaudRate(r));
    }
    Ok(())
}

fn count_objects(table: &[ObjectDesc], range: core::ops::RangeInclusive<u16>) -> usize {
    objects(table)
        .filter(|o| range.contains(&o[0].index))
        .count()
}

fn write_header<W: Write>(
    out: &mut W,
    table: &[ObjectDesc],
    info: &EdsInfo<'_>,
    [vendor, product, revision]: [u32; 3],
) -> Result<(), EdsError> {
    let i = info;
    writeln!(out, "[FileInfo]")?;
    writeln!(out, "FileName={}", i.file_name)?;
    writeln!(out, "FileVersion={}", i.file_version)?;
    writeln!(out, "FileRevision={}", i.file_revision)?;
    writeln!(out, "EDSVersion=4.0")?;
    writeln!(out, "Description={}", i.description)?;
    for (what, who) in [("Creation", "CreatedBy"), ("Modification", "ModifiedBy")] {
        writeln!(out, "{what}Time={}", i.time)?;
        writeln!(out, "{what}Date={}", i.date)?;
        writeln!(out, "{who}={}", i.created_by)?;
    }
    writeln!(out)?;

    writeln!(out, "[DeviceInfo]")?;
    writeln!(out, "VendorName={}", i.vendor_name)?;
    writeln!(out, "VendorNumber=0x{vendor:08X}")?;
    writeln!(out, "ProductName={}", i.product_name)?;
    writeln!(out, "ProductNumber=0x{product:08X}")?;
    writeln!(out, "RevisionNumber=0x{revision:08X}")?;
    writeln!(out, "OrderCode={}", i.order_code)?;
    for rate in CIA306_BAUD_RATES_KBIT {
        let on = i.baud_rates_kbit.contains(&rate);
        writeln!(out, "BaudRate_{rate}={}", u8::from(on))?;
    }
    writeln!(out, "SimpleBootUpMaster=0")?;
    writeln!(out, "SimpleBootUpSlave=1")?;
    writeln!(out, "Granularity={}", i.granularity)?;
    writeln!(out, "DynamicChannelsSupported=0")?;
    writeln!(out, "GroupMessaging=0")?;
    writeln!(out, "NrOfRXPDO={}", count_objects(table, 0x1400..=0x15FF))?;
    writeln!(out, "NrOfTXPDO={}", count_objects(table, 0x1800..=0x19FF))?;
    writeln!(out, "LSS_Supported=0")?;
    writeln!(out)?;

    // The PDO layer accepts every CiA 301 dummy type 0x0001-0x0007 as a mapping entry.
    writeln!(out, "[DummyUsage]")?;
    for index in 1u16..=7 {
        let used = DataType::dummy(index).is_some();
        writeln!(out, "Dummy{index:04X}={}", u8::from(used))?;
    }
    writeln!(out)?;

    if !i.comments.is_empty() {
        writeln!(out, "[Comments]")?;
        writeln!(out, "Lines={}", i.comments.len())?;
        for (k, line) in i.comments.iter().enumerate() {
            writeln!(out, "Line{}={line}", k + 1)?;
        }
        writeln!(out)?;
    }
    Ok(())
}

/// `[1018]` and, for ARRAY/RECORD, `[1018sub0]`...
fn write_object<W: Write>(
    out: &mut W,
    entries: &[ObjectDesc],
    power_on: impl Fn(&ObjectDesc) -> ObjectDesc,
) -> Result<(), EdsError> {
    let first = &entries[0];
    writeln!(out, "[{:04X}]", first.index)?;
    writeln!(out, "ParameterName={}", first.object_name)?;
    writeln!(out, "ObjectType=0x{:X}", first.object_code as u8)?;
    if first.object_code == ObjectCode::Var {
        write_entry_keys(out, &power_on(first))?;
        writeln!(out)?;
        return Ok(());
    }
    writeln!(out, "SubNumber={}", entries.len())?;
    writeln!(out)?;
    for d in entries {
        writeln!(out, "[{:04X}sub{:X}]", d.index, d.sub)?;
        writeln!(out, "ParameterName={}", d.name)?;
        writeln!(out, "ObjectType=0x{:X}", ObjectCode::Var as u8)?;
        write_entry_keys(out, &power_on(d))?;
        writeln!(out)?;
    }
    Ok(())
}

fn write_entry_keys<W: Write>(out: &mut W, d: &ObjectDesc) -> Result<(), EdsError> {
    writeln!(out, "DataType=0x{:04X}", d.data_type as u16)?;
    writeln!(out, "AccessType={}", d.access.eds())?;
    match d.default {
        DefaultValue::Value(v) => writeln!(out, "DefaultValue={}", Formatted(v))?,
        DefaultValue::NodeIdPlus(base) => writeln!(out, "DefaultValue=$NODEID+0x{base:X}")?,
        DefaultValue::Bytes(b) if d.data_type == DataType::VisibleString => {
            out.write_str("DefaultValue=")?;
            b.iter().try_for_each(|&c| out.write_char(char::from(c)))?;
            writeln!(out)?;
        }
        DefaultValue::Bytes(b) => {
            out.write_str("DefaultValue=")?;
            b.iter().try_for_each(|c| write!(out, "{c:02X}"))?;
            writeln!(out)?;
        }
    }
    writeln!(out, "PDOMapping={}", u8::from(d.pdo_mappable))?;
    if let Some(low) = d.low {
        writeln!(out, "LowLimit={}", Formatted(low))?;
    }
    if let Some(high) = d.high {
        writeln!(out, "HighLimit={}", Formatted(high))?;
    }
    Ok(())
}

/// A value in the EDS number formats (see the module docs).
struct Formatted(Value);

impl fmt::Display for Formatted {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Value::Bool(b) => write!(f, "{}", u8::from(b)),
            Value::I8(v) => write!(f, "{v}"),
            Value::I16(v) => write!(f, "{v}"),
            Value::I32(v) => write!(f, "{v}"),
            Value::U8(v) => write!(f, "{v}"),
            Value::U16(v) => write!(f, "{v}"),
            Value::U32(v) => write!(f, "0x{v:08X}"),
            Value::F32(v) => write!(f, "{v}"),
        }
    }
}

#[cfg(test)]
mod tests;
