//! PDOs (CiA 301 §7.2.2): communication parameters (0x1400+/0x1800+: COB-ID with the
//! not-valid bit 31, transmission type, inhibit time, event timer) and mapping
//! (0x1600+/0x1A00+: up to 8 entries `index << 16 | sub << 8 | bits`, dummy entries
//! 0x0001–0x0007 for packing), the packing of mapped values into frame bytes and back,
//! and the CiA 301 rules for changing a mapping through SDO ([`check_write`]).
//!
//! Supported transmission types: 0 (synchronous, acyclic: on the SYNC after an
//! application trigger), 1–240 (every n-th SYNC), 254/255 (event-driven: application
//! trigger or event timer, spaced by the inhibit time). RTR types 252/253 are refused.
//! Synchronous RPDOs are latched on receipt and applied at the next SYNC; event-driven
//! RPDOs are applied on receipt.

mod objects;
mod pack;
mod rules;

use core::fmt;

pub use objects::{rpdo_objects, tpdo_objects, RPDO_OBJECTS, TPDO_OBJECTS};
pub use pack::{pack, pack_located, unpack, unpack_located, Located};
pub use rules::{check_entry, check_write};

use crate::abort::AbortCode;
use crate::cob::PdoNum;
use crate::od::ObjectDictionary;

/// COB-ID bit 31: the PDO does not exist / is not valid.
pub const COB_INVALID: u32 = 1 << 31;
/// COB-ID bit 30: no RTR allowed (RTR is not supported; the bit is accepted either way).
pub const COB_NO_RTR: u32 = 1 << 30;
/// COB-ID bit 29: 29-bit id (not supported).
pub const COB_EXTENDED: u32 = 1 << 29;

/// Maximum mapped entries per PDO.
pub const MAX_ENTRIES: usize = 8;

/// Which way a PDO goes, seen from the device.
#[derive(Clone, Copy, PartialEq, Eq, Debug, Hash)]
pub enum Direction {
    /// Receive PDO: master → device.
    Rx,
    /// Transmit PDO: device → master.
    Tx,
}

impl Direction {
    /// Communication parameter index of PDO `n`.
    pub const fn comm_index(self, n: PdoNum) -> u16 {
        match self {
            Direction::Rx => 0x1400 + n.index() as u16,
            Direction::Tx => 0x1800 + n.index() as u16,
        }
    }

    /// Mapping parameter index of PDO `n`.
    pub const fn map_index(self, n: PdoNum) -> u16 {
        self.comm_index(n) + 0x200
    }
}

/// Which object of which PDO an index is.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum PdoObject {
    /// 0x1400+/0x1800+.
    Comm(Direction, PdoNum),
    /// 0x1600+/0x1A00+.
    Map(Direction, PdoNum),
}

impl PdoObject {
    /// The PDO object at `index`, for PDOs 1–4.
    pub const fn of(index: u16) -> Option<PdoObject> {
        let (base, off) = (index & 0xFF00, (index & 0xFF) as u8);
        // Any index reaches here (e.g. 0x60FF from an SDO write): no `off + 1` overflow.
        let Some(n) = PdoNum::new(off.saturating_add(1)) else {
            return None;
        };
        match base {
            0x1400 => Some(PdoObject::Comm(Direction::Rx, n)),
            0x1600 => Some(PdoObject::Map(Direction::Rx, n)),
            0x1800 => Some(PdoObject::Comm(Direction::Tx, n)),
            0x1A00 => Some(PdoObject::Map(Direction::Tx, n)),
            _ => None,
        }
    }
}

/// PDO transmission types (communication parameter sub-index 2).
#[derive(Clone, Copy, PartialEq, Eq, Debug, Hash)]
pub enum TransmissionType {
    /// 0: synchronous, acyclic.
    SyncAcyclic,
    /// 1–240: every n-th SYNC.
    SyncEvery(u8),
    /// 252: RTR, synchronous (not supported).
    RtrSync,
    /// 253: RTR, event-driven (not supported).
    RtrEvent,
    /// 254: event-driven, manufacturer-specific.
    EventManufacturer,
    /// 255: event-driven, device-profile specific.
    EventProfile,
}

impl TryFrom<u8> for TransmissionType {
    type Error = PdoError;
    fn try_from(raw: u8) -> Result<Self, PdoError> {
        Ok(match raw {
            0 => TransmissionType::SyncAcyclic,
            1..=240 => TransmissionType::SyncEvery(raw),
            252 => TransmissionType::RtrSync,
            253 => TransmissionType::RtrEvent,
            254 => TransmissionType::EventManufacturer,
            255 => TransmissionType::EventProfile,
            other => return Err(PdoError::ReservedTransmissionType(other)),
        })
    }
}

impl TransmissionType {
    /// The wire value.
    pub const fn raw(self) -> u8 {
        match self {
            TransmissionType::SyncAcyclic => 0,
            TransmissionType::SyncEvery(n) => n,
            TransmissionType::RtrSync => 252,
            TransmissionType::RtrEvent => 253,
            TransmissionType::EventManufacturer => 254,
            TransmissionType::EventProfile => 255,
        }
    }

