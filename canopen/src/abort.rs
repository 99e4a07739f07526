//! SDO abort codes (CiA 301 §7.2.4.3.17). The object dictionary reports bad accesses
//! with these directly, so an SDO server forwards them unchanged.

use core::fmt;

macro_rules! abort_codes {
    ($( $(#[$doc:meta])* $name:ident = $value:literal, $text:literal; )*) => {
        /// An SDO abort code.
        #[derive(Clone, Copy, PartialEq, Eq, Debug, Hash)]
        #[repr(u32)]
        pub enum AbortCode {
            $( $(#[$doc])* $name = $value, )*
        }

        impl AbortCode {
            /// Every code, in numeric order.
            pub const ALL: &'static [AbortCode] = &[$(AbortCode::$name,)*];

            /// CiA 301's description.
            pub const fn description(self) -> &'static str {
                match self {
                    $( AbortCode::$name => $text, )*
                }
            }
        }

        impl TryFrom<u32> for AbortCode {
            type Error = UnknownAbortCode;
            fn try_from(raw: u32) -> Result<Self, UnknownAbortCode> {
                match raw {
                    $( $value => Ok(AbortCode::$name), )*
                    other => Err(UnknownAbortCode(other)),
                }
            }
        }
    };
}

abort_codes! {
    /// Toggle bit not alternated.
    ToggleNotAlternated = 0x0503_0000, "toggle bit not alternated";
    /// SDO protocol timed out.
    Timeout = 0x0504_0000, "SDO protocol timed out";
    /// Client/server command specifier not valid or unknown.
    InvalidCommand = 0x0504_0001, "command specifier not valid or unknown";
    /// Invalid block size (block mode).
    InvalidBlockSize = 0x0504_0002, "invalid block size";
    /// Invalid sequence number (block mode).
    InvalidSequence = 0x0504_0003, "invalid sequence number";
    /// CRC error (block mode).
    CrcError = 0x0504_0004, "CRC error";
    /// Out of memory.
    OutOfMemory = 0x0504_0005, "out of memory";
    /// Unsupported access to an object.
    UnsupportedAccess = 0x0601_0000, "unsupported access to an object";
    /// Attempt to read a write-only object.
    WriteOnly = 0x0601_0001, "attempt to read a write only object";
    /// Attempt to write a read-only object.
    ReadOnly = 0x0601_0002, "attempt to write a read only object";
    /// Object does not exist in the object dictionary.
    NoSuchObject = 0x0602_0000, "object does not exist in the object dictionary";
    /// Object cannot be mapped to the PDO.
    NotMappable = 0x0604_0041, "object cannot be mapped to the PDO";
    /// The number and length of the mapped objects would exceed the PDO length.
    MappingTooLong = 0x0604_0042, "number and length of objects to be mapped would exceed PDO length";
    /// General parameter incompatibility.
    ParameterIncompatible = 0x0604_0043, "general parameter incompatibility reason";
    /// General internal incompatibility in the device.
    DeviceIncompatible = 0x0604_0047, "general internal incompatibility in the device";
    /// Access failed due to a hardware error.
    HardwareError = 0x0606_0000, "access failed due to a hardware error";
    /// Data type does not match, length of service parameter does not match.
    LengthMismatch = 0x0607_0010, "data type does not match, length of service parameter does not match";
    /// Data type does not match, length of service parameter too high.
    LengthTooHigh = 0x0607_0012, "data type does not match, length of service parameter too high";
    /// Data type does not match, length of service parameter too low.
    LengthTooLow = 0x0607_0013, "data type does not match, length of service parameter too low";
    /// Sub-index does not exist.
    NoSuchSubIndex = 0x0609_0011, "sub-index does not exist";
    /// Invalid value for parameter (download only).
    InvalidValue = 0x0609_0030, "invalid value for parameter";
    /// Value of parameter written too high.
    ValueTooHigh = 0x0609_0031, "value of parameter written too high";
    /// Value of parameter written too low.
    ValueTooLow = 0x0609_0032, "value of parameter written too low";
    /// Maximum value is less than minimum value.
    MaxBelowMin = 0x0609_0036, "maximum value is less than minimum value";
    /// Resource not available: SDO connection.
    ResourceUnavailable = 0x060A_0023, "resource not available: SDO connection";
    /// General error.
    General = 0x0800_0000, "general error";
    /// Data cannot be transferred or stored to the application.
    CannotStore = 0x0800_0020, "data cannot be transferred or stored to the application";
    /// ... because of local control.
    LocalControl = 0x0800_0021, "data cannot be transferred or stored to the application because of local control";
    /// ... because of the present device state.
    DeviceState = 0x0800_0022, "data cannot be transferred or stored to the application because of the present device state";
    /// Object dictionary dynamic generation fails or no object dictionary is present.
    NoObjectDictionary = 0x0800_0023, "object dictionary dynamic generation fails or no object dictionary is present";
    /// No data available.
    NoDataAvailable = 0x0800_0024, "no data available";
}

impl fmt::Display for AbortCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "SDO abort 0x{:08X}: {}",
            *self as u32,
            self.description()
        )
    }
}

impl core::error::Error for AbortCode {}

/// A 32-bit abort code CiA 301 does not define.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub struct UnknownAbortCode(pub u32);

impl fmt::Display for UnknownAbortCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "unknown SDO abort code 0x{:08X}", self.0)
    }
}

impl core::error::Error for UnknownAbortCode {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_round_trips_and_is_sorted_unique() {
        for w in AbortCode::ALL.windows(2) {
            assert!((w[0] as u32) < (w[1] as u32));
        }
        for &c in AbortCode::ALL {
            assert_eq!(AbortCode::try_from(c as u32), Ok(c));
            assert!(!c.description().is_empty());
        }
        assert_eq!(
            AbortCode::try_from(0x1234_5678),
            Err(UnknownAbortCode(0x1234_5678))
        );
    }

    #[test]
    fn design_codes_have_their_cia_values() {
        assert_eq!(AbortCode::NoSuchObject as u32, 0x0602_0000);
        assert_eq!(AbortCode::NoSuchSubIndex as u32, 0x0609_0011);
        assert_eq!(AbortCode::ReadOnly as u32, 0x0601_0002);
        assert_eq!(AbortCode::WriteOnly as u32, 0x0601_0001);
        assert_eq!(AbortCode::DeviceState as u32, 0x0800_0022);
        assert_eq!(AbortCode::ToggleNotAlternated as u32, 0x0503_0000);
    }
}
