//! Frame decoding: raw id, flags, DLC and data → `CanMsg` → COB-ID classification.
//!
//! Input: `id: u32 LE`, `flags: u8` (bit 0 extended, bit 1 remote), `dlc: u8`, data.
//! Invariants: `CanMsg::from_frame` keeps exactly the standard-id data frames of at most
//! 8 bytes, unchanged; `to_frame` round-trips; `classify` inverts the predefined
//! connection set's constructors and names a node only for 1..=127; the HAL's bit-time
//! helpers are total and monotone in the data length.

use crate::{BusFrame, Bytes};
use tether_canopen::cob::{self, Function, NodeId, PdoNum};
use tether_canopen::CanMsg;
use tether_hal::can::{self, ExtendedId, Frame, Id, StandardId};

fn check_classify(id: u16) {
    let f = cob::classify(id);
    let node = |n: NodeId| u16::from(n.raw());
    let back = match f {
        Function::Nmt => Some(cob::NMT),
        Function::Sync => Some(cob::SYNC),
        Function::Time => Some(cob::TIME),
        Function::Emcy(n) => Some(cob::emcy(n)),
        Function::Tpdo(p, n) => Some(cob::tpdo(p, n)),
        Function::Rpdo(p, n) => Some(cob::rpdo(p, n)),
        Function::SdoTx(n) => Some(cob::sdo_tx(n)),
        Function::SdoRx(n) => Some(cob::sdo_rx(n)),
        Function::Heartbeat(n) => Some(cob::heartbeat(n)),
        Function::Other(raw) => {
            assert_eq!(raw, id);
            None
        }
    };
    if let Some(b) = back {
        assert_eq!(b, id, "classify(0x{id:03X}) = {f:?} does not map back");
    }
    if let Function::Emcy(n)
    | Function::Tpdo(_, n)
    | Function::Rpdo(_, n)
    | Function::SdoTx(n)
    | Function::SdoRx(n)
    | Function::Heartbeat(n) = f
    {
        assert_eq!(node(n), id & 0x7F);
    }
    // Every id a constructor can make is classified as that constructor.
    if let Some(n) = NodeId::new((id & 0x7F) as u8) {
        for p in PdoNum::ALL {
            assert_eq!(cob::classify(cob::tpdo(p, n)), Function::Tpdo(p, n));
            assert_eq!(cob::classify(cob::rpdo(p, n)), Function::Rpdo(p, n));
        }
        assert_eq!(cob::classify(cob::emcy(n)), Function::Emcy(n));
        assert_eq!(cob::classify(cob::heartbeat(n)), Function::Heartbeat(n));
    }
    let _ = cob::is_restricted(id);
}

/// One fuzz input through the target (panics on a broken invariant).
pub fn run(data: &[u8]) {
    let mut b = Bytes::new(data);
    let raw_id = b.u32();
    let flags = b.u8();
    let dlc = usize::from(b.u8());
    let payload = b.rest();
    let extended = flags & 1 != 0;
    let remote = flags & 2 != 0;
    let id = if extended {
        Id::Extended(ExtendedId::new(raw_id & 0x1FFF_FFFF).expect("29 bits"))
    } else {
        Id::Standard(StandardId::new((raw_id & 0x7FF) as u16).expect("11 bits"))
    };
    // Up to 64 data bytes: a CAN FD socket can deliver them.
    let len = dlc.min(payload.len()).min(64);
    let frame = BusFrame {
        id,
        data: payload[..len].to_vec(),
        remote,
        dlc,
    };
    let m = CanMsg::from_frame(&frame);
    let keep = !extended && !remote && len <= 8;
    assert_eq!(m.is_some(), keep, "{frame:?} → {m:?}");
    if let Some(m) = m {
        assert_eq!(u32::from(m.id()), raw_id & 0x7FF);
        assert_eq!(m.data(), &payload[..len]);
        assert_eq!(m.len(), len);
        assert_eq!(m.is_empty(), len == 0);
        let mut padded = [0u8; 8];
        padded[..len].copy_from_slice(&payload[..len]);
        assert_eq!(m.padded(), padded);
        let again: CanMsg = m.to_frame().expect("a classic frame");
        assert_eq!(again, m);
        let other: BusFrame = m.to_frame().expect("a classic frame");
        assert_eq!(CanMsg::from_frame(&other), Some(m));
        assert_eq!(Frame::dlc(&m), len);
        assert!(!m.is_extended() && !m.is_remote_frame());
        assert_eq!(m.id(), can::standard_raw(Frame::id(&m)).expect("standard"));
        let _ = format!("{m:?}");
        check_classify(m.id());
    }
    // The Frame constructors of CanMsg refuse what CanMsg cannot hold.
    assert_eq!(
        <CanMsg as Frame>::new(id, &payload[..len]).is_some(),
        !extended && len <= 8
    );
    assert!(<CanMsg as Frame>::new_remote(id, dlc).is_none());
    assert_eq!(
        CanMsg::new(raw_id as u16, &payload[..len]).is_some(),
        (raw_id as u16) <= 0x7FF && len <= 8
    );
    // HAL bit-time helpers: total, and longer data never takes fewer bits.
    let bits = can::classic_frame_bits_worst_case(extended, len);
    assert!(bits >= can::classic_frame_bits_worst_case(extended, len.saturating_sub(1)));
    let (nominal, data_bits) = can::fd_frame_bits_worst_case(extended, len);
    let (n0, d0) = can::fd_frame_bits_worst_case(extended, len.saturating_sub(1));
    assert!(nominal == n0 && data_bits >= d0);
    assert!(can::fd_padded_len(len) >= len.min(64));
    let _ = can::fd_padded_len(dlc);
    let _ = can::classic_frame_bits_worst_case(extended, dlc);
}
