//! The object dictionary: a static, sorted descriptor table (`&'static [ObjectDesc]`, the
//! one source of truth for SDO, PDO and a generated EDS) and a value store of fixed
//! capacity the application owns: `N` entries and `B` bytes for strings and domains.
//!
//! Two kinds of access:
//!
//! - **application** ([`ObjectDictionary::get`], [`ObjectDictionary::set`], the typed
//!   `read_*`/`write_*`, [`ObjectDictionary::bytes`]): type-checked, ignores bus access
//!   rights and limits (the firmware may update a read-only actual value);
//! - **bus** ([`ObjectDictionary::sdo_read`], [`ObjectDictionary::sdo_write`]): CiA 301
//!   rules, each refusal an [`AbortCode`], and an optional application [`Validator`].
//!
//! ```
//! use tether_canopen::od::{Access, ObjectDesc, ObjectDictionary, Value};
//! use tether_canopen::{AbortCode, NodeId};
//!
//! static OD: [ObjectDesc; 2] = [
//!     ObjectDesc::value(0x1017, "Producer heartbeat time", Access::Rw, Value::U16(0)),
//!     ObjectDesc::value(0x6060, "Modes of operation", Access::Rw, Value::I8(8))
//!         .limits(Value::I8(8), Value::I8(10)),
//! ];
//! let mut od = ObjectDictionary::<2, 0>::new(&OD, NodeId::new(1).unwrap()).unwrap();
//! od.sdo_write(0x1017, 0, &100u16.to_le_bytes()).unwrap();
//! assert_eq!(od.read_u16(0x1017, 0), Ok(100));
//! assert_eq!(od.sdo_write(0x6060, 0, &[11]), Err(AbortCode::ValueTooHigh));
//! assert_eq!(od.sdo_write(0x6061, 0, &[8]), Err(AbortCode::NoSuchObject));
//! ```

mod build;
mod desc;

use core::cmp::Ordering;
use core::fmt;

pub use build::{concat, sorted};
pub use desc::{Access, DataType, DefaultValue, ObjectCode, ObjectDesc, UnknownDataType, Value};

use crate::abort::AbortCode;
use crate::cob::NodeId;

/// A value the bus wants to write, shown to a [`Validator`].
#[derive(Clone, Copy, PartialEq, Debug)]
pub enum WriteValue<'a> {
    /// A scalar, already type- and limit-checked.
    Scalar(Value),
    /// String or domain bytes, already length-checked.
    Bytes(&'a [u8]),
}

/// An application check on bus writes, run after the CiA 301 checks and before storing
/// (e.g. refuse an unsupported mode of operation with [`AbortCode::InvalidValue`]).
pub type Validator<const N: usize, const B: usize> =
    fn(&ObjectDictionary<N, B>, &ObjectDesc, WriteValue<'_>) -> Result<(), AbortCode>;

/// Why a descriptor table cannot back a dictionary.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum OdBuildError {
    /// More descriptors than the store's `N`.
    TooManyEntries {
        /// Descriptors in the table.
        entries: usize,
        /// The store's `N`.
        capacity: usize,
    },
    /// Strings and domains need more than the store's `B` bytes.
    ArenaTooSmall {
        /// Bytes needed.
        needed: usize,
        /// The store's `B`.
        capacity: usize,
    },
    /// The table is not strictly sorted by (index, sub-index) at this entry.
    Unsorted {
        /// Index.
        index: u16,
        /// Sub-index.
        sub: u8,
    },
    /// The default or a limit does not match the entry's data type.
    BadDefault {
        /// Index.
        index: u16,
        /// Sub-index.
        sub: u8,
    },
}

impl fmt::Display for OdBuildError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OdBuildError::TooManyEntries { entries, capacity } => write!(
                f,
                "object dictionary has {entries} entries, the store holds {capacity}"
            ),
            OdBuildError::ArenaTooSmall { needed, capacity } => write!(
                f,
                "strings and domains need {needed} bytes, the store holds {capacity}"
            ),
            OdBuildError::Unsorted { index, sub } => write!(
                f,
                "descriptor 0x{index:04X}:{sub} is out of order or duplicated"
            ),
            OdBuildError::BadDefault { index, sub } => write!(
                f,
                "default or limit of 0x{index:04X}:{sub} does not match its data type"
            ),
        }
    }
}

