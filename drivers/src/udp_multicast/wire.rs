//! One CAN frame ⇄ one datagram, as python-can 4.x's `udp_multicast` interface writes and
//! reads them (`can/interfaces/udp_multicast/utils.py`, 4.6.1): a msgpack map of eleven
//! keys, `msgpack.packb(…, use_bin_type=True)`. Pure functions, no I/O.
//!
//! The map, in python-can's key order and with its wire types:
//!
//! | key | type | what |
//! | --- | --- | --- |
//! | `timestamp` | float 64 | the sender's `Message.timestamp` (s); every receiver, python-can's and ours, replaces it with its own receive time |
//! | `arbitration_id` | int | 11- or 29-bit id; for an error frame, its error class bits |
//! | `is_extended_id` | bool | 29-bit id (python-can's default when the key is missing: true) |
//! | `is_remote_frame`, `is_error_frame` | bool | |
//! | `channel` | nil | python-can sends whatever the message carried (usually nil); ignored on receive |
//! | `dlc` | int | python-can's meaning: the data length in **bytes** (up to 64 for FD), the requested length of a remote frame |
//! | `data` | bin | the payload (empty for remote frames) |
//! | `is_fd`, `bitrate_switch`, `error_state_indicator` | bool | CAN FD flags |
//!
//! [`encode_datagram`] writes exactly that, byte for byte what python-can writes for the same
//! message (a test pins the bytes). [`decode_datagram`] accepts what python-can's receiver
//! (`Message(check=True)`) accepts, with two deliberate differences: keys it does not know
//! are ignored (python-can raises `TypeError`), and an FD payload whose length is not a CAN
//! FD length (say 13 bytes) is padded with zeros to the next one (16), as an FD controller
//! would. Everything else python-can refuses is a [`Malformed`] error here: never a panic,
//! whatever the bytes.

use std::fmt;

use rmpv::ValueRef;
use socketcan::id::FdFlags;
use socketcan::{
    CanAnyFrame, CanDataFrame, CanErrorFrame, CanFdFrame, CanRemoteFrame, EmbeddedFrame,
    ExtendedId, Id, StandardId,
};

/// The largest datagram python-can reads (`GeneralPurposeUdpMulticastBus.max_buffer`);
/// longer ones are cut there, so they are refused as [`Malformed::Truncated`].
pub const MAX_DATAGRAM_BYTES: usize = 4096;

/// msgpack nesting allowed (rmpv counts a level per value and per container body; our map of
/// scalars and a byte array needs about five); deeper is refused before it is walked.
const MAX_DEPTH: usize = 16;

/// Why a datagram is not a frame. Each variant names what python-can would also refuse, or
/// what cannot be a CAN frame.
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Malformed {
    /// Not one msgpack value (cut short, a bad marker, or nested too deep).
    NotMsgpack(String),
    /// Bytes after the msgpack value (python's `msgpack.unpackb` raises `ExtraData`).
    TrailingBytes(usize),
    /// Longer than [`MAX_DATAGRAM_BYTES`]: python-can would read it cut short.
    Truncated,
    /// The value is not a map.
    NotAMap,
    /// A key that is not a string.
    NonStringKey,
    /// A known key with a value of the wrong type.
    WrongType(&'static str),
    /// The message python-can's `Message._check` refuses, with its reason.
    Invalid(&'static str),
}

impl fmt::Display for Malformed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Malformed::NotMsgpack(e) => write!(f, "not a msgpack value ({e})"),
            Malformed::TrailingBytes(n) => write!(f, "{n} bytes after the msgpack map"),
            Malformed::Truncated => write!(f, "longer than {MAX_DATAGRAM_BYTES} bytes"),
            Malformed::NotAMap => write!(f, "not a msgpack map"),
            Malformed::NonStringKey => write!(f, "a map key that is not a string"),
            Malformed::WrongType(k) => write!(f, "key `{k}` has a value of the wrong type"),
            Malformed::Invalid(why) => write!(f, "not a valid CAN message: {why}"),
        }
    }
}

impl std::error::Error for Malformed {}

/// A decoded datagram.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decoded {
    /// The frame; `CanAnyFrame::Error` for a datagram with `is_error_frame`.
    pub frame: CanAnyFrame,
    /// The sender's `timestamp` field, s, if it is a number. Informational only: python-can
    /// stamps a received message with its own receive time, and so do we.
    pub sender_timestamp_s: Option<f64>,
}

