//! Static descriptions of object-dictionary entries: everything an SDO server, the PDO
//! layer and an EDS generator need to know about one index/sub-index.

use core::cmp::Ordering;

/// CiA 301 data types (the value is the type's own object index, as an EDS writes it).
#[derive(Clone, Copy, PartialEq, Eq, Debug, Hash)]
#[repr(u16)]
pub enum DataType {
    /// BOOLEAN (1 byte on SDO, 1 or 8 bits in a PDO).
    Boolean = 0x0001,
    /// INTEGER8.
    Integer8 = 0x0002,
    /// INTEGER16.
    Integer16 = 0x0003,
    /// INTEGER32.
    Integer32 = 0x0004,
    /// UNSIGNED8.
    Unsigned8 = 0x0005,
    /// UNSIGNED16.
    Unsigned16 = 0x0006,
    /// UNSIGNED32.
    Unsigned32 = 0x0007,
    /// REAL32 (IEEE 754 single).
    Real32 = 0x0008,
    /// VISIBLE_STRING (no terminator on the wire).
    VisibleString = 0x0009,
    /// DOMAIN (opaque bytes).
    Domain = 0x000F,
}

/// A data type index CiA 301 does not define or this crate does not support.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub struct UnknownDataType(pub u16);

impl TryFrom<u16> for DataType {
    type Error = UnknownDataType;
    fn try_from(raw: u16) -> Result<Self, UnknownDataType> {
        use DataType::*;
        [
            Boolean,
            Integer8,
            Integer16,
            Integer32,
            Unsigned8,
            Unsigned16,
            Unsigned32,
            Real32,
            VisibleString,
            Domain,
        ]
        .into_iter()
        .find(|t| *t as u16 == raw)
        .ok_or(UnknownDataType(raw))
    }
}

impl DataType {
    /// Size in bytes of a scalar type; `None` for strings and domains.
    pub const fn size(self) -> Option<usize> {
        match self {
            DataType::Boolean | DataType::Integer8 | DataType::Unsigned8 => Some(1),
            DataType::Integer16 | DataType::Unsigned16 => Some(2),
            DataType::Integer32 | DataType::Unsigned32 | DataType::Real32 => Some(4),
            DataType::VisibleString | DataType::Domain => None,
        }
    }

    /// True for the fixed-size types that fit a PDO.
    pub const fn is_scalar(self) -> bool {
        self.size().is_some()
    }

    /// The dummy-mapping type of object index 0x0001..=0x0007, if `index` is one.
    pub const fn dummy(index: u16) -> Option<DataType> {
        match index {
            0x0001 => Some(DataType::Boolean),
            0x0002 => Some(DataType::Integer8),
            0x0003 => Some(DataType::Integer16),
            0x0004 => Some(DataType::Integer32),
            0x0005 => Some(DataType::Unsigned8),
            0x0006 => Some(DataType::Unsigned16),
            0x0007 => Some(DataType::Unsigned32),
            _ => None,
        }
    }

    /// Whether `bits` is an allowed PDO mapping length for this type (BOOLEAN: 1 or 8).
    pub const fn mapping_bits_ok(self, bits: u8) -> bool {
        match self {
            DataType::Boolean => bits == 1 || bits == 8,
            t => match t.size() {
                Some(n) => bits as usize == 8 * n,
                None => false,
            },
        }
    }
}

/// Access from the bus. The application itself may write any entry.
#[derive(Clone, Copy, PartialEq, Eq, Debug, Hash)]
pub enum Access {
    /// Read only (the device may change it).
    Ro,
    /// Write only.
    Wo,
    /// Read and write.
    Rw,
    /// Constant.
    Const,
}

impl Access {
    /// SDO upload allowed.
    pub const fn readable(self) -> bool {
        !matches!(self, Access::Wo)
    }

    /// SDO download allowed.
    pub const fn writable(self) -> bool {
        matches!(self, Access::Wo | Access::Rw)
    }

    /// The EDS `AccessType` spelling.
    pub const fn eds(self) -> &'static str {
        match self {
            Access::Ro => "ro",
            Access::Wo => "wo",
            Access::Rw => "rw",
            Access::Const => "const",
        }
    }
}

/// CiA 301 object codes (EDS `ObjectType`).
#[derive(Clone, Copy, PartialEq, Eq, Debug, Hash)]
#[repr(u8)]
pub enum ObjectCode {
    /// A single value at sub-index 0.
    Var = 0x07,
    /// Sub-indices of one type; sub 0 holds the count.
    Array = 0x08,
    /// Sub-indices of mixed types; sub 0 holds the highest sub-index.
    Record = 0x09,
}