impl core::error::Error for OdBuildError {}

/// One object (index) and its entries, for EDS generation.
#[derive(Clone, Copy, Debug)]
pub struct Object {
    /// Object index.
    pub index: u16,
    /// Object name.
    pub name: &'static str,
    /// VAR, ARRAY or RECORD.
    pub code: ObjectCode,
    /// Its sub-index entries, sorted.
    pub entries: &'static [ObjectDesc],
}

/// Iterator over the objects of a table.
#[derive(Clone, Debug)]
pub struct Objects {
    rest: &'static [ObjectDesc],
}

impl Iterator for Objects {
    type Item = Object;
    fn next(&mut self) -> Option<Object> {
        let first = self.rest.first()?;
        let n = self
            .rest
            .iter()
            .take_while(|d| d.index == first.index)
            .count();
        let (entries, rest) = self.rest.split_at(n);
        self.rest = rest;
        Some(Object {
            index: first.index,
            name: first.object_name,
            code: first.object_code,
            entries,
        })
    }
}

/// Where an entry sits in its dictionary's table: found once by
/// [`ObjectDictionary::slot_of`], then read and written without a search (a firmware's
/// per-cycle objects). Valid for every dictionary built from the same descriptor table:
/// the table is `'static` and fixed at build. The accessors check that the slot is inside
/// the table and that the value's type is the entry's, as the by-index ones do.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Slot(usize);

/// The object dictionary: descriptors plus a store of `N` entries and `B` arena bytes.
#[derive(Clone)]
pub struct ObjectDictionary<const N: usize, const B: usize> {
    desc: &'static [ObjectDesc],
    node: NodeId,
    /// Scalar bits, or the current length of a string/domain.
    raw: [u32; N],
    keys: [u32; N],
    /// Arena offset of a string/domain.
    offset: [u16; N],
    arena: [u8; B],
    validator: Option<Validator<N, B>>,
}

impl<const N: usize, const B: usize> fmt::Debug for ObjectDictionary<N, B> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ObjectDictionary")
            .field("entries", &self.desc.len())
            .field("node", &self.node)
            .finish_non_exhaustive()
    }
}

fn default_matches(d: &ObjectDesc) -> bool {
    let limit_ok = |l: Option<Value>| l.is_none_or(|v| v.data_type() == d.data_type);
    let default_ok = match d.default {
        DefaultValue::Value(v) => v.data_type() == d.data_type,
        DefaultValue::NodeIdPlus(_) => d.data_type == DataType::Unsigned32,
        DefaultValue::Bytes(b) => !d.data_type.is_scalar() && b.len() <= d.capacity as usize,
    };
    default_ok && limit_ok(d.low) && limit_ok(d.high)
}

impl<const N: usize, const B: usize> ObjectDictionary<N, B> {
    /// A store for `desc` (sorted by index then sub-index) on `node`, at default values.
    pub fn new(desc: &'static [ObjectDesc], node: NodeId) -> Result<Self, OdBuildError> {
        if desc.len() > N {
            return Err(OdBuildError::TooManyEntries {
                entries: desc.len(),
                capacity: N,
            });
        }
        let mut offset = [0u16; N];
        let mut used = 0usize;
        for (i, d) in desc.iter().enumerate() {
            if i > 0 && desc[i - 1].key() >= d.key() {
                return Err(OdBuildError::Unsorted {
                    index: d.index,
                    sub: d.sub,
                });
            }
            if !default_matches(d) {
                return Err(OdBuildError::BadDefault {
                    index: d.index,
                    sub: d.sub,
                });
            }
            if !d.data_type.is_scalar() {
                offset[i] = used as u16;
                used += d.capacity as usize;
            }
        }
        if used > B || used > usize::from(u16::MAX) {
            return Err(OdBuildError::ArenaTooSmall {
                needed: used,
                capacity: B,
            });
        }
        let mut keys = [u32::MAX; N];
        for (i, d) in desc.iter().enumerate() {
            keys[i] = d.key();
        }
        let mut od = ObjectDictionary {
            desc,
            node,
            keys,
            raw: [0; N],
            offset,
            arena: [0; B],
            validator: None,
        };
        od.restore_defaults(0x0000, 0xFFFF);
        Ok(od)
    }

