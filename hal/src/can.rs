//! CAN frames: the `embedded-can` 0.4 frame trait and id types, re-exported so that every
//! Tether crate names them from one place. Protocol cores are generic over [`Frame`];
//! transports pick the concrete type (SocketCAN's `CanAnyFrame` on Linux).

pub use embedded_can::{ExtendedId, Frame, Id, StandardId};

/// The 11-bit value of a standard id, or `None` for an extended id.
///
/// CANopen (CiA 301) uses standard ids only; an extended id on a CANopen bus belongs to
/// some other protocol and is ignored by the cores.
pub fn standard_raw(id: Id) -> Option<u16> {
    match id {
        Id::Standard(s) => Some(s.as_raw()),
        Id::Extended(_) => None,
    }
}

/// Bits one classic data frame occupies on the wire, with worst-case bit stuffing.
///
/// A standard-id data frame with `n` data bytes has 47 + 8n bits (SOF, id, control, data,
/// CRC, delimiters, ACK, EOF and the 3-bit intermission), of which 34 + 8n are exposed to
/// stuffing; the worst case inserts one stuff bit per 4 of those after the first:
/// ⌊(34 + 8n − 1)/4⌋. SYNC (n = 0) is 55 bits, a 4-byte PDO 95, an 8-byte PDO 135.
/// An extended id adds 20 bits of frame (18 stuffable): 67 + 8n + ⌊(54 + 8n − 1)/4⌋.
pub const fn classic_frame_bits_worst_case(extended: bool, data_len: usize) -> u32 {
    let n = if data_len > 8 { 8 } else { data_len } as u32;
    if extended {
        67 + 8 * n + (54 + 8 * n - 1) / 4
    } else {
        47 + 8 * n + (34 + 8 * n - 1) / 4
    }
}

/// Bits of a CAN FD frame with worst-case stuffing, split into the part sent at the nominal
/// (arbitration) bitrate and the part sent at the data bitrate.
///
/// Arbitration phase (standard id): SOF, 11-bit id, RRS, IDE, FDF, res, BRS = 17 bits plus
/// stuffing ⌊(17 − 1)/4⌋ = 4, and after the data phase the CRC delimiter, ACK slot, ACK
/// delimiter, EOF (7) and intermission (3) = 13 unstuffed bits. Data phase: ESI, DLC (4),
/// data, stuff count (4), CRC 17 (≤ 16 bytes) or 21 bits, with dynamic stuffing on ESI..data
/// and fixed stuff bits (one per 4) in the CRC field. Extended ids add 18 + 2 bits.
/// Returns `(nominal_bits, data_bits)`.
pub const fn fd_frame_bits_worst_case(extended: bool, data_len: usize) -> (u32, u32) {
    let n = fd_padded_len(data_len) as u32;
    let arb_stuffable = if extended { 37 } else { 17 };
    let nominal = arb_stuffable + (arb_stuffable - 1) / 4 + 13;
    let dynamic = 1 + 4 + 8 * n;
    let crc = if n <= 16 { 17 } else { 21 };
    let fixed_stuff = (4 + crc) / 4 + 1;
    let data = dynamic + (dynamic - 1) / 4 + 4 + crc + fixed_stuff;
    (nominal, data)
}

/// The payload length a CAN FD frame really carries for `len` bytes of data: FD lengths
/// above 8 come in steps (12, 16, 20, 24, 32, 48, 64) and are padded up.
pub const fn fd_padded_len(len: usize) -> usize {
    match len {
        0..=8 => len,
        9..=12 => 12,
        13..=16 => 16,
        17..=20 => 20,
        21..=24 => 24,
        25..=32 => 32,
        33..=48 => 48,
        _ => 64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classic_bits_match_the_design_budget() {
        // docs/design.md §4: SYNC 55 bits, 4-byte PDO 95, 8-byte PDO 135.
        assert_eq!(classic_frame_bits_worst_case(false, 0), 55);
        assert_eq!(classic_frame_bits_worst_case(false, 4), 95);
        assert_eq!(classic_frame_bits_worst_case(false, 8), 135);
        // One SYNC + 6 eight-byte TPDOs + 6 four-byte RPDOs = 1435 bits.
        let cycle = classic_frame_bits_worst_case(false, 0)
            + 6 * classic_frame_bits_worst_case(false, 8)
            + 6 * classic_frame_bits_worst_case(false, 4);
        assert_eq!(cycle, 1435);
        // Minimum-length (unstuffed) extended frame is 64 + 8n incl. intermission (67 with
        // IFS of 3 counted as in the standard-id formula); stuffing only adds.
        assert!(classic_frame_bits_worst_case(true, 8) > classic_frame_bits_worst_case(false, 8));
    }

    #[test]
    fn fd_lengths_pad_up_to_the_next_dlc_step() {
        assert_eq!(fd_padded_len(8), 8);
        assert_eq!(fd_padded_len(9), 12);
        assert_eq!(fd_padded_len(33), 48);
        assert_eq!(fd_padded_len(64), 64);
        let (nom, data) = fd_frame_bits_worst_case(false, 64);
        assert!(nom < 40, "arbitration phase is short: {nom}");
        assert!(
            data > 8 * 64,
            "the data phase carries at least the payload: {data}"
        );
    }

    #[test]
    fn standard_raw_rejects_extended_ids() {
        let s = Id::Standard(StandardId::new(0x181).unwrap());
        let e = Id::Extended(ExtendedId::new(0x181).unwrap());
        assert_eq!(standard_raw(s), Some(0x181));
        assert_eq!(standard_raw(e), None);
    }
}
