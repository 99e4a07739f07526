//! SDO (CiA 301 §7.2.4): expedited and segmented upload/download between a client (the
//! master, on 0x600 + node) and the server in a node (answering on 0x580 + node).
//! Block transfer is not implemented; block requests are aborted with
//! [`AbortCode::InvalidCommand`].
//!
//! Every request and response is 8 bytes; byte 0 is the command specifier, bytes 1–3 the
//! multiplexer (index LE, sub-index) in initiate and abort frames, the rest data.

mod client;
mod server;

pub use client::{SdoClient, SdoClientError, SdoClientEvent, SdoFailure};
pub use server::SdoServer;

use crate::abort::AbortCode;
use crate::od::{DataType, ObjectDictionary, Value};

/// Default time an SDO peer waits for the other side (python `canopen` waits 0.3 s).
pub const DEFAULT_TIMEOUT: tether_hal::time::Duration =
    tether_hal::time::Duration::from_millis(500);

/// Longest object one transfer carries (client and server buffer, bytes).
pub const SDO_BUFFER_LEN: usize = 64;

/// An object address: index and sub-index.
#[derive(Clone, Copy, PartialEq, Eq, Debug, Hash, PartialOrd, Ord)]
pub struct ObjectAddr {
    /// Index.
    pub index: u16,
    /// Sub-index.
    pub sub: u8,
}

impl ObjectAddr {
    /// `index:sub`.
    pub const fn new(index: u16, sub: u8) -> Self {
        ObjectAddr { index, sub }
    }

    fn from_frame(d: &[u8; 8]) -> Self {
        ObjectAddr {
            index: u16::from_le_bytes([d[1], d[2]]),
            sub: d[3],
        }
    }

    fn write_to(self, d: &mut [u8; 8]) {
        d[1..3].copy_from_slice(&self.index.to_le_bytes());
        d[3] = self.sub;
    }
}

impl core::fmt::Display for ObjectAddr {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "0x{:04X}:{}", self.index, self.sub)
    }
}

// Command specifiers (the top three bits of byte 0).
const CCS_DOWNLOAD_SEGMENT: u8 = 0;
const CCS_INITIATE_DOWNLOAD: u8 = 1;
const CCS_INITIATE_UPLOAD: u8 = 2;
const CCS_UPLOAD_SEGMENT: u8 = 3;
const CS_ABORT: u8 = 4;
const SCS_UPLOAD_SEGMENT: u8 = 0;
const SCS_DOWNLOAD_SEGMENT: u8 = 1;
const SCS_INITIATE_UPLOAD: u8 = 2;
const SCS_INITIATE_DOWNLOAD: u8 = 3;

const TOGGLE: u8 = 0x10;

/// An abort frame's data.
fn abort_data(addr: ObjectAddr, code: AbortCode) -> [u8; 8] {
    let mut d = [0u8; 8];
    d[0] = CS_ABORT << 5;
    addr.write_to(&mut d);
    d[4..].copy_from_slice(&(code as u32).to_le_bytes());
    d
}

/// A segment's data: command byte with toggle, unused-byte count and last flag, then up to
/// 7 bytes (the rest zero). `cs` is the specifier in bits 7–5.
fn segment_data(cs: u8, toggle: bool, chunk: &[u8], last: bool) -> [u8; 8] {
    let mut d = [0u8; 8];
    let n = chunk.len().min(7);
    d[0] = (cs << 5) | if toggle { TOGGLE } else { 0 } | (((7 - n) as u8) << 1) | last as u8;
    d[1..1 + n].copy_from_slice(&chunk[..n]);
    d
}

/// Where an SDO server reads and writes objects. The [`ObjectDictionary`] is one; a node
/// wraps it to add rules of its own (PDO mapping, NMT state, side effects).
pub trait SdoBackend {
    /// Copy the object into `out` and return its length ([`AbortCode::OutOfMemory`] if it
    /// does not fit).
    fn upload(&mut self, addr: ObjectAddr, out: &mut [u8]) -> Result<usize, AbortCode>;

    /// Refuse a download early, at its initiate request, when it can never succeed
    /// (no object, read-only, wrong size). `size` is the announced size, if any.
    fn begin_download(&mut self, addr: ObjectAddr, size: Option<usize>) -> Result<(), AbortCode>;

    /// Store a complete download.
    fn download(&mut self, addr: ObjectAddr, data: &[u8]) -> Result<(), AbortCode>;

    /// The object's size, used for expedited downloads that do not indicate one.
    fn size(&self, addr: ObjectAddr) -> Option<usize>;
}