/// Keys in python-can's order.
const K_TIMESTAMP: &str = "timestamp";
const K_ID: &str = "arbitration_id";
const K_EXTENDED: &str = "is_extended_id";
const K_REMOTE: &str = "is_remote_frame";
const K_ERROR: &str = "is_error_frame";
const K_CHANNEL: &str = "channel";
const K_DLC: &str = "dlc";
const K_DATA: &str = "data";
const K_FD: &str = "is_fd";
const K_BRS: &str = "bitrate_switch";
const K_ESI: &str = "error_state_indicator";

/// The fields of a frame as python-can's `Message` holds them.
struct Fields<'a> {
    id: u32,
    extended: bool,
    remote: bool,
    error: bool,
    dlc: usize,
    data: &'a [u8],
    fd: bool,
    brs: bool,
    esi: bool,
}

fn id_parts(id: Id) -> (u32, bool) {
    match id {
        Id::Standard(s) => (u32::from(s.as_raw()), false),
        Id::Extended(e) => (e.as_raw(), true),
    }
}

fn fields(frame: &CanAnyFrame) -> Fields<'_> {
    let none = |id: u32, extended: bool, data: &[u8]| Fields {
        id,
        extended,
        remote: false,
        error: false,
        dlc: data.len(),
        data: &[],
        fd: false,
        brs: false,
        esi: false,
    };
    match frame {
        CanAnyFrame::Normal(f) => {
            let (id, extended) = id_parts(f.id());
            Fields {
                data: f.data(),
                ..none(id, extended, f.data())
            }
        }
        CanAnyFrame::Remote(f) => {
            let (id, extended) = id_parts(f.id());
            Fields {
                remote: true,
                dlc: f.dlc(),
                ..none(id, extended, &[])
            }
        }
        CanAnyFrame::Fd(f) => {
            let (id, extended) = id_parts(f.id());
            Fields {
                data: f.data(),
                fd: true,
                brs: f.is_brs(),
                esi: f.is_esi(),
                ..none(id, extended, f.data())
            }
        }
        CanAnyFrame::Error(f) => Fields {
            error: true,
            data: f.data(),
            ..none(f.error_bits(), false, f.data())
        },
    }
}

/// The datagram python-can's `pack_message` writes for `frame` whose `Message.timestamp` is
/// `timestamp_s`. Error frames are encoded too (python-can does); the bus refuses to send
/// them, like every transport here.
pub fn encode_datagram(frame: &CanAnyFrame, timestamp_s: f64) -> Vec<u8> {
    let f = fields(frame);
    let map = ValueRef::Map(vec![
        (K_TIMESTAMP.into(), ValueRef::F64(timestamp_s)),
        (K_ID.into(), f.id.into()),
        (K_EXTENDED.into(), ValueRef::Boolean(f.extended)),
        (K_REMOTE.into(), ValueRef::Boolean(f.remote)),
        (K_ERROR.into(), ValueRef::Boolean(f.error)),
        (K_CHANNEL.into(), ValueRef::Nil),
        (K_DLC.into(), f.dlc.into()),
        (K_DATA.into(), ValueRef::Binary(f.data)),
        (K_FD.into(), ValueRef::Boolean(f.fd)),
        (K_BRS.into(), ValueRef::Boolean(f.brs)),
        (K_ESI.into(), ValueRef::Boolean(f.esi)),
    ]);
    // 11 keys of at most 21 bytes, 64 data bytes and scalars: well under 512.
    let mut out = Vec::with_capacity(256);
    // Invariant: `io::Write` for `Vec<u8>` never fails, so neither does msgpack writing into one.
    rmpv::encode::write_value_ref(&mut out, &map).expect("writing to a Vec<u8> cannot fail");
    out
}

/// python's truthiness for the flags python-can packs as bools: nil is false.
fn flag(key: &'static str, v: &ValueRef<'_>) -> Result<bool, Malformed> {
    match v {
        ValueRef::Boolean(b) => Ok(*b),
        ValueRef::Nil => Ok(false),
        _ => Err(Malformed::WrongType(key)),
    }
}

