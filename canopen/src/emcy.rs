//! Emergency (CiA 301 §7.2.7): 8 bytes on 0x080 + node — error code (u16 LE), the error
//! register 0x1001 (u8) and 5 manufacturer bytes. Code 0x0000 announces "error reset / no
//! error". The producer honours the inhibit time 0x1015 (multiples of 100 µs).

use core::fmt;

use tether_hal::time::Duration;
use tether_hal::Instant;

use crate::cob::{self, NodeId};
use crate::frame::CanMsg;
use crate::queue::Queue;

/// The CiA 301 / CiA 402 emergency codes Tether uses.
#[derive(Clone, Copy, PartialEq, Eq, Debug, Hash)]
#[repr(u16)]
pub enum EmcyCode {
    /// Error reset or no error.
    NoError = 0x0000,
    /// Generic error.
    Generic = 0x1000,
    /// Continuous over-current (CiA 402).
    OverCurrentContinuous = 0x2310,
    /// DC-link over-voltage.
    DcLinkOverVoltage = 0x3210,
    /// DC-link under-voltage.
    DcLinkUnderVoltage = 0x3220,
    /// Excess temperature of the device.
    DeviceOverTemperature = 0x4210,
    /// Incremental encoder (sensor 1) fault.
    IncrementalEncoder = 0x7305,
    /// CAN overrun (frames lost).
    CanOverrun = 0x8110,
    /// CAN in error passive mode.
    CanErrorPassive = 0x8120,
    /// Life guard or heartbeat consumer error.
    HeartbeatError = 0x8130,
    /// Recovered from bus off.
    BusOffRecovered = 0x8140,
    /// PDO not processed: shorter than its mapping.
    PdoLengthError = 0x8210,
    /// PDO longer than its mapping.
    PdoLengthExceeded = 0x8220,
    /// Following error (CiA 402).
    FollowingError = 0x8611,
    /// Reference limit: a target outside the position limits (CiA 402).
    ReferenceLimit = 0x8612,
    /// Manufacturer-specific (0xFF00; Tether: software position limit reached).
    Manufacturer = 0xFF00,
}

impl TryFrom<u16> for EmcyCode {
    type Error = EmcyError;
    fn try_from(raw: u16) -> Result<Self, EmcyError> {
        use EmcyCode::*;
        const ALL: [EmcyCode; 16] = [
            NoError,
            Generic,
            OverCurrentContinuous,
            DcLinkOverVoltage,
            DcLinkUnderVoltage,
            DeviceOverTemperature,
            IncrementalEncoder,
            CanOverrun,
            CanErrorPassive,
            HeartbeatError,
            BusOffRecovered,
            PdoLengthError,
            PdoLengthExceeded,
            FollowingError,
            ReferenceLimit,
            Manufacturer,
        ];
        ALL.into_iter()
            .find(|c| *c as u16 == raw)
            .ok_or(EmcyError::UnknownCode(raw))
    }
}

impl EmcyCode {
    /// The error register bits an error of this code sets (always with the generic bit).
    pub const fn register_bits(self) -> ErrorRegister {
        class_bits(self as u16)
    }
}

/// Error-register bits (0x1001) for a raw error code, by its CiA 301 class.
pub const fn class_bits(code: u16) -> ErrorRegister {
    let class = match code >> 12 {
        0x0 => return ErrorRegister(0),
        0x2 => ErrorRegister::CURRENT.0,
        0x3 => ErrorRegister::VOLTAGE.0,
        0x4 => ErrorRegister::TEMPERATURE.0,
        0x8 if (code >> 8) == 0x81 || (code >> 8) == 0x82 => ErrorRegister::COMMUNICATION.0,
        0x8 => ErrorRegister::DEVICE_PROFILE.0,
        0xF => ErrorRegister::MANUFACTURER.0,
        _ => 0,
    };
    ErrorRegister(class | ErrorRegister::GENERIC.0)
}

/// The error register (0x1001): a bit set per class of active error.
#[derive(Clone, Copy, PartialEq, Eq, Debug, Default, Hash)]
pub struct ErrorRegister(pub u8);

