//! Packing mapped values into PDO bytes and back: little-endian, least significant bit
//! first, entries back to back in mapping order (CiA 301 §7.4.7.2).

use crate::abort::AbortCode;
use crate::od::{DataType, ObjectDictionary, Slot};

use super::{PdoConfig, PdoError, MAX_ENTRIES};

/// Write the low `bits` of `value` at bit `pos` of `buf` (caller keeps pos + bits ≤ 64).
fn put_bits(buf: &mut [u8; 8], pos: usize, bits: usize, value: u32) {
    if pos.is_multiple_of(8) && bits.is_multiple_of(8) {
        let start = pos / 8;
        let n = bits / 8;
        buf[start..start + n].copy_from_slice(&value.to_le_bytes()[..n]);
        return;
    }
    for i in 0..bits {
        let (byte, bit) = ((pos + i) / 8, (pos + i) % 8);
        if value >> i & 1 != 0 {
            buf[byte] |= 1 << bit;
        } else {
            buf[byte] &= !(1 << bit);
        }
    }
}

/// Read `bits` bits at bit `pos` of `buf` (caller keeps pos + bits ≤ 64).
fn get_bits(buf: &[u8; 8], pos: usize, bits: usize) -> u32 {
    if pos.is_multiple_of(8) && bits.is_multiple_of(8) {
        let start = pos / 8;
        let mut le = [0u8; 4];
        le[..bits / 8].copy_from_slice(&buf[start..start + bits / 8]);
        return u32::from_le_bytes(le);
    }
    (0..bits).fold(0u32, |acc, i| {
        let (byte, bit) = ((pos + i) / 8, (pos + i) % 8);
        acc | (u32::from(buf[byte] >> bit & 1) << i)
    })
}

/// Check lengths: every entry 1–32 bits, 64 in total.
fn layout_ok(cfg: &PdoConfig) -> Result<(), PdoError> {
    let mut total = 0usize;
    for e in cfg.mapped() {
        if e.bits == 0 || e.bits > 32 {
            return Err(PdoError::Object(AbortCode::NotMappable));
        }
        total += usize::from(e.bits);
    }
    if total > 64 {
        return Err(PdoError::Object(AbortCode::MappingTooLong));
    }
    Ok(())
}

/// Where one mapped entry's object is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Place {
    /// A dummy entry (index 0x0001–0x0007): no object.
    Dummy,
    /// Found.
    At(Slot),
    /// Not in the dictionary: what a lookup by index answers.
    Missing(AbortCode),
}

/// Where a PDO's mapped objects sit in the dictionary, found once per configuration, for
/// [`pack_located`] and [`unpack_located`]: a node packs its TPDOs and unpacks its RPDOs
/// every SYNC, and each entry would otherwise be a search. Valid for the configuration
/// it was found for and every dictionary with the same descriptor table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Located {
    places: [Place; MAX_ENTRIES],
}

impl Located {
    /// Nothing found (for a PDO without a configuration).
    pub const NONE: Located = Located {
        places: [Place::Dummy; MAX_ENTRIES],
    };

    /// The places of `cfg`'s entries in `od`.
    pub fn find<const N: usize, const B: usize>(
        od: &ObjectDictionary<N, B>,
        cfg: &PdoConfig,
    ) -> Self {
        let mut places = [Place::Dummy; MAX_ENTRIES];
        for (p, e) in places.iter_mut().zip(cfg.mapped()) {
            if DataType::dummy(e.index).is_none() {
                *p = match od.slot_of(e.index, e.sub) {
                    Ok(s) => Place::At(s),
                    Err(a) => Place::Missing(a),
                };
            }
        }
        Located { places }
    }
}