fn uint(key: &'static str, v: &ValueRef<'_>) -> Result<u64, Malformed> {
    match v {
        ValueRef::Integer(i) => match i.as_u64() {
            Some(n) => Ok(n),
            None if i.as_i64().is_some() => Err(Malformed::Invalid(match key {
                K_ID => "arbitration IDs may not be negative",
                _ => "DLC may not be negative",
            })),
            None => Err(Malformed::WrongType(key)),
        },
        _ => Err(Malformed::WrongType(key)),
    }
}

/// The payload: bin (python-can's `bytearray`), an array of byte values, or nil (empty).
enum Payload<'a> {
    Borrowed(&'a [u8]),
    Owned(Vec<u8>),
}

impl Payload<'_> {
    fn bytes(&self) -> &[u8] {
        match self {
            Payload::Borrowed(b) => b,
            Payload::Owned(v) => v,
        }
    }
}

fn payload<'a>(v: &ValueRef<'a>) -> Result<Payload<'a>, Malformed> {
    match v {
        ValueRef::Binary(b) => Ok(Payload::Borrowed(b)),
        ValueRef::Nil => Ok(Payload::Borrowed(&[])),
        ValueRef::Array(items) if items.len() <= 64 => items
            .iter()
            .map(|x| match x {
                ValueRef::Integer(i) => i.as_u64().and_then(|n| u8::try_from(n).ok()),
                _ => None,
            })
            .collect::<Option<Vec<u8>>>()
            .map(Payload::Owned)
            .ok_or(Malformed::WrongType(K_DATA)),
        ValueRef::Array(_) => Err(Malformed::Invalid("more than 64 data bytes")),
        _ => Err(Malformed::WrongType(K_DATA)),
    }
}

