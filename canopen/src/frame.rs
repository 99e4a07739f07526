//! [`CanMsg`]: the crate's internal copy of a classic CAN data frame.
//!
//! Services work on this small `Copy` value so that no struct is generic over the frame
//! type; the node surfaces convert at their edges with [`CanMsg::from_frame`] and
//! [`CanMsg::to_frame`], generic over any `embedded_can::Frame` at the method level.

use tether_hal::can::{standard_raw, Frame, StandardId};

/// A classic CAN data frame with an 11-bit id and up to 8 data bytes.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct CanMsg {
    id: u16,
    len: u8,
    data: [u8; 8],
}

impl CanMsg {
    /// A frame with id `id` (≤ 0x7FF) and `data` (≤ 8 bytes); `None` otherwise.
    pub fn new(id: u16, data: &[u8]) -> Option<Self> {
        if id > 0x7FF || data.len() > 8 {
            return None;
        }
        let mut buf = [0u8; 8];
        buf[..data.len()].copy_from_slice(data);
        Some(CanMsg {
            id,
            len: data.len() as u8,
            data: buf,
        })
    }

    /// A frame from a full 8-byte buffer of which the first `len` bytes count.
    ///
    /// Crate-internal: callers guarantee `id <= 0x7FF` and `len <= 8` (both are named
    /// constants or masked values at every call site); out-of-range values are clamped.
    pub(crate) const fn from_parts(id: u16, data: [u8; 8], len: usize) -> Self {
        CanMsg {
            id: id & 0x7FF,
            len: if len > 8 { 8 } else { len as u8 },
            data,
        }
    }

    /// The 11-bit COB-ID.
    pub const fn id(&self) -> u16 {
        self.id
    }

    /// The data bytes.
    pub fn data(&self) -> &[u8] {
        &self.data[..self.len as usize]
    }

    /// The data zero-padded to 8 bytes (SDO and EMCY decode from this).
    pub const fn padded(&self) -> [u8; 8] {
        self.data
    }

    /// Number of data bytes.
    pub const fn len(&self) -> usize {
        self.len as usize
    }

    /// True for a frame with no data bytes.
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Copy a received frame. `None` for frames CANopen ignores: extended ids, remote
    /// frames and data longer than 8 bytes (CAN FD is not handled by these cores).
    pub fn from_frame<F: Frame>(frame: &F) -> Option<Self> {
        if frame.is_remote_frame() {
            return None;
        }
        let id = standard_raw(frame.id())?;
        CanMsg::new(id, frame.data())
    }

    /// Build a frame of the caller's type. `None` only if `F` refuses a standard id with
    /// ≤ 8 bytes, which no classic frame type does.
    pub fn to_frame<F: Frame>(&self) -> Option<F> {
        let id = StandardId::new(self.id)?;
        F::new(id, self.data())
    }
}

/// `CanMsg` is itself a (classic, standard-id, data-only) `embedded_can::Frame`, so cores
/// can be wired to each other directly in tests and in-process simulation.
impl Frame for CanMsg {
    fn new(id: impl Into<tether_hal::can::Id>, data: &[u8]) -> Option<Self> {
        CanMsg::new(standard_raw(id.into())?, data)
    }

    /// CANopen cores use no remote frames.
    fn new_remote(_id: impl Into<tether_hal::can::Id>, _dlc: usize) -> Option<Self> {
        None
    }

    fn is_extended(&self) -> bool {
        false
    }

    fn is_remote_frame(&self) -> bool {
        false
    }

    fn id(&self) -> tether_hal::can::Id {
        // Invariant: `id` is at most 0x7FF by construction.
        tether_hal::can::Id::Standard(StandardId::new(self.id).unwrap_or(StandardId::ZERO))
    }

    fn dlc(&self) -> usize {
        self.len as usize
    }

    fn data(&self) -> &[u8] {
        &self.data[..self.len as usize]
    }
}

impl core::fmt::Debug for CanMsg {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:03X} [{}]", self.id, self.len)?;
        for b in self.data() {
            write!(f, " {b:02X}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn new_rejects_long_ids_and_payloads() {
        assert!(CanMsg::new(0x800, &[]).is_none());
        assert!(CanMsg::new(0x7FF, &[0; 9]).is_none());
        let m = CanMsg::new(0x181, &[1, 2, 3]).unwrap();
        assert_eq!(m.id(), 0x181);
        assert_eq!(m.data(), &[1, 2, 3]);
        assert_eq!(m.padded(), [1, 2, 3, 0, 0, 0, 0, 0]);
        assert_eq!(m.len(), 3);
    }

    #[test]
    fn from_parts_clamps() {
        let m = CanMsg::from_parts(0xFFFF, [9; 8], 12);
        assert_eq!(m.id(), 0x7FF);
        assert_eq!(m.len(), 8);
    }
}
