//! Bus budget: the bits one control cycle puts on a bus, with worst-case bit stuffing, and
//! the load that means at a bitrate and cycle period (docs/design.md §4: the budget is
//! physics). Beside the PDO layout ([`super::layout`]) whose frames it counts.

use serde::Serialize;
use tether_hal::can::{classic_frame_bits_worst_case, fd_frame_bits_worst_case};

/// One kind of frame in a cycle.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrameSpec {
    /// What it is, e.g. `SYNC`, `TPDO1 node 3`.
    pub name: String,
    /// Payload bytes.
    pub data_len: usize,
    /// Sent as CAN FD with bit-rate switch.
    pub fd: bool,
    /// How many of these per cycle (fractions for frames sent every n-th cycle).
    pub per_cycle: f64,
}

/// The frames of one cycle on one bus.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct CycleLayout {
    /// Every frame kind sent in a cycle.
    pub frames: Vec<FrameSpec>,
}

/// The budget of one bus at one configuration.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct BusLoad {
    /// Bits per cycle at the nominal bitrate (arbitration phase and classic frames).
    pub nominal_bits: f64,
    /// Bits per cycle at the data bitrate (CAN FD data phases).
    pub data_bits: f64,
    /// Wire time of one cycle, s.
    pub wire_time_s: f64,
    /// Wire time over the cycle period, 0..(more than 1 when it cannot fit).
    pub load: f64,
    /// Highest cycle rate at 100 % load, Hz.
    pub max_rate_hz: f64,
}

impl CycleLayout {
    /// Add `count` frames of one kind.
    pub fn push(&mut self, name: impl Into<String>, data_len: usize, fd: bool, per_cycle: f64) {
        self.frames.push(FrameSpec {
            name: name.into(),
            data_len,
            fd,
            per_cycle,
        });
    }

    /// The load at `bitrate_bit_s` (nominal) and `data_bitrate_bit_s` (FD data phase) for a
    /// cycle of `period_s`.
    pub fn load(&self, bitrate_bit_s: f64, data_bitrate_bit_s: f64, period_s: f64) -> BusLoad {
        let (mut nominal, mut data) = (0.0, 0.0);
        for f in &self.frames {
            if f.fd {
                let (n, d) = fd_frame_bits_worst_case(false, f.data_len);
                nominal += n as f64 * f.per_cycle;
                data += d as f64 * f.per_cycle;
            } else {
                nominal += classic_frame_bits_worst_case(false, f.data_len) as f64 * f.per_cycle;
            }
        }
        let wire = nominal / bitrate_bit_s + data / data_bitrate_bit_s;
        BusLoad {
            nominal_bits: nominal,
            data_bits: data,
            wire_time_s: wire,
            load: wire / period_s,
            max_rate_hz: if wire > 0.0 {
                1.0 / wire
            } else {
                f64::INFINITY
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_design_example_needs_1435_bits_and_fits_700_hz() {
        // docs/design.md §4: SYNC + 6 eight-byte TPDOs + 6 four-byte RPDOs at 1 Mbit/s.
        let mut l = CycleLayout::default();
        l.push("SYNC", 0, false, 1.0);
        l.push("TPDO", 8, false, 6.0);
        l.push("RPDO", 4, false, 6.0);
        let b = l.load(1e6, 1e6, 1e-3);
        assert_eq!(b.nominal_bits, 1435.0);
        assert!((b.wire_time_s - 1.435e-3).abs() < 1e-12);
        assert!(b.load > 1.0, "does not fit 1 kHz");
        assert!((b.max_rate_hz - 696.9).abs() < 0.1);
        let at_2ms = l.load(1e6, 1e6, 2e-3);
        assert!((at_2ms.load - 0.7175).abs() < 1e-9);
    }

    #[test]
    fn fd_moves_the_payload_to_the_fast_phase() {
        let mut classic = CycleLayout::default();
        classic.push("TPDO", 8, false, 6.0);
        let mut fd = CycleLayout::default();
        fd.push("TPDO", 8, true, 6.0);
        let c = classic.load(1e6, 5e6, 1e-3);
        let f = fd.load(1e6, 5e6, 1e-3);
        assert!(f.wire_time_s < c.wire_time_s * 0.6, "{f:?} vs {c:?}");
        assert!(f.data_bits > 0.0 && c.data_bits == 0.0);
    }
}
