//! Bus statistics: frames and worst-case bits on the wire, errors and drops, and the bus load
//! they add up to. Every transport keeps a [`StatsRecorder`] and hands out [`BusStats`]
//! snapshots; the load over a window is the difference of two snapshots.

use std::ops::{Add, Sub};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use socketcan::{CanAnyFrame, EmbeddedFrame};
use tether_hal::can::{classic_frame_bits_worst_case, fd_frame_bits_worst_case};

/// Bits on the wire, split by the bitrate they are sent at.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct BitCount {
    /// Bits at the nominal (arbitration) bitrate: all of a classic frame, and the
    /// arbitration and end of an FD frame (all of it without bit-rate switch).
    pub nominal: u64,
    /// Bits at the FD data bitrate (the data phase of FD frames with BRS set).
    pub data: u64,
}

impl BitCount {
    /// Both phases added, for when the two bitrates are equal.
    pub fn total(self) -> u64 {
        self.nominal + self.data
    }

    /// Saturating difference, phase by phase.
    pub fn saturating_sub(self, other: BitCount) -> BitCount {
        BitCount {
            nominal: self.nominal.saturating_sub(other.nominal),
            data: self.data.saturating_sub(other.data),
        }
    }
}

impl Add for BitCount {
    type Output = BitCount;
    fn add(self, o: BitCount) -> BitCount {
        BitCount {
            nominal: self.nominal + o.nominal,
            data: self.data + o.data,
        }
    }
}

impl Sub for BitCount {
    type Output = BitCount;
    /// Saturating, like [`BitCount::saturating_sub`].
    fn sub(self, o: BitCount) -> BitCount {
        self.saturating_sub(o)
    }
}

/// Worst-case (maximally stuffed) bits `frame` occupies on the wire.
///
/// Classic data frames: `tether_hal::can::classic_frame_bits_worst_case` (SYNC = 55 bits,
/// an 8-byte PDO = 135). Remote frames carry no data field. FD frames:
/// `fd_frame_bits_worst_case`, with the data phase at the data bitrate only when BRS is set.
/// Error frames are reports from the controller, not traffic: zero.
pub fn frame_bits(frame: &CanAnyFrame) -> BitCount {
    match frame {
        CanAnyFrame::Normal(f) => BitCount {
            nominal: classic_frame_bits_worst_case(f.is_extended(), f.data().len()).into(),
            data: 0,
        },
        CanAnyFrame::Remote(f) => BitCount {
            nominal: classic_frame_bits_worst_case(f.is_extended(), 0).into(),
            data: 0,
        },
        CanAnyFrame::Fd(f) => {
            let (nominal, data) = fd_frame_bits_worst_case(f.is_extended(), f.data().len());
            if f.is_brs() {
                BitCount {
                    nominal: nominal.into(),
                    data: data.into(),
                }
            } else {
                BitCount {
                    nominal: u64::from(nominal) + u64::from(data),
                    data: 0,
                }
            }
        }
        CanAnyFrame::Error(_) => BitCount::default(),
    }
}

/// Nominal and FD data bitrates of a bus, in bit/s.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Bitrate {
    /// Arbitration (nominal) bitrate, bit/s.
    pub nominal_bit_s: u32,
    /// FD data-phase bitrate, bit/s (equal to the nominal one on a classic bus).
    pub data_bit_s: u32,
}

impl Bitrate {
    /// Classic CAN at 1 Mbit/s, Tether's default (docs/design.md §4).
    pub const CLASSIC_1M: Bitrate = Bitrate::classic(1_000_000);

    /// A classic bus: one bitrate.
    pub const fn classic(bit_s: u32) -> Bitrate {
        Bitrate {
            nominal_bit_s: bit_s,
            data_bit_s: bit_s,
        }
    }

    /// A CAN FD bus with bit-rate switching.
    pub const fn fd(nominal_bit_s: u32, data_bit_s: u32) -> Bitrate {
        Bitrate {
            nominal_bit_s,
            data_bit_s,
        }
    }