impl ErrorRegister {
    /// Bit 0: generic error (set whenever any error is active).
    pub const GENERIC: ErrorRegister = ErrorRegister(1 << 0);
    /// Bit 1: current.
    pub const CURRENT: ErrorRegister = ErrorRegister(1 << 1);
    /// Bit 2: voltage.
    pub const VOLTAGE: ErrorRegister = ErrorRegister(1 << 2);
    /// Bit 3: temperature.
    pub const TEMPERATURE: ErrorRegister = ErrorRegister(1 << 3);
    /// Bit 4: communication error (overrun, error state, heartbeat).
    pub const COMMUNICATION: ErrorRegister = ErrorRegister(1 << 4);
    /// Bit 5: device-profile specific.
    pub const DEVICE_PROFILE: ErrorRegister = ErrorRegister(1 << 5);
    /// Bit 7: manufacturer-specific.
    pub const MANUFACTURER: ErrorRegister = ErrorRegister(1 << 7);

    /// True if every bit of `other` is set.
    pub const fn contains(self, other: ErrorRegister) -> bool {
        self.0 & other.0 == other.0
    }

    /// The union.
    pub const fn union(self, other: ErrorRegister) -> ErrorRegister {
        ErrorRegister(self.0 | other.0)
    }
}

/// Why an EMCY frame could not be decoded.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum EmcyError {
    /// EMCY frames carry exactly 8 bytes.
    BadLength(usize),
    /// The error code is not one [`EmcyCode`] names (the raw message still decodes).
    UnknownCode(u16),
}

impl fmt::Display for EmcyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EmcyError::BadLength(n) => write!(f, "EMCY frame has {n} data bytes, not 8"),
            EmcyError::UnknownCode(c) => write!(f, "EMCY code 0x{c:04X} is not known"),
        }
    }
}

impl core::error::Error for EmcyError {}

/// One emergency message.
#[derive(Clone, Copy, PartialEq, Eq, Debug, Hash)]
pub struct EmcyMessage {
    /// Error code, raw so that codes this crate does not name still travel.
    pub code: u16,
    /// The error register at the time of the error.
    pub register: ErrorRegister,
    /// Manufacturer-specific bytes.
    pub manufacturer: [u8; 5],
}

impl EmcyMessage {
    /// A message for a known code.
    pub const fn new(code: EmcyCode, register: ErrorRegister, manufacturer: [u8; 5]) -> Self {
        EmcyMessage {
            code: code as u16,
            register,
            manufacturer,
        }
    }

    /// The code, if this crate names it.
    pub fn known_code(&self) -> Option<EmcyCode> {
        EmcyCode::try_from(self.code).ok()
    }

    /// The EMCY frame from `node`.
    pub fn encode(&self, node: NodeId) -> CanMsg {
        let mut d = [0u8; 8];
        d[..2].copy_from_slice(&self.code.to_le_bytes());
        d[2] = self.register.0;
        d[3..].copy_from_slice(&self.manufacturer);
        CanMsg::from_parts(cob::emcy(node), d, 8)
    }

    /// Decode the data of an EMCY frame (the caller classified the id).
    pub fn decode(msg: &CanMsg) -> Result<Self, EmcyError> {
        let d = msg.data();
        if d.len() != 8 {
            return Err(EmcyError::BadLength(d.len()));
        }
        let mut manufacturer = [0u8; 5];
        manufacturer.copy_from_slice(&d[3..8]);
        Ok(EmcyMessage {
            code: u16::from_le_bytes([d[0], d[1]]),
            register: ErrorRegister(d[2]),
            manufacturer,
        })
    }
}

/// Queues emergencies and releases them no closer than the inhibit time.
#[derive(Clone, Debug, Default)]
pub struct EmcyProducer {
    inhibit: Duration,
    next_allowed: Instant,
    pending: Queue<EmcyMessage, 8>,
}

impl EmcyProducer {
    /// No inhibit time.
    pub const fn new() -> Self {
        EmcyProducer {
            inhibit: Duration::ZERO,
            next_allowed: Instant::ZERO,
            pending: Queue::new(),
        }
    }

