//! The fuzz targets' harnesses ([`targets`]) and what they share: a byte reader for the input formats, a frame type
//! that can carry what a real bus delivers (extended ids, remote frames, FD lengths), the
//! drive's object dictionary, and the SDO response oracle.
//!
//! Every target reads its input as a flat byte format (documented in `fuzz/README.md`) so
//! seed corpora are literal CAN frames, not serialised Rust values.

pub mod targets;

use tether_canopen::od::{self, ObjectDictionary};
use tether_canopen::slave::SlaveNode;
use tether_canopen::{AbortCode, CanMsg, NodeId};
use tether_firmware_sim::drive::objects::{DRIVE_OBJECTS, ENTRIES};
use tether_hal::can::{Frame, Id};

/// Node id the SDO and PDO targets talk to.
pub const NODE: u8 = 3;

/// The drive node id as a [`NodeId`].
pub fn node() -> NodeId {
    NodeId::new(NODE).expect("3 is a node id")
}

/// The drive firmware's object dictionary with its validator (CiA 402 modes, 0x1006 in
/// whole loop steps), as the firmware builds it.
pub fn drive_od() -> ObjectDictionary<ENTRIES, 0> {
    let mut od = od::ObjectDictionary::new(&DRIVE_OBJECTS, node()).expect("drive OD builds");
    od.set_validator(Some(tether_firmware_sim::drive::objects::validate_write));
    od
}

/// A booted slave node over the drive's dictionary, its boot-up frame drained.
pub fn drive_node() -> SlaveNode<ENTRIES, 0> {
    let mut n = SlaveNode::new(drive_od());
    n.boot(tether_canopen::Instant::ZERO);
    while n.poll_transmit_msg().is_some() {}
    n
}

/// Reads an input front to back; past the end every read gives zeros.
pub struct Bytes<'a> {
    rest: &'a [u8],
}

impl<'a> Bytes<'a> {
    /// A reader over `data`.
    pub fn new(data: &'a [u8]) -> Self {
        Bytes { rest: data }
    }

    /// True when nothing is left.
    pub fn is_empty(&self) -> bool {
        self.rest.is_empty()
    }

    /// One byte.
    pub fn u8(&mut self) -> u8 {
        let (b, rest) = self
            .rest
            .split_first()
            .map_or((0, &[][..]), |(b, r)| (*b, r));
        self.rest = rest;
        b
    }

    /// A little-endian u16.
    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.array())
    }

    /// A little-endian u32.
    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.array())
    }

    /// `N` bytes.
    pub fn array<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        for b in &mut out {
            *b = self.u8();
        }
        out
    }

    /// Up to `n` bytes (fewer at the end).
    pub fn take(&mut self, n: usize) -> &'a [u8] {
        let n = n.min(self.rest.len());
        let (a, b) = self.rest.split_at(n);
        self.rest = b;
        a
    }

    /// Everything left.
    pub fn rest(&mut self) -> &'a [u8] {
        core::mem::take(&mut self.rest)
    }
}

/// A frame as a socket may deliver it: any id kind, remote or data, up to 64 bytes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BusFrame {
    /// Id.
    pub id: Id,
    /// Data (ignored for remote frames).
    pub data: Vec<u8>,
    /// Remote request.
    pub remote: bool,
    /// DLC of a remote frame.
    pub dlc: usize,
}

impl Frame for BusFrame {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        (data.len() <= 8).then(|| BusFrame {
            id: id.into(),
            data: data.to_vec(),
            remote: false,
            dlc: data.len(),
        })
    }
    fn new_remote(id: impl Into<Id>, dlc: usize) -> Option<Self> {
        (dlc <= 8).then(|| BusFrame {
            id: id.into(),
            data: Vec::new(),
            remote: true,
            dlc,
        })
    }
    fn is_extended(&self) -> bool {
        matches!(self.id, Id::Extended(_))
    }
    fn is_remote_frame(&self) -> bool {
        self.remote
    }
    fn id(&self) -> Id {
        self.id
    }
    fn dlc(&self) -> usize {
        if self.remote {
            self.dlc
        } else {
            self.data.len()
        }
    }
    fn data(&self) -> &[u8] {
        if self.remote {
            &[]
        } else {
            &self.data
        }
    }
}