    /// Install (or remove) the application's write check for bus writes.
    pub fn set_validator(&mut self, validator: Option<Validator<N, B>>) {
        self.validator = validator;
    }

    /// The node id `$NODEID` defaults are relative to.
    pub const fn node_id(&self) -> NodeId {
        self.node
    }

    /// The descriptor table.
    pub const fn descriptors(&self) -> &'static [ObjectDesc] {
        self.desc
    }

    /// The objects, grouped by index, in index order (what an EDS lists).
    pub fn objects(&self) -> Objects {
        Objects { rest: self.desc }
    }

    /// Put every entry with index in `first..=last` back to its default (NMT resets:
    /// 0x1000..=0x1FFF for reset communication, everything for reset node).
    pub fn restore_defaults(&mut self, first: u16, last: u16) {
        for (i, d) in self.desc.iter().enumerate() {
            if d.index < first || d.index > last {
                continue;
            }
            self.raw[i] = match d.default {
                DefaultValue::Value(v) => v.to_raw(),
                DefaultValue::NodeIdPlus(base) => base.wrapping_add(self.node.raw().into()),
                DefaultValue::Bytes(b) => {
                    let o = self.offset[i] as usize;
                    self.arena[o..o + b.len()].copy_from_slice(b);
                    b.len() as u32
                }
            };
        }
    }

    /// Position of (index, sub) in the table, or the abort an SDO gets for it.
    fn slot(&self, index: u16, sub: u8) -> Result<usize, AbortCode> {
        let key = (u32::from(index) << 8) | u32::from(sub);
        self.keys[..self.desc.len()]
            .binary_search(&key)
            .map_err(|at| {
                let index_exists = [at.wrapping_sub(1), at]
                    .iter()
                    .any(|&i| self.desc.get(i).is_some_and(|d| d.index == index));
                if index_exists {
                    AbortCode::NoSuchSubIndex
                } else {
                    AbortCode::NoSuchObject
                }
            })
    }

    /// The slot of (index, sub), for [`Self::get_at`] and [`Self::set_at`].
    pub fn slot_of(&self, index: u16, sub: u8) -> Result<Slot, AbortCode> {
        self.slot(index, sub).map(Slot)
    }

    /// [`Self::get`] by slot.
    pub fn get_at(&self, slot: Slot) -> Result<Value, AbortCode> {
        let d = self.desc.get(slot.0).ok_or(AbortCode::NoSuchObject)?;
        Value::from_raw(d.data_type, self.raw[slot.0]).ok_or(AbortCode::LengthMismatch)
    }

    /// [`Self::raw`] by slot.
    pub fn raw_at(&self, slot: Slot) -> Result<u32, AbortCode> {
        let d = self.desc.get(slot.0).ok_or(AbortCode::NoSuchObject)?;
        if !d.data_type.is_scalar() {
            return Err(AbortCode::LengthMismatch);
        }
        Ok(self.raw[slot.0])
    }

    /// [`Self::set_raw`] by slot.
    pub fn set_raw_at(&mut self, slot: Slot, raw: u32) -> Result<(), AbortCode> {
        let d = self.desc.get(slot.0).ok_or(AbortCode::NoSuchObject)?;
        let v = Value::from_raw(d.data_type, raw).ok_or(AbortCode::LengthMismatch)?;
        self.raw[slot.0] = v.to_raw();
        Ok(())
    }

    /// [`Self::set`] by slot.
    pub fn set_at(&mut self, slot: Slot, value: Value) -> Result<(), AbortCode> {
        let d = self.desc.get(slot.0).ok_or(AbortCode::NoSuchObject)?;
        if d.data_type != value.data_type() {
            return Err(AbortCode::LengthMismatch);
        }
        self.raw[slot.0] = value.to_raw();
        Ok(())
    }

    /// The descriptor of (index, sub).
    pub fn desc(&self, index: u16, sub: u8) -> Result<&'static ObjectDesc, AbortCode> {
        let desc = self.desc;
        self.slot(index, sub).map(|i| &desc[i])
    }

    /// True if (index, sub) exists.
    pub fn contains(&self, index: u16, sub: u8) -> bool {
        self.slot(index, sub).is_ok()
    }

    /// A scalar's stored bits (see [`Value::to_raw`]).
    pub fn raw(&self, index: u16, sub: u8) -> Result<u32, AbortCode> {
        let i = self.slot(index, sub)?;
        if !self.desc[i].data_type.is_scalar() {
            return Err(AbortCode::LengthMismatch);
        }
        Ok(self.raw[i])
    }

    /// Store a scalar's bits as the application (no access or limit checks).
    pub fn set_raw(&mut self, index: u16, sub: u8, raw: u32) -> Result<(), AbortCode> {
        let i = self.slot(index, sub)?;
        let ty = self.desc[i].data_type;
        let v = Value::from_raw(ty, raw).ok_or(AbortCode::LengthMismatch)?;
        self.raw[i] = v.to_raw();
        Ok(())
    }

    /// A scalar's value.
    pub fn get(&self, index: u16, sub: u8) -> Result<Value, AbortCode> {
        let i = self.slot(index, sub)?;
        Value::from_raw(self.desc[i].data_type, self.raw[i]).ok_or(AbortCode::LengthMismatch)
    }

    /// Set a scalar as the application: the value's type must be the entry's.
    pub fn set(&mut self, index: u16, sub: u8, value: Value) -> Result<(), AbortCode> {
        let i = self.slot(index, sub)?;
        if self.desc[i].data_type != value.data_type() {
            return Err(AbortCode::LengthMismatch);
        }
        self.raw[i] = value.to_raw();
        Ok(())
    }

    /// A string's or domain's bytes.
    pub fn bytes(&self, index: u16, sub: u8) -> Result<&[u8], AbortCode> {
        let i = self.slot(index, sub)?;
        if self.desc[i].data_type.is_scalar() {
            return Err(AbortCode::LengthMismatch);
        }
        let o = self.offset[i] as usize;
        Ok(&self.arena[o..o + self.raw[i] as usize])
    }

    /// Replace a string's or domain's bytes as the application.
    pub fn set_bytes(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode> {
        let i = self.slot(index, sub)?;
        let d = &self.desc[i];
        if d.data_type.is_scalar() {
            return Err(AbortCode::LengthMismatch);
        }
        if data.len() > d.capacity as usize {
            return Err(AbortCode::LengthTooHigh);
        }
        let o = self.offset[i] as usize;
        self.arena[o..o + data.len()].copy_from_slice(data);
        self.raw[i] = data.len() as u32;
        Ok(())
    }

    /// Size in bytes the bus sees for (index, sub).
    pub fn data_len(&self, index: u16, sub: u8) -> Result<usize, AbortCode> {
        let i = self.slot(index, sub)?;
        Ok(self.desc[i]
            .data_type
            .size()
            .unwrap_or(self.raw[i] as usize))
    }

    /// SDO upload: copy the entry's bytes (little-endian) into `out`, return the length.
    pub fn sdo_read(&self, index: u16, sub: u8, out: &mut [u8]) -> Result<usize, AbortCode> {
        let i = self.slot(index, sub)?;
        let d = &self.desc[i];
        if !d.access.readable() {
            return Err(AbortCode::WriteOnly);
        }
        let le;
        let src: &[u8] = match d.data_type.size() {
            Some(n) => {
                le = self.raw[i].to_le_bytes();
                &le[..n]
            }
            None => {
                let o = self.offset[i] as usize;
                &self.arena[o..o + self.raw[i] as usize]
            }
        };
        let dst = out.get_mut(..src.len()).ok_or(AbortCode::OutOfMemory)?;
        dst.copy_from_slice(src);
        Ok(src.len())
    }

    /// Run the CiA 301 checks (existence, access, length, range) and the validator on a
    /// bus write without storing it. Returns the decoded scalar, if the entry is one.
    pub fn check_sdo_write(
        &self,
        index: u16,
        sub: u8,
        data: &[u8],
    ) -> Result<Option<Value>, AbortCode> {
        let i = self.slot(index, sub)?;
        let d = &self.desc[i];
        if !d.access.writable() {
            return Err(AbortCode::ReadOnly);
        }
        let value = match d.data_type.size() {
            Some(n) => {
                match data.len().cmp(&n) {
                    Ordering::Greater => return Err(AbortCode::LengthTooHigh),
                    Ordering::Less => return Err(AbortCode::LengthTooLow),
                    Ordering::Equal => {}
                }
                let mut le = [0u8; 4];
                le[..n].copy_from_slice(data);
                let raw = u32::from_le_bytes(le);
                if d.data_type == DataType::Boolean && raw > 1 {
                    return Err(AbortCode::InvalidValue);
                }
                let v = Value::from_raw(d.data_type, raw).ok_or(AbortCode::LengthMismatch)?;
                check_limits(d, v)?;
                Some(v)
            }
            None => {
                if data.len() > d.capacity as usize {
                    return Err(AbortCode::LengthTooHigh);
                }
                None
            }
        };
        if let Some(check) = self.validator {
            let wv = match value {
                Some(v) => WriteValue::Scalar(v),
                None => WriteValue::Bytes(data),
            };
            check(self, d, wv)?;
        }
        Ok(value)
    }

    /// SDO download: [`Self::check_sdo_write`], then store.
    pub fn sdo_write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode> {
        match self.check_sdo_write(index, sub, data)? {
            Some(v) => self.set(index, sub, v),
            None => self.set_bytes(index, sub, data),
        }
    }
}