    /// Set the inhibit time from 0x1015 (units of 100 µs).
    pub fn set_inhibit_100us(&mut self, units: u16) {
        self.inhibit = Duration::from_micros(100 * u64::from(units));
    }

    /// Queue a message (dropped, and counted, if 8 are already waiting).
    pub fn push(&mut self, msg: EmcyMessage) {
        self.pending.push(msg);
    }

    /// Messages dropped because the queue was full.
    pub const fn dropped(&self) -> u32 {
        self.pending.dropped()
    }

    /// The next frame allowed at `now`.
    pub fn poll_transmit(&mut self, now: Instant, node: NodeId) -> Option<CanMsg> {
        if now < self.next_allowed {
            return None;
        }
        let msg = self.pending.pop()?;
        self.next_allowed = now + self.inhibit;
        Some(msg.encode(node))
    }

    /// When a waiting message may go, if one waits.
    pub fn poll_timeout(&self) -> Option<Instant> {
        (!self.pending.is_empty()).then_some(self.next_allowed)
    }

    /// Forget waiting messages (NMT reset).
    pub fn clear(&mut self) {
        self.pending.clear();
        self.next_allowed = Instant::ZERO;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip_and_classify() {
        for raw in [
            0x0000, 0x2310, 0x3210, 0x3220, 0x7305, 0x8130, 0x8611, 0x8612, 0xFF00,
        ] {
            let c = EmcyCode::try_from(raw).unwrap();
            assert_eq!(c as u16, raw);
        }
        assert_eq!(
            EmcyCode::try_from(0x1234),
            Err(EmcyError::UnknownCode(0x1234))
        );
        assert_eq!(EmcyCode::NoError.register_bits(), ErrorRegister(0));
        assert_eq!(
            EmcyCode::OverCurrentContinuous.register_bits(),
            ErrorRegister(0b11)
        );
        assert_eq!(
            EmcyCode::DcLinkUnderVoltage.register_bits(),
            ErrorRegister(0b101)
        );
        assert!(EmcyCode::HeartbeatError
            .register_bits()
            .contains(ErrorRegister::COMMUNICATION));
        assert!(EmcyCode::FollowingError
            .register_bits()
            .contains(ErrorRegister::DEVICE_PROFILE));
        assert!(EmcyCode::Manufacturer
            .register_bits()
            .contains(ErrorRegister::MANUFACTURER));
    }

    #[test]
    fn wire_format_is_code_le_register_then_five_bytes() {
        let node = NodeId::new(4).unwrap();
        let m = EmcyMessage::new(
            EmcyCode::FollowingError,
            EmcyCode::FollowingError.register_bits(),
            [1, 2, 3, 4, 5],
        );
        let f = m.encode(node);
        assert_eq!(f.id(), 0x084);
        assert_eq!(f.data(), &[0x11, 0x86, 0x21, 1, 2, 3, 4, 5]);
        assert_eq!(EmcyMessage::decode(&f), Ok(m));
        assert_eq!(m.known_code(), Some(EmcyCode::FollowingError));
        let short = CanMsg::new(0x084, &[0, 0]).unwrap();
        assert_eq!(EmcyMessage::decode(&short), Err(EmcyError::BadLength(2)));
    }

    #[test]
    fn producer_spaces_messages_by_inhibit_time() {
        let node = NodeId::new(1).unwrap();
        let mut p = EmcyProducer::new();
        p.set_inhibit_100us(10); // 1 ms
        let m = EmcyMessage::new(EmcyCode::Generic, ErrorRegister::GENERIC, [0; 5]);
        p.push(m);
        p.push(m);
        let t0 = Instant::from_micros(10);
        assert!(p.poll_transmit(t0, node).is_some());
        assert!(p.poll_transmit(t0, node).is_none());
        assert_eq!(p.poll_timeout(), Some(Instant::from_micros(1010)));
        assert!(p.poll_transmit(Instant::from_micros(1010), node).is_some());
        assert_eq!(p.poll_timeout(), None);
    }
}