impl<const N: usize, const B: usize> SdoBackend for ObjectDictionary<N, B> {
    fn upload(&mut self, addr: ObjectAddr, out: &mut [u8]) -> Result<usize, AbortCode> {
        self.sdo_read(addr.index, addr.sub, out)
    }

    fn begin_download(&mut self, addr: ObjectAddr, size: Option<usize>) -> Result<(), AbortCode> {
        begin_download_checks(self, addr, size)
    }

    fn download(&mut self, addr: ObjectAddr, data: &[u8]) -> Result<(), AbortCode> {
        self.sdo_write(addr.index, addr.sub, data)
    }

    fn size(&self, addr: ObjectAddr) -> Option<usize> {
        self.desc(addr.index, addr.sub).ok()?.data_type.size()
    }
}

/// The checks an [`ObjectDictionary`] can make on an initiate-download request.
pub fn begin_download_checks<const N: usize, const B: usize>(
    od: &ObjectDictionary<N, B>,
    addr: ObjectAddr,
    size: Option<usize>,
) -> Result<(), AbortCode> {
    let d = od.desc(addr.index, addr.sub)?;
    if !d.access.writable() {
        return Err(AbortCode::ReadOnly);
    }
    match (d.data_type.size(), size) {
        (Some(n), Some(s)) if s > n => Err(AbortCode::LengthTooHigh),
        (Some(n), Some(s)) if s < n => Err(AbortCode::LengthTooLow),
        (None, Some(s)) if s > d.capacity as usize => Err(AbortCode::LengthTooHigh),
        _ => Ok(()),
    }
}

/// Bytes read by an SDO upload.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct SdoData {
    buf: [u8; SDO_BUFFER_LEN],
    len: u8,
}

impl SdoData {
    /// Copy of `bytes` (at most [`SDO_BUFFER_LEN`]; longer input is cut).
    pub fn new(bytes: &[u8]) -> Self {
        let n = bytes.len().min(SDO_BUFFER_LEN);
        let mut buf = [0u8; SDO_BUFFER_LEN];
        buf[..n].copy_from_slice(&bytes[..n]);
        SdoData { buf, len: n as u8 }
    }

    /// The bytes.
    pub fn as_slice(&self) -> &[u8] {
        &self.buf[..self.len as usize]
    }

    /// The bytes as a little-endian integer, if there are 1 to 4 of them.
    pub fn as_u32(&self) -> Option<u32> {
        let n = self.len as usize;
        if n == 0 || n > 4 {
            return None;
        }
        let mut le = [0u8; 4];
        le[..n].copy_from_slice(&self.buf[..n]);
        Some(u32::from_le_bytes(le))
    }

    /// The bytes as a value of type `ty`, if the length is that type's size.
    pub fn value(&self, ty: DataType) -> Option<Value> {
        (ty.size() == Some(self.len as usize))
            .then(|| self.as_u32())
            .flatten()
            .and_then(|raw| Value::from_raw(ty, raw))
    }
}

impl core::fmt::Debug for SdoData {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "SdoData({:02X?})", self.as_slice())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codec_helpers_follow_cia_301() {
        let a = abort_data(ObjectAddr::new(0x1018, 2), AbortCode::NoSuchSubIndex);
        assert_eq!(a, [0x80, 0x18, 0x10, 0x02, 0x11, 0x00, 0x09, 0x06]);
        // Last upload segment, toggle 1, 3 bytes: 0001 1001 = 0x19.
        let s = segment_data(SCS_UPLOAD_SEGMENT, true, &[1, 2, 3], true);
        assert_eq!(s, [0x19, 1, 2, 3, 0, 0, 0, 0]);
        // Full download segment, toggle 0, not last: 0x00.
        assert_eq!(
            segment_data(CCS_DOWNLOAD_SEGMENT, false, &[9; 7], false)[0],
            0x00
        );
        // Empty last segment: n = 7, c = 1 → 0x0F.
        assert_eq!(
            segment_data(CCS_DOWNLOAD_SEGMENT, false, &[], true)[0],
            0x0F
        );
    }

    #[test]
    fn sdo_data_views() {
        let d = SdoData::new(&[0x92, 0x01, 0x02, 0x00]);
        assert_eq!(d.as_u32(), Some(0x0002_0192));
        assert_eq!(d.value(DataType::Unsigned32), Some(Value::U32(0x0002_0192)));
        assert_eq!(d.value(DataType::Unsigned16), None);
        assert_eq!(SdoData::new(&[]).as_u32(), None);
        assert_eq!(SdoData::new(&[0; 100]).as_slice().len(), SDO_BUFFER_LEN);
    }
}