/// The frame in a datagram python-can's `udp_multicast` bus sent (or ours did), checked as
/// python-can checks it on receive.
pub fn decode_datagram(datagram: &[u8]) -> Result<Decoded, Malformed> {
    if datagram.len() > MAX_DATAGRAM_BYTES {
        return Err(Malformed::Truncated);
    }
    let mut rest = datagram;
    let value = rmpv::decode::read_value_ref_with_max_depth(&mut rest, MAX_DEPTH)
        .map_err(|e| Malformed::NotMsgpack(e.to_string()))?;
    if !rest.is_empty() {
        return Err(Malformed::TrailingBytes(rest.len()));
    }
    let ValueRef::Map(entries) = value else {
        return Err(Malformed::NotAMap);
    };
    // python-can's `Message` defaults for missing keys; a repeated key: the last one wins,
    // as in the python dict msgpack builds.
    let mut sender_timestamp_s = None;
    let mut id = 0u64;
    let mut extended = true;
    let (mut remote, mut error, mut fd, mut brs, mut esi) = (false, false, false, false, false);
    let mut dlc: Option<u64> = None;
    let mut data = Payload::Borrowed(&[]);
    for (k, v) in &entries {
        let ValueRef::String(k) = k else {
            return Err(Malformed::NonStringKey);
        };
        let Some(k) = k.as_str() else {
            return Err(Malformed::NonStringKey);
        };
        match k {
            K_TIMESTAMP => {
                sender_timestamp_s = match v {
                    ValueRef::F64(t) => Some(*t),
                    ValueRef::F32(t) => Some(f64::from(*t)),
                    ValueRef::Integer(i) => i.as_f64(),
                    _ => None,
                }
            }
            K_ID => id = uint(K_ID, v)?,
            K_EXTENDED => extended = flag(K_EXTENDED, v)?,
            K_REMOTE => remote = flag(K_REMOTE, v)?,
            K_ERROR => error = flag(K_ERROR, v)?,
            K_CHANNEL => {}
            K_DLC => {
                dlc = match v {
                    ValueRef::Nil => None,
                    v => Some(uint(K_DLC, v)?),
                }
            }
            K_DATA => data = payload(v)?,
            K_FD => fd = flag(K_FD, v)?,
            K_BRS => brs = flag(K_BRS, v)?,
            K_ESI => esi = flag(K_ESI, v)?,
            _ => {}
        }
    }
    let data = data.bytes();
    let dlc = match dlc {
        Some(n) => usize::try_from(n).map_err(|_| Malformed::Invalid("DLC out of range"))?,
        None => data.len(),
    };
    // python-can's `Message._check`, in its order.
    if remote && error {
        return Err(Malformed::Invalid(
            "a message cannot be a remote and an error frame at the same time",
        ));
    }
    if remote && fd {
        return Err(Malformed::Invalid("CAN FD does not support remote frames"));
    }
    let limit = if extended { 0x2000_0000 } else { 0x800 };
    if id >= limit {
        return Err(Malformed::Invalid(if extended {
            "extended arbitration IDs must be less than 2^29"
        } else {
            "normal arbitration IDs must be less than 2^11"
        }));
    }
    if dlc > if fd { 64 } else { 8 } {
        return Err(Malformed::Invalid(if fd {
            "DLC should be <= 64 for CAN FD frames"
        } else {
            "DLC should be <= 8 for normal CAN frames"
        }));
    }
    if remote {
        if !data.is_empty() {
            return Err(Malformed::Invalid("remote frames may not carry any data"));
        }
    } else if dlc != data.len() {
        return Err(Malformed::Invalid(
            "the DLC and the length of the data must match up for non remote frames",
        ));
    }
    if !fd && (brs || esi) {
        return Err(Malformed::Invalid(
            "bitrate switch and error state indicator are only allowed for CAN FD frames",
        ));
    }
    // Checked above: below 2^29 (extended) or 2^11 (standard).
    let raw = id as u32;
    let can_id = if extended {
        ExtendedId::new(raw).map(Id::Extended)
    } else {
        u16::try_from(raw)
            .ok()
            .and_then(StandardId::new)
            .map(Id::Standard)
    }
    .ok_or(Malformed::Invalid("arbitration ID out of range"))?;
    let frame: Option<CanAnyFrame> = if error {
        CanErrorFrame::new_error(raw, data)
            .ok()
            .map(CanAnyFrame::Error)
    } else if remote {
        CanRemoteFrame::new_remote(can_id, dlc).map(CanAnyFrame::Remote)
    } else if fd {
        let mut flags = FdFlags::empty();
        flags.set(FdFlags::BRS, brs);
        flags.set(FdFlags::ESI, esi);
        CanFdFrame::with_flags(can_id, data, flags).map(CanAnyFrame::Fd)
    } else {
        CanDataFrame::new(can_id, data).map(CanAnyFrame::Normal)
    };
    let frame = frame.ok_or(Malformed::Invalid("more data than the frame kind carries"))?;
    Ok(Decoded {
        frame,
        sender_timestamp_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn hex(s: &str) -> Vec<u8> {
        (0..s.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
            .collect()
    }

    fn classic(id: u16, data: &[u8]) -> CanAnyFrame {
        CanDataFrame::new(StandardId::new(id).unwrap(), data)
            .unwrap()
            .into()
    }

    /// Written by python-can 4.6.1 + msgpack 1.1.2:
    /// `pack_message(can.Message(arbitration_id=0x123, data=[1, 2, 3], is_extended_id=False))`.
    const PY_CLASSIC: &str = "8ba974696d657374616d70cb0000000000000000ae6172626974726174696f6e5f6964cd0123ae69735f657874656e6465645f6964c2af69735f72656d6f74655f6672616d65c2ae69735f6572726f725f6672616d65c2a76368616e6e656cc0a3646c6303a464617461c403010203a569735f6664c2ae626974726174655f737769746368c2b56572726f725f73746174655f696e64696361746f72c2";
    /// `pack_message(can.Message(arbitration_id=0x123, data=bytes(12), is_fd=True,
    /// bitrate_switch=True))` (an extended id: python-can's default).
    const PY_FD: &str = "8ba974696d657374616d70cb0000000000000000ae6172626974726174696f6e5f6964cd0123ae69735f657874656e6465645f6964c3af69735f72656d6f74655f6672616d65c2ae69735f6572726f725f6672616d65c2a76368616e6e656cc0a3646c630ca464617461c40c000000000000000000000000a569735f6664c3ae626974726174655f737769746368c3b56572726f725f73746174655f696e64696361746f72c2";

    #[test]
    fn a_classic_frame_is_the_bytes_python_can_writes() {
        assert_eq!(
            encode_datagram(&classic(0x123, &[1, 2, 3]), 0.0),
            hex(PY_CLASSIC)
        );
        let d = decode_datagram(&hex(PY_CLASSIC)).unwrap();
        assert_eq!(d.frame, classic(0x123, &[1, 2, 3]));
        assert_eq!(d.sender_timestamp_s, Some(0.0));
    }

    #[test]
    fn python_cans_fd_frame_decodes_with_its_flags() {
        let d = decode_datagram(&hex(PY_FD)).unwrap();
        let CanAnyFrame::Fd(f) = d.frame else {
            panic!("{:?}", d.frame)
        };
        assert_eq!(f.id(), Id::Extended(ExtendedId::new(0x123).unwrap()));
        assert_eq!(f.data(), &[0u8; 12][..]);
        assert!(f.is_brs() && !f.is_esi());
        // And back: byte for byte.
        assert_eq!(encode_datagram(&d.frame, 0.0), hex(PY_FD));
    }

    #[test]
    fn an_fd_payload_of_no_fd_length_is_padded_like_a_controller_would() {
        let mut map = ValueRef::Map(vec![
            (K_FD.into(), ValueRef::Boolean(true)),
            (K_DATA.into(), ValueRef::Binary(&[7u8; 13])),
        ]);
        let mut b = Vec::new();
        rmpv::encode::write_value_ref(&mut b, &map).unwrap();
        let d = decode_datagram(&b).unwrap();
        assert_eq!(d.frame.data().len(), 16);
        assert_eq!(&d.frame.data()[13..], &[0, 0, 0]);
        // Missing keys take python-can's defaults: an extended id 0, no timestamp.
        assert_eq!(d.frame.id(), Id::Extended(ExtendedId::new(0).unwrap()));
        assert_eq!(d.sender_timestamp_s, None);
        // A list of byte values is data too; unknown keys are ignored.
        if let ValueRef::Map(m) = &mut map {
            m[1].1 = ValueRef::Array(vec![1u8.into(), 2u8.into()]);
            m.push(("is_rx".into(), ValueRef::Boolean(true)));
        }
        let mut b = Vec::new();
        rmpv::encode::write_value_ref(&mut b, &map).unwrap();
        assert_eq!(decode_datagram(&b).unwrap().frame.data(), &[1, 2]);
    }

    #[test]
    fn remote_and_error_frames_round_trip() {
        let r: CanAnyFrame = CanRemoteFrame::new_remote(StandardId::new(0x701).unwrap(), 1)
            .unwrap()
            .into();
        let b = encode_datagram(&r, 12.5);
        let d = decode_datagram(&b).unwrap();
        assert_eq!(d.frame, r);
        assert_eq!(d.sender_timestamp_s, Some(12.5));
        let e: CanAnyFrame = CanErrorFrame::new_error(0x004, &[0, 0x10]).unwrap().into();
        assert_eq!(decode_datagram(&encode_datagram(&e, 0.0)).unwrap().frame, e);
    }

    /// A valid classic frame's map with `key` set to `v` (a repeated key: the last one wins).
    fn with(key: &'static str, v: ValueRef<'static>) -> Vec<u8> {
        let m = vec![
            (K_ID.into(), 0x181u32.into()),
            (K_EXTENDED.into(), ValueRef::Boolean(false)),
            (K_DLC.into(), 2u32.into()),
            (K_DATA.into(), ValueRef::Binary(&[1, 2])),
            (key.into(), v),
        ];
        let mut b = Vec::new();
        rmpv::encode::write_value_ref(&mut b, &ValueRef::Map(m)).unwrap();
        b
    }

    #[test]
    fn what_python_can_refuses_is_malformed() {
        assert!(decode_datagram(&with(K_DATA, ValueRef::Binary(&[1, 2]))).is_ok());
        let bad = |b: Vec<u8>| decode_datagram(&b).unwrap_err();
        assert!(matches!(
            bad(with(K_ID, 0x800u32.into())),
            Malformed::Invalid(_)
        ));
        assert!(matches!(
            bad(with(K_ID, (-1i32).into())),
            Malformed::Invalid(_)
        ));
        assert!(matches!(
            bad(with(K_DLC, 3u32.into())),
            Malformed::Invalid(_)
        ));
        assert!(matches!(
            bad(with(K_BRS, ValueRef::Boolean(true))),
            Malformed::Invalid(_)
        ));
        assert!(matches!(
            bad(with(K_DATA, ValueRef::from("ab"))),
            Malformed::WrongType(K_DATA)
        ));
        assert!(matches!(
            bad(with(K_EXTENDED, 1u32.into())),
            Malformed::WrongType(K_EXTENDED)
        ));
        let mut remote_with_data = with(K_REMOTE, ValueRef::Boolean(true));
        assert!(matches!(
            decode_datagram(&remote_with_data).unwrap_err(),
            Malformed::Invalid(_)
        ));
        remote_with_data.push(0xC0);
        assert_eq!(
            decode_datagram(&remote_with_data).unwrap_err(),
            Malformed::TrailingBytes(1)
        );
        assert_eq!(
            decode_datagram(&[0x93, 1, 2, 3]).unwrap_err(),
            Malformed::NotAMap
        );
        assert!(matches!(
            decode_datagram(&[0x81]).unwrap_err(),
            Malformed::NotMsgpack(_)
        ));
        assert!(matches!(
            decode_datagram(&[0x81, 0x01, 0x02]).unwrap_err(),
            Malformed::NonStringKey
        ));
        assert!(matches!(
            decode_datagram(&[]).unwrap_err(),
            Malformed::NotMsgpack(_)
        ));
        // Nested past the depth limit: refused before it is walked.
        let mut deep = vec![0x91u8; 64];
        deep.push(0xC0);
        assert!(matches!(
            decode_datagram(&deep).unwrap_err(),
            Malformed::NotMsgpack(_)
        ));
        // A declared length far beyond the datagram does not allocate it.
        assert!(matches!(
            decode_datagram(&[0xDD, 0xFF, 0xFF, 0xFF, 0xFF]).unwrap_err(),
            Malformed::NotMsgpack(_)
        ));
        assert_eq!(
            decode_datagram(&vec![0; MAX_DATAGRAM_BYTES + 1]).unwrap_err(),
            Malformed::Truncated
        );
    }

    const FD_LENGTHS: [usize; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];

    fn any_id() -> impl Strategy<Value = Id> {
        prop_oneof![
            (0u16..0x800).prop_map(|i| Id::Standard(StandardId::new(i).unwrap())),
            (0u32..0x2000_0000).prop_map(|i| Id::Extended(ExtendedId::new(i).unwrap())),
        ]
    }

    fn any_frame() -> impl Strategy<Value = CanAnyFrame> {
        prop_oneof![
            (any_id(), prop::collection::vec(any::<u8>(), 0..=8))
                .prop_map(|(id, d)| CanDataFrame::new(id, &d).unwrap().into()),
            (any_id(), 0usize..=8)
                .prop_map(|(id, n)| CanRemoteFrame::new_remote(id, n).unwrap().into()),
            (
                any_id(),
                prop::sample::select(FD_LENGTHS.to_vec()),
                prop::collection::vec(any::<u8>(), 64),
                any::<bool>(),
                any::<bool>()
            )
                .prop_map(|(id, n, d, brs, esi)| {
                    let mut flags = FdFlags::empty();
                    flags.set(FdFlags::BRS, brs);
                    flags.set(FdFlags::ESI, esi);
                    CanFdFrame::with_flags(id, &d[..n], flags).unwrap().into()
                }),
        ]
    }

    proptest! {
        #[test]
        fn every_frame_round_trips(frame in any_frame(), t in 0.0f64..4e9) {
            let d = decode_datagram(&encode_datagram(&frame, t)).unwrap();
            prop_assert_eq!(d.frame, frame);
            prop_assert_eq!(d.sender_timestamp_s, Some(t));
        }

        #[test]
        fn any_bytes_decode_or_are_refused_without_a_panic(
            b in prop::collection::vec(any::<u8>(), 0..300)
        ) {
            let _ = decode_datagram(&b);
        }

        #[test]
        fn a_cut_datagram_is_refused(frame in any_frame(), cut in 1usize..40) {
            let b = encode_datagram(&frame, 1.0);
            let keep = b.len().saturating_sub(cut);
            prop_assert!(decode_datagram(&b[..keep]).is_err());
        }
    }
}
