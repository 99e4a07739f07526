//! CiA 301 rules for SDO writes to PDO parameters, checked on top of the object
//! dictionary's own type, access and range checks.
//!
//! Changing a mapping: (1) disable the PDO (COB-ID bit 31 = 1), (2) set mapping sub 0 to 0,
//! (3) write the entries, (4) set sub 0 to the count, (5) re-enable the PDO. Abort codes:
//!
//! | request                                            | abort        |
//! |----------------------------------------------------|--------------|
//! | any mapping write in Operational                   | 0x08000022   |
//! | mapping write while the PDO is valid               | 0x06010000   |
//! | entry write (sub 1–8) while sub 0 ≠ 0              | 0x06010000   |
//! | entry naming a missing object / sub-index          | 0x06020000 / 0x06090011 |
//! | entry not mappable (flag, access, bit length)      | 0x06040041   |
//! | count whose entries exceed 64 bits                 | 0x06040042   |
//! | COB-ID change of bits 0–29 while valid, 29-bit id, restricted id | 0x06090030 |
//! | transmission type 241–253 (reserved, RTR)          | 0x06090030   |
//! | inhibit time change while valid                    | 0x06090030   |

use crate::abort::AbortCode;
use crate::cob;
use crate::nmt::NmtState;
use crate::od::{DataType, ObjectDictionary, Value};

use super::{
    Direction, MapEntry, PdoObject, TransmissionType, COB_EXTENDED, COB_INVALID, MAX_ENTRIES,
};

/// Check a mapping entry against the OD: exists, mappable, right direction and length.
pub fn check_entry<const N: usize, const B: usize>(
    od: &ObjectDictionary<N, B>,
    dir: Direction,
    e: MapEntry,
) -> Result<(), AbortCode> {
    if let Some(ty) = DataType::dummy(e.index) {
        return if e.sub == 0 && ty.mapping_bits_ok(e.bits) {
            Ok(())
        } else {
            Err(AbortCode::NotMappable)
        };
    }
    let d = od.desc(e.index, e.sub)?;
    let access_ok = match dir {
        Direction::Rx => d.access.writable(),
        Direction::Tx => d.access.readable(),
    };
    if !d.pdo_mappable || !access_ok || !d.data_type.mapping_bits_ok(e.bits) {
        return Err(AbortCode::NotMappable);
    }
    Ok(())
}

fn is_valid<const N: usize, const B: usize>(
    od: &ObjectDictionary<N, B>,
    comm_index: u16,
) -> Result<bool, AbortCode> {
    Ok(od.read_u32(comm_index, 1)? & COB_INVALID == 0)
}

/// Check an SDO write of `value` to `index:sub` against the PDO rules, in NMT `state`.
/// Entries outside the PDO objects of PDOs 1–4 pass unchecked.
pub fn check_write<const N: usize, const B: usize>(
    od: &ObjectDictionary<N, B>,
    state: NmtState,
    index: u16,
    sub: u8,
    value: Value,
) -> Result<(), AbortCode> {
    let Some(obj) = PdoObject::of(index) else {
        return Ok(());
    };
    match obj {
        PdoObject::Map(dir, n) => {
            if state == NmtState::Operational {
                return Err(AbortCode::DeviceState);
            }
            if is_valid(od, dir.comm_index(n))? {
                return Err(AbortCode::UnsupportedAccess);
            }
            if sub == 0 {
                let Value::U8(count) = value else {
                    return Err(AbortCode::LengthMismatch);
                };
                if usize::from(count) > MAX_ENTRIES {
                    return Err(AbortCode::ValueTooHigh);
                }
                let mut bits = 0u32;
                for k in 1..=count {
                    let e = MapEntry::from_raw(od.read_u32(index, k)?);
                    check_entry(od, dir, e)?;
                    bits += u32::from(e.bits);
                }
                if bits > 64 {
                    return Err(AbortCode::MappingTooLong);
                }
                Ok(())
            } else {
                if od.read_u8(index, 0)? != 0 {
                    return Err(AbortCode::UnsupportedAccess);
                }
                match value {
                    Value::U32(0) => Ok(()), // clearing an unused entry
                    Value::U32(raw) => check_entry(od, dir, MapEntry::from_raw(raw)),
                    _ => Err(AbortCode::LengthMismatch),
                }
            }
        }
        PdoObject::Comm(_, _) => match (sub, value) {
            (1, Value::U32(new)) => {
                let old = od.read_u32(index, 1)?;
                let becomes_valid = new & COB_INVALID == 0;
                let id = (new & 0x7FF) as u16;
                if new & COB_EXTENDED != 0 {
                    return Err(AbortCode::InvalidValue);
                }
                if becomes_valid {
                    let was_valid = old & COB_INVALID == 0;
                    if was_valid && (old & 0x1FFF_FFFF) != (new & 0x1FFF_FFFF) {
                        return Err(AbortCode::InvalidValue);
                    }
                    if cob::is_restricted(id) || new & 0x1FFF_F800 != 0 {
                        return Err(AbortCode::InvalidValue);
                    }
                }
                Ok(())
            }
            (2, Value::U8(t)) => match TransmissionType::try_from(t) {
                Ok(tt) if tt.is_synchronous() || tt.is_event() => Ok(()),
                _ => Err(AbortCode::InvalidValue),
            },
            (3, _) => {
                if is_valid(od, index)? {
                    Err(AbortCode::InvalidValue)
                } else {
                    Ok(())
                }
            }
            _ => Ok(()),
        },
    }
}