/// The raw abort code of an abort frame's data, if it is one CiA 301 defines.
pub fn abort_code(r: &[u8; 8]) -> Result<AbortCode, String> {
    let raw = u32::from_le_bytes([r[4], r[5], r[6], r[7]]);
    AbortCode::try_from(raw).map_err(|_| format!("abort code 0x{raw:08X} is not CiA 301's"))
}

/// Check one SDO response `r` against its request `d` (both padded to 8 bytes): the
/// response is the request's own kind (or an abort with a CiA 301 code), and initiate
/// responses and aborts of initiates name the requested object.
pub fn check_sdo_response(d: &[u8; 8], r: &CanMsg, server_tx: u16) -> Result<(), String> {
    if r.id() != server_tx {
        return Err(format!(
            "response on 0x{:03X}, not 0x{server_tx:03X}",
            r.id()
        ));
    }
    if r.len() != 8 {
        return Err(format!("response has {} bytes", r.len()));
    }
    let p = r.padded();
    let ccs = d[0] >> 5;
    let scs = p[0] >> 5;
    let mux_same = p[1..4] == d[1..4];
    if scs == 4 {
        let code = abort_code(&p)?;
        if matches!(ccs, 1 | 2) && !mux_same {
            return Err("abort of an initiate names another object".into());
        }
        if ccs >= 5 && code != AbortCode::InvalidCommand {
            return Err(format!(
                "ccs {ccs} aborted with {code:?}, not InvalidCommand"
            ));
        }
        return Ok(());
    }
    let want = match ccs {
        0 => 1, // download segment → download segment response
        1 => 3, // initiate download → initiate download response
        2 => 2, // initiate upload → initiate upload response
        3 => 0, // upload segment → upload segment
        _ => return Err(format!("ccs {ccs} answered with scs {scs}, not an abort")),
    };
    if scs != want {
        return Err(format!("ccs {ccs} answered with scs {scs}, want {want}"));
    }
    match ccs {
        0 if (p[0] != (0x20 | (d[0] & 0x10)) || p[1..] != [0; 7]) => {
            return Err(format!("bad download segment response {p:02X?}"));
        }
        1 if (p[0] != 0x60 || !mux_same || p[4..] != [0; 4]) => {
            return Err(format!("bad initiate download response {p:02X?}"));
        }
        2 => {
            if !mux_same || p[0] & 0x01 == 0 {
                return Err(format!("bad initiate upload response {p:02X?}"));
            }
            if p[0] & 0x02 == 0 {
                let size = u32::from_le_bytes([p[4], p[5], p[6], p[7]]);
                if size as usize > tether_canopen::sdo::SDO_BUFFER_LEN || (1..=4).contains(&size) {
                    return Err(format!("segmented upload announces {size} bytes"));
                }
            }
        }
        3 if p[0] & 0x10 != d[0] & 0x10 => {
            return Err("upload segment toggle differs from the request's".into());
        }
        _ => {}
    }
    Ok(())
}

/// The bytes an expedited initiate-upload response carries.
pub fn expedited_upload_data(p: &[u8; 8]) -> &[u8] {
    let n = 4 - usize::from((p[0] >> 2) & 0x03);
    &p[4..4 + n]
}

/// Reference bit reader (independent of the crate's): `bits` bits at bit `pos`, LSB first.
pub fn ref_get_bits(buf: &[u8], pos: usize, bits: usize) -> u64 {
    let mut v = 0u64;
    for i in 0..bits {
        let at = pos + i;
        let bit = (buf.get(at / 8).copied().unwrap_or(0) >> (at % 8)) & 1;
        v |= u64::from(bit) << i;
    }
    v
}