/// A scalar value, typed.
#[derive(Clone, Copy, PartialEq, Debug)]
pub enum Value {
    /// BOOLEAN.
    Bool(bool),
    /// INTEGER8.
    I8(i8),
    /// INTEGER16.
    I16(i16),
    /// INTEGER32.
    I32(i32),
    /// UNSIGNED8.
    U8(u8),
    /// UNSIGNED16.
    U16(u16),
    /// UNSIGNED32.
    U32(u32),
    /// REAL32.
    F32(f32),
}

impl Value {
    /// Its data type.
    pub const fn data_type(self) -> DataType {
        match self {
            Value::Bool(_) => DataType::Boolean,
            Value::I8(_) => DataType::Integer8,
            Value::I16(_) => DataType::Integer16,
            Value::I32(_) => DataType::Integer32,
            Value::U8(_) => DataType::Unsigned8,
            Value::U16(_) => DataType::Unsigned16,
            Value::U32(_) => DataType::Unsigned32,
            Value::F32(_) => DataType::Real32,
        }
    }

    /// The value's bits zero-extended into a u32 (two's complement truncated to the type
    /// width): how the store and PDO packing keep it.
    pub const fn to_raw(self) -> u32 {
        match self {
            Value::Bool(b) => b as u32,
            Value::I8(v) => v as u8 as u32,
            Value::I16(v) => v as u16 as u32,
            Value::I32(v) => v as u32,
            Value::U8(v) => v as u32,
            Value::U16(v) => v as u32,
            Value::U32(v) => v,
            Value::F32(v) => v.to_bits(),
        }
    }

    /// The value of type `ty` stored as `raw`; `None` for non-scalar types.
    pub const fn from_raw(ty: DataType, raw: u32) -> Option<Value> {
        Some(match ty {
            DataType::Boolean => Value::Bool(raw & 1 != 0),
            DataType::Integer8 => Value::I8(raw as u8 as i8),
            DataType::Integer16 => Value::I16(raw as u16 as i16),
            DataType::Integer32 => Value::I32(raw as i32),
            DataType::Unsigned8 => Value::U8(raw as u8),
            DataType::Unsigned16 => Value::U16(raw as u16),
            DataType::Unsigned32 => Value::U32(raw),
            DataType::Real32 => Value::F32(f32::from_bits(raw)),
            DataType::VisibleString | DataType::Domain => return None,
        })
    }

    /// Order two values of the same type; `None` across types (and for NaN).
    pub fn partial_cmp_same(self, other: Value) -> Option<Ordering> {
        match (self, other) {
            (Value::Bool(a), Value::Bool(b)) => Some(a.cmp(&b)),
            (Value::I8(a), Value::I8(b)) => Some(a.cmp(&b)),
            (Value::I16(a), Value::I16(b)) => Some(a.cmp(&b)),
            (Value::I32(a), Value::I32(b)) => Some(a.cmp(&b)),
            (Value::U8(a), Value::U8(b)) => Some(a.cmp(&b)),
            (Value::U16(a), Value::U16(b)) => Some(a.cmp(&b)),
            (Value::U32(a), Value::U32(b)) => Some(a.cmp(&b)),
            (Value::F32(a), Value::F32(b)) => a.partial_cmp(&b),
            _ => None,
        }
    }
}

/// The value an entry takes at start-up and on the NMT resets.
#[derive(Clone, Copy, PartialEq, Debug)]
pub enum DefaultValue {
    /// A scalar.
    Value(Value),
    /// An UNSIGNED32 equal to `base + node id` (COB-IDs; an EDS writes `$NODEID+base`).
    NodeIdPlus(u32),
    /// Bytes of a VISIBLE_STRING or DOMAIN.
    Bytes(&'static [u8]),
}

/// One index/sub-index of the object dictionary.
#[derive(Clone, Copy, PartialEq, Debug)]
pub struct ObjectDesc {
    /// Object index.
    pub index: u16,
    /// Sub-index.
    pub sub: u8,
    /// Name of this entry (for a VAR, the object's name).
    pub name: &'static str,
    /// VAR, ARRAY or RECORD: of the object this entry belongs to.
    pub object_code: ObjectCode,
    /// Name of the object this entry belongs to (equal to `name` for a VAR).
    pub object_name: &'static str,
    /// Data type.
    pub data_type: DataType,
    /// Access from the bus.
    pub access: Access,
    /// May be mapped into a PDO.
    pub pdo_mappable: bool,
    /// Value at start-up and after reset.
    pub default: DefaultValue,
    /// Lowest value an SDO may write.
    pub low: Option<Value>,
    /// Highest value an SDO may write.
    pub high: Option<Value>,
    /// Byte capacity of a VISIBLE_STRING or DOMAIN (at least the default's length).
    pub capacity: u16,
}

impl ObjectDesc {
    /// A VAR object at sub-index 0.
    pub const fn var(
        index: u16,
        name: &'static str,
        data_type: DataType,
        access: Access,
        default: DefaultValue,
    ) -> Self {
        ObjectDesc {
            index,
            sub: 0,
            name,
            object_code: ObjectCode::Var,
            object_name: name,
            data_type,
            access,
            pdo_mappable: false,
            default,
            low: None,
            high: None,
            capacity: match default {
                DefaultValue::Bytes(b) => b.len() as u16,
                _ => 0,
            },
        }
    }