    /// How long `bits` keep the bus busy. A zero bitrate counts as "never done":
    /// `Duration::MAX` when there are bits for it.
    pub fn busy_time(self, bits: BitCount) -> Duration {
        fn phase(bits: u64, rate: u32) -> Option<f64> {
            match (bits, rate) {
                (0, _) => Some(0.0),
                (_, 0) => None,
                (b, r) => Some(b as f64 / f64::from(r)),
            }
        }
        match (
            phase(bits.nominal, self.nominal_bit_s),
            phase(bits.data, self.data_bit_s),
        ) {
            (Some(a), Some(b)) => Duration::try_from_secs_f64(a + b).unwrap_or(Duration::MAX),
            _ => Duration::MAX,
        }
    }
}

/// Fraction of `window` that `bits` keep a bus at `bitrate` busy (1.0 = 100 %; above 1.0
/// the traffic does not fit). An empty window gives 0.0 without traffic, infinity with it.
pub fn bus_load(bits: BitCount, window: Duration, bitrate: Bitrate) -> f64 {
    let busy = bitrate.busy_time(bits);
    if busy == Duration::MAX {
        return f64::INFINITY;
    }
    if window.is_zero() {
        return if busy.is_zero() { 0.0 } else { f64::INFINITY };
    }
    busy.as_secs_f64() / window.as_secs_f64()
}

/// A snapshot of one transport's counters since it was opened.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BusStats {
    /// Frames this transport put on the bus.
    pub tx_frames: u64,
    /// Their worst-case bits.
    pub tx_bits: BitCount,
    /// Frames handed to the application (own echoes included).
    pub rx_frames: u64,
    /// Their worst-case bits.
    pub rx_bits: BitCount,
    /// Of `rx_frames`, how many were this transport's own frames echoed back (known on the
    /// in-process bus; SocketCAN cannot tell them apart and counts 0).
    pub echo_frames: u64,
    /// Bits of the echoed frames.
    pub echo_bits: BitCount,
    /// Error frames received (bus errors reported by a controller or injected).
    pub error_frames: u64,
    /// Sends that failed (queue full, interface down, …).
    pub tx_failures: u64,
    /// Frames lost because this receiver's queue was full.
    pub rx_overflows: u64,
    /// Frames dropped on purpose by fault injection (the in-process bus's loss setting).
    pub injected_drops: u64,
    /// Received datagrams that were no frame and were skipped (UDP multicast: not
    /// python-can's msgpack map, or a message it would refuse).
    pub rx_malformed: u64,
}

impl BusStats {
    /// Counter by counter, `self − earlier` (saturating): the traffic of a window.
    pub fn since(&self, earlier: &BusStats) -> BusStats {
        BusStats {
            tx_frames: self.tx_frames.saturating_sub(earlier.tx_frames),
            tx_bits: self.tx_bits - earlier.tx_bits,
            rx_frames: self.rx_frames.saturating_sub(earlier.rx_frames),
            rx_bits: self.rx_bits - earlier.rx_bits,
            echo_frames: self.echo_frames.saturating_sub(earlier.echo_frames),
            echo_bits: self.echo_bits - earlier.echo_bits,
            error_frames: self.error_frames.saturating_sub(earlier.error_frames),
            tx_failures: self.tx_failures.saturating_sub(earlier.tx_failures),
            rx_overflows: self.rx_overflows.saturating_sub(earlier.rx_overflows),
            injected_drops: self.injected_drops.saturating_sub(earlier.injected_drops),
            rx_malformed: self.rx_malformed.saturating_sub(earlier.rx_malformed),
        }
    }

    /// Bits this transport saw on the wire: what it sent plus what others sent and it
    /// received (echoes not counted twice). With no filters and no losses that is the
    /// whole bus's traffic.
    pub fn wire_bits(&self) -> BitCount {
        (self.tx_bits + self.rx_bits) - self.echo_bits
    }

    /// Bus load over `window` as seen by this transport (see [`BusStats::wire_bits`]).
    pub fn load(&self, window: Duration, bitrate: Bitrate) -> f64 {
        bus_load(self.wire_bits(), window, bitrate)
    }
}