/// [`pack`] with the entries [`Located`] beforehand.
pub fn pack_located<const N: usize, const B: usize>(
    od: &ObjectDictionary<N, B>,
    cfg: &PdoConfig,
    at: &Located,
) -> Result<([u8; 8], usize), PdoError> {
    layout_ok(cfg)?;
    let mut buf = [0u8; 8];
    let mut pos = 0usize;
    for (e, place) in cfg.mapped().iter().zip(&at.places) {
        let raw = match *place {
            Place::Dummy => 0,
            Place::At(s) => od.raw_at(s)?,
            Place::Missing(a) => return Err(a.into()),
        };
        put_bits(&mut buf, pos, e.bits.into(), raw);
        pos += usize::from(e.bits);
    }
    Ok((buf, pos.div_ceil(8)))
}

/// [`unpack`] with the entries [`Located`] beforehand.
pub fn unpack_located<const N: usize, const B: usize>(
    od: &mut ObjectDictionary<N, B>,
    cfg: &PdoConfig,
    at: &Located,
    data: &[u8],
) -> Result<(), PdoError> {
    layout_ok(cfg)?;
    let mapped = cfg.len_bytes();
    if data.len() < mapped {
        return Err(PdoError::TooShort {
            mapped,
            got: data.len(),
        });
    }
    let mut buf = [0u8; 8];
    let n = data.len().min(8);
    buf[..n].copy_from_slice(&data[..n]);
    // First pass: every target exists and is a scalar, so the second cannot fail halfway.
    for place in at.places.iter().take(cfg.mapped().len()) {
        match *place {
            Place::Dummy => {}
            Place::At(s) => {
                od.raw_at(s)?;
            }
            Place::Missing(a) => return Err(a.into()),
        }
    }
    let mut pos = 0usize;
    for (e, place) in cfg.mapped().iter().zip(&at.places) {
        if let Place::At(s) = *place {
            od.set_raw_at(s, get_bits(&buf, pos, e.bits.into()))?;
        }
        pos += usize::from(e.bits);
    }
    Ok(())
}

/// The frame bytes of PDO `cfg`, sampled from `od`; dummy entries send zeros.
pub fn pack<const N: usize, const B: usize>(
    od: &ObjectDictionary<N, B>,
    cfg: &PdoConfig,
) -> Result<([u8; 8], usize), PdoError> {
    pack_located(od, cfg, &Located::find(od, cfg))
}

/// Store received PDO `data` into `od` per `cfg`: all entries or none. Bytes beyond the
/// mapping are ignored; fewer bytes than mapped is [`PdoError::TooShort`].
pub fn unpack<const N: usize, const B: usize>(
    od: &mut ObjectDictionary<N, B>,
    cfg: &PdoConfig,
    data: &[u8],
) -> Result<(), PdoError> {
    let at = Located::find(od, cfg);
    unpack_located(od, cfg, &at, data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bits_round_trip_at_any_alignment() {
        for pos in 0..40 {
            for bits in [1usize, 3, 8, 13, 16, 24, 32] {
                if pos + bits > 64 {
                    continue;
                }
                let mut buf = [0xA5u8; 8];
                let v = 0xDEAD_BEEFu32
                    & if bits == 32 {
                        u32::MAX
                    } else {
                        (1 << bits) - 1
                    };
                put_bits(&mut buf, pos, bits, v);
                assert_eq!(get_bits(&buf, pos, bits), v, "pos {pos} bits {bits}");
                // Bits outside the field are untouched.
                let mut check = buf;
                put_bits(&mut check, pos, bits, 0);
                let mut orig = [0xA5u8; 8];
                put_bits(&mut orig, pos, bits, 0);
                assert_eq!(check, orig);
            }
        }
    }

    #[test]
    fn little_endian_lsb_first() {
        let mut buf = [0u8; 8];
        put_bits(&mut buf, 0, 16, 0x1234);
        put_bits(&mut buf, 16, 1, 1);
        put_bits(&mut buf, 17, 7, 0x7F);
        assert_eq!(buf[..3], [0x34, 0x12, 0xFF]);
    }
}