    /// A scalar VAR with a typed default: `ObjectDesc::value(0x6060, "Modes of operation",
    /// Access::Rw, Value::I8(8))`.
    pub const fn value(index: u16, name: &'static str, access: Access, default: Value) -> Self {
        ObjectDesc::var(
            index,
            name,
            default.data_type(),
            access,
            DefaultValue::Value(default),
        )
    }

    /// Sub-index `sub` of the ARRAY or RECORD `object_name` at `index`, with a typed default.
    pub const fn member(
        index: u16,
        sub: u8,
        object_code: ObjectCode,
        object_name: &'static str,
        name: &'static str,
        access: Access,
        default: Value,
    ) -> Self {
        let mut d = ObjectDesc::value(index, name, access, default);
        d.sub = sub;
        d.object_code = object_code;
        d.object_name = object_name;
        d
    }

    /// Sub-index 0 of an ARRAY or RECORD: "Highest sub-index supported", UNSIGNED8 const.
    pub const fn highest_sub(
        index: u16,
        object_code: ObjectCode,
        object_name: &'static str,
        highest: u8,
    ) -> Self {
        ObjectDesc::member(
            index,
            0,
            object_code,
            object_name,
            "Highest sub-index supported",
            Access::Const,
            Value::U8(highest),
        )
    }

    /// The same entry with another default (e.g. [`DefaultValue::NodeIdPlus`]).
    pub const fn with_default(mut self, default: DefaultValue) -> Self {
        self.default = default;
        self
    }

    /// The same entry, PDO-mappable.
    pub const fn mappable(mut self) -> Self {
        self.pdo_mappable = true;
        self
    }

    /// The same entry with SDO write limits `low..=high`.
    pub const fn limits(mut self, low: Value, high: Value) -> Self {
        self.low = Some(low);
        self.high = Some(high);
        self
    }

    /// The same string/domain entry with room for `bytes` bytes.
    pub const fn with_capacity(mut self, bytes: u16) -> Self {
        self.capacity = bytes;
        self
    }

    /// The (index, sub) key the table is sorted by.
    pub const fn key(&self) -> u32 {
        ((self.index as u32) << 8) | self.sub as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_round_trips_every_scalar() {
        let vals = [
            Value::Bool(true),
            Value::I8(-5),
            Value::I16(-300),
            Value::I32(-70_000),
            Value::U8(200),
            Value::U16(60_000),
            Value::U32(0xDEAD_BEEF),
            Value::F32(-1.5),
        ];
        for v in vals {
            assert_eq!(Value::from_raw(v.data_type(), v.to_raw()), Some(v));
        }
        assert_eq!(
            Value::I8(-1).to_raw(),
            0xFF,
            "sign does not leak past the width"
        );
        assert_eq!(Value::from_raw(DataType::Domain, 0), None);
    }

    #[test]
    fn data_type_codes_and_sizes() {
        assert_eq!(DataType::try_from(0x0007), Ok(DataType::Unsigned32));
        assert_eq!(DataType::try_from(0x0010), Err(UnknownDataType(0x10)));
        assert_eq!(DataType::Integer16.size(), Some(2));
        assert_eq!(DataType::VisibleString.size(), None);
        assert!(DataType::Boolean.mapping_bits_ok(1));
        assert!(!DataType::Unsigned16.mapping_bits_ok(8));
        assert_eq!(DataType::dummy(0x0006), Some(DataType::Unsigned16));
        assert_eq!(DataType::dummy(0x0008), None);
    }

    #[test]
    fn comparisons_are_typed() {
        assert_eq!(
            Value::I16(-2).partial_cmp_same(Value::I16(1)),
            Some(Ordering::Less)
        );
        assert_eq!(Value::I16(1).partial_cmp_same(Value::U16(1)), None);
        assert_eq!(Value::F32(f32::NAN).partial_cmp_same(Value::F32(0.0)), None);
    }
}