fn check_limits(d: &ObjectDesc, v: Value) -> Result<(), AbortCode> {
    if let Some(low) = d.low {
        match v.partial_cmp_same(low) {
            Some(Ordering::Less) => return Err(AbortCode::ValueTooLow),
            None => return Err(AbortCode::InvalidValue),
            _ => {}
        }
    }
    if let Some(high) = d.high {
        match v.partial_cmp_same(high) {
            Some(Ordering::Greater) => return Err(AbortCode::ValueTooHigh),
            None => return Err(AbortCode::InvalidValue),
            _ => {}
        }
    }
    Ok(())
}

macro_rules! typed_access {
    ($( $read:ident, $write:ident, $read_at:ident, $write_at:ident, $t:ty, $variant:ident; )*) => {
        impl<const N: usize, const B: usize> ObjectDictionary<N, B> {
            $(
                #[doc = concat!("Read a `", stringify!($t), "` entry (type must match).")]
                pub fn $read(&self, index: u16, sub: u8) -> Result<$t, AbortCode> {
                    match self.get(index, sub)? {
                        Value::$variant(v) => Ok(v),
                        _ => Err(AbortCode::LengthMismatch),
                    }
                }

                #[doc = concat!("Write a `", stringify!($t), "` entry as the application.")]
                pub fn $write(&mut self, index: u16, sub: u8, v: $t) -> Result<(), AbortCode> {
                    self.set(index, sub, Value::$variant(v))
                }

                #[doc = concat!("Read a `", stringify!($t), "` entry by [`Slot`].")]
                pub fn $read_at(&self, slot: Slot) -> Result<$t, AbortCode> {
                    match self.get_at(slot)? {
                        Value::$variant(v) => Ok(v),
                        _ => Err(AbortCode::LengthMismatch),
                    }
                }

                #[doc = concat!("Write a `", stringify!($t), "` entry by [`Slot`].")]
                pub fn $write_at(&mut self, slot: Slot, v: $t) -> Result<(), AbortCode> {
                    self.set_at(slot, Value::$variant(v))
                }
            )*
        }
    };
}

typed_access! {
    read_bool, write_bool, read_bool_at, write_bool_at, bool, Bool;
    read_i8, write_i8, read_i8_at, write_i8_at, i8, I8;
    read_i16, write_i16, read_i16_at, write_i16_at, i16, I16;
    read_i32, write_i32, read_i32_at, write_i32_at, i32, I32;
    read_u8, write_u8, read_u8_at, write_u8_at, u8, U8;
    read_u16, write_u16, read_u16_at, write_u16_at, u16, U16;
    read_u32, write_u32, read_u32_at, write_u32_at, u32, U32;
    read_f32, write_f32, read_f32_at, write_f32_at, f32, F32;
}

#[cfg(test)]
mod tests;