    /// Driven by SYNC (types 0–240).
    pub const fn is_synchronous(self) -> bool {
        matches!(
            self,
            TransmissionType::SyncAcyclic | TransmissionType::SyncEvery(_)
        )
    }

    /// Driven by application events (254, 255).
    pub const fn is_event(self) -> bool {
        matches!(
            self,
            TransmissionType::EventManufacturer | TransmissionType::EventProfile
        )
    }
}

/// One mapping entry.
#[derive(Clone, Copy, PartialEq, Eq, Debug, Hash, Default)]
pub struct MapEntry {
    /// Mapped object index (0x0001–0x0007: dummy of that type).
    pub index: u16,
    /// Mapped sub-index.
    pub sub: u8,
    /// Length in bits.
    pub bits: u8,
}

impl MapEntry {
    /// `index:sub`, `bits` long.
    pub const fn new(index: u16, sub: u8, bits: u8) -> Self {
        MapEntry { index, sub, bits }
    }

    /// Decode `index << 16 | sub << 8 | bits`.
    pub const fn from_raw(raw: u32) -> Self {
        MapEntry {
            index: (raw >> 16) as u16,
            sub: (raw >> 8) as u8,
            bits: raw as u8,
        }
    }

    /// Encode as the mapping parameter stores it.
    pub const fn raw(self) -> u32 {
        ((self.index as u32) << 16) | ((self.sub as u32) << 8) | self.bits as u32
    }
}

/// PDO problems outside SDO (received frames, configuration read back from the OD).
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum PdoError {
    /// Transmission type 241–251.
    ReservedTransmissionType(u8),
    /// A received PDO is shorter than its mapping (EMCY 0x8210).
    TooShort {
        /// Bytes the mapping needs.
        mapped: usize,
        /// Bytes received.
        got: usize,
    },
    /// The mapping refers to something the OD cannot provide.
    Object(AbortCode),
}

impl fmt::Display for PdoError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PdoError::ReservedTransmissionType(t) => {
                write!(f, "PDO transmission type {t} is reserved")
            }
            PdoError::TooShort { mapped, got } => {
                write!(f, "PDO has {got} bytes, its mapping needs {mapped}")
            }
            PdoError::Object(code) => write!(f, "PDO mapping: {code}"),
        }
    }
}

impl core::error::Error for PdoError {}

impl From<AbortCode> for PdoError {
    fn from(code: AbortCode) -> Self {
        PdoError::Object(code)
    }
}

/// One PDO's configuration as read from the object dictionary.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub struct PdoConfig {
    /// Direction.
    pub dir: Direction,
    /// Number.
    pub num: PdoNum,
    /// The 11-bit COB-ID.
    pub cob_id: u16,
    /// COB-ID bit 31 clear.
    pub valid: bool,
    /// Transmission type.
    pub ttype: TransmissionType,
    /// Inhibit time, 100 µs units (TPDO sub 3; 0 if absent).
    pub inhibit_100us: u16,
    /// Event timer, ms (sub 5; 0 if absent or off).
    pub event_ms: u16,
    /// Mapped entries (the first `count`).
    pub entries: [MapEntry; MAX_ENTRIES],
    /// Number of mapped entries.
    pub count: u8,
}

impl PdoConfig {
    /// The mapped entries.
    pub fn mapped(&self) -> &[MapEntry] {
        &self.entries[..usize::from(self.count).min(MAX_ENTRIES)]
    }

    /// Total mapped length in bits.
    pub fn bits(&self) -> u32 {
        self.mapped().iter().map(|e| u32::from(e.bits)).sum()
    }

    /// Frame length in bytes.
    pub fn len_bytes(&self) -> usize {
        self.bits().div_ceil(8) as usize
    }

    /// True if the PDO takes part in communication: valid and of a supported type.
    pub fn active(&self) -> bool {
        self.valid && (self.ttype.is_synchronous() || self.ttype.is_event())
    }
}

/// Read PDO `num`'s configuration. `Err(NoSuchObject)` if the OD has no such PDO.
pub fn read_config<const N: usize, const B: usize>(
    od: &ObjectDictionary<N, B>,
    dir: Direction,
    num: PdoNum,
) -> Result<PdoConfig, PdoError> {
    let ci = dir.comm_index(num);
    let mi = dir.map_index(num);
    let cob = od.read_u32(ci, 1)?;
    let ttype = TransmissionType::try_from(od.read_u8(ci, 2)?)?;
    let inhibit_100us = od.read_u16(ci, 3).unwrap_or(0);
    let event_ms = od.read_u16(ci, 5).unwrap_or(0);
    let count = od.read_u8(mi, 0)?.min(MAX_ENTRIES as u8);
    let mut entries = [MapEntry::default(); MAX_ENTRIES];
    for (k, e) in entries.iter_mut().enumerate().take(count.into()) {
        *e = MapEntry::from_raw(od.read_u32(mi, k as u8 + 1)?);
    }
    Ok(PdoConfig {
        dir,
        num,
        cob_id: (cob & 0x7FF) as u16,
        valid: cob & (COB_INVALID | COB_EXTENDED) == 0,
        ttype,
        inhibit_100us,
        event_ms,
        entries,
        count,
    })
}

#[cfg(test)]
mod tests;