/// Lock-free counters a transport updates as frames pass; [`StatsRecorder::snapshot`]
/// reads them. Public so that further transports keep the same statistics.
#[derive(Debug, Default)]
pub struct StatsRecorder {
    tx_frames: AtomicU64,
    tx_nominal: AtomicU64,
    tx_data: AtomicU64,
    rx_frames: AtomicU64,
    rx_nominal: AtomicU64,
    rx_data: AtomicU64,
    echo_frames: AtomicU64,
    echo_nominal: AtomicU64,
    echo_data: AtomicU64,
    error_frames: AtomicU64,
    tx_failures: AtomicU64,
    rx_overflows: AtomicU64,
    injected_drops: AtomicU64,
    rx_malformed: AtomicU64,
}

fn bump(c: &AtomicU64, n: u64) {
    c.fetch_add(n, Ordering::Relaxed);
}

fn read(c: &AtomicU64) -> u64 {
    c.load(Ordering::Relaxed)
}

impl StatsRecorder {
    /// Counters at zero.
    pub fn new() -> Self {
        Self::default()
    }

    /// `frame` was sent.
    pub fn record_tx(&self, frame: &CanAnyFrame) {
        let b = frame_bits(frame);
        bump(&self.tx_frames, 1);
        bump(&self.tx_nominal, b.nominal);
        bump(&self.tx_data, b.data);
    }

    /// `frame` was received; `own` when it is this transport's own frame echoed back.
    pub fn record_rx(&self, frame: &CanAnyFrame, own: bool) {
        let b = frame_bits(frame);
        bump(&self.rx_frames, 1);
        bump(&self.rx_nominal, b.nominal);
        bump(&self.rx_data, b.data);
        if own {
            bump(&self.echo_frames, 1);
            bump(&self.echo_nominal, b.nominal);
            bump(&self.echo_data, b.data);
        }
    }

    /// An error frame was received.
    pub fn record_error_frame(&self) {
        bump(&self.error_frames, 1);
    }

    /// A send failed.
    pub fn record_tx_failure(&self) {
        bump(&self.tx_failures, 1);
    }

    /// A frame was lost to a full receive queue.
    pub fn record_rx_overflow(&self) {
        bump(&self.rx_overflows, 1);
    }

    /// `n` frames were lost to a full receive queue (a kernel counter's increase).
    pub fn record_rx_overflows(&self, n: u64) {
        bump(&self.rx_overflows, n);
    }

    /// A received datagram or frame could not be decoded and was skipped.
    pub fn record_rx_malformed(&self) {
        bump(&self.rx_malformed, 1);
    }

    /// A frame was dropped by fault injection.
    pub fn record_injected_drop(&self) {
        bump(&self.injected_drops, 1);
    }

    /// The counters now. Each counter is exact; counters updated concurrently with the
    /// snapshot may be from slightly different moments.
    pub fn snapshot(&self) -> BusStats {
        BusStats {
            tx_frames: read(&self.tx_frames),
            tx_bits: BitCount {
                nominal: read(&self.tx_nominal),
                data: read(&self.tx_data),
            },
            rx_frames: read(&self.rx_frames),
            rx_bits: BitCount {
                nominal: read(&self.rx_nominal),
                data: read(&self.rx_data),
            },
            echo_frames: read(&self.echo_frames),
            echo_bits: BitCount {
                nominal: read(&self.echo_nominal),
                data: read(&self.echo_data),
            },
            error_frames: read(&self.error_frames),
            tx_failures: read(&self.tx_failures),
            rx_overflows: read(&self.rx_overflows),
            injected_drops: read(&self.injected_drops),
            rx_malformed: read(&self.rx_malformed),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use socketcan::{CanFdFrame, CanFrame, CanRemoteFrame, ExtendedId, StandardId};

    fn std_id(raw: u16) -> StandardId {
        StandardId::new(raw).unwrap()
    }

    fn classic(raw: u16, data: &[u8]) -> CanAnyFrame {
        CanFrame::new(std_id(raw), data).unwrap().into()
    }

    #[test]
    fn classic_bits_follow_the_design_budget() {
        assert_eq!(frame_bits(&classic(0x080, &[])).nominal, 55);
        assert_eq!(frame_bits(&classic(0x201, &[0; 4])).nominal, 95);
        assert_eq!(
            frame_bits(&classic(0x181, &[0; 8])),
            BitCount {
                nominal: 135,
                data: 0
            }
        );
        let rtr: CanAnyFrame = CanRemoteFrame::new_remote(std_id(0x701), 8).unwrap().into();
        assert_eq!(
            frame_bits(&rtr).nominal,
            55,
            "a remote frame has no data field"
        );
        let ext: CanAnyFrame = CanFrame::new(ExtendedId::new(0x1234).unwrap(), &[0; 8])
            .unwrap()
            .into();
        assert!(frame_bits(&ext).nominal > 135);
    }

    #[test]
    fn fd_data_phase_counts_at_data_rate_only_with_brs() {
        let id = std_id(0x181);
        let brs: CanAnyFrame = CanFdFrame::with_flags(id, &[0; 64], socketcan::id::FdFlags::BRS)
            .unwrap()
            .into();
        let slow: CanAnyFrame = CanFdFrame::new(id, &[0; 64]).unwrap().into();
        let (n, d) = fd_frame_bits_worst_case(false, 64);
        assert_eq!(
            frame_bits(&brs),
            BitCount {
                nominal: n.into(),
                data: d.into()
            }
        );
        assert_eq!(
            frame_bits(&slow),
            BitCount {
                nominal: u64::from(n + d),
                data: 0
            }
        );
    }

    #[test]
    fn load_of_one_cycle_matches_the_design_budget() {
        // docs/design.md §4: SYNC + 6 eight-byte TPDOs + 6 four-byte RPDOs = 1435 bits =
        // 1.435 ms at 1 Mbit/s; over a 1 ms cycle that is 143.5 % (does not fit), over 2 ms
        // 71.75 %.
        let r = StatsRecorder::new();
        r.record_tx(&classic(0x080, &[]));
        for n in 1..=6 {
            r.record_rx(&classic(0x180 + n, &[0; 8]), false);
            r.record_tx(&classic(0x200 + n, &[0; 4]));
        }
        let s = r.snapshot();
        assert_eq!(s.wire_bits().total(), 1435);
        let load = s.load(Duration::from_millis(2), Bitrate::CLASSIC_1M);
        assert!((load - 0.7175).abs() < 1e-9, "{load}");
        assert!(s.load(Duration::from_millis(1), Bitrate::CLASSIC_1M) > 1.0);
    }

    #[test]
    fn fd_load_uses_both_bitrates() {
        let bits = BitCount {
            nominal: 1_000,
            data: 5_000,
        };
        // 1 ms at 1 Mbit/s + 1 ms at 5 Mbit/s = 2 ms busy in a 4 ms window.
        let load = bus_load(
            bits,
            Duration::from_millis(4),
            Bitrate::fd(1_000_000, 5_000_000),
        );
        assert!((load - 0.5).abs() < 1e-12, "{load}");
        assert_eq!(
            bus_load(BitCount::default(), Duration::ZERO, Bitrate::CLASSIC_1M),
            0.0
        );
        assert!(bus_load(bits, Duration::ZERO, Bitrate::CLASSIC_1M).is_infinite());
        assert!(bus_load(bits, Duration::from_secs(1), Bitrate::classic(0)).is_infinite());
    }

    #[test]
    fn echoes_are_not_counted_twice_and_windows_subtract() {
        let r = StatsRecorder::new();
        let f = classic(0x181, &[0; 8]);
        r.record_tx(&f);
        let before = r.snapshot();
        r.record_rx(&f, true);
        r.record_rx(&f, false);
        r.record_rx_overflow();
        let s = r.snapshot();
        assert_eq!(s.wire_bits().total(), 2 * 135);
        let w = s.since(&before);
        assert_eq!(
            (w.tx_frames, w.rx_frames, w.echo_frames, w.rx_overflows),
            (0, 2, 1, 1)
        );
        assert_eq!(w.rx_bits.nominal, 270);
    }
}
