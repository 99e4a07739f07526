//! CiA 402 drive state machine (controlword 0x6040 → statusword 0x6041) and modes of
//! operation (0x6060/0x6061, supported modes 0x6502). Pure state logic: what a state does
//! to the power bridge is the firmware's business.
//!
//! | state                   | statusword mask / value |
//! |-------------------------|-------------------------|
//! | Not ready to switch on  | 0x4F / 0x00 |
//! | Switch on disabled      | 0x4F / 0x40 |
//! | Ready to switch on      | 0x6F / 0x21 |
//! | Switched on             | 0x6F / 0x23 |
//! | Operation enabled       | 0x6F / 0x27 |
//! | Quick stop active       | 0x6F / 0x07 |
//! | Fault reaction active   | 0x4F / 0x0F |
//! | Fault                   | 0x4F / 0x08 |
//!
//! Commands (controlword bits 7, 3, 2, 1, 0): shutdown `0xxx x110`, switch on `0xxx 0111`,
//! enable operation `0xxx 1111`, disable voltage `0xxx xx0x`, quick stop `0xxx x01x`,
//! disable operation `0xxx 0111` (= switch on), fault reset = rising edge of bit 7. Bit 8 is
//! halt. While bit 7 is held at 1 no other command is decoded.

use core::fmt;

use crate::abort::AbortCode;
use crate::od::{ObjectDesc, ObjectDictionary, Value, WriteValue};

/// Controlword bit 7.
pub const CW_FAULT_RESET: u16 = 1 << 7;
/// Controlword bit 8.
pub const CW_HALT: u16 = 1 << 8;

/// Statusword bit 4: voltage enabled (DC link up).
pub const SW_VOLTAGE_ENABLED: u16 = 1 << 4;
/// Statusword bit 5: quick stop (0 = reacting to a quick stop).
pub const SW_QUICK_STOP: u16 = 1 << 5;
/// Statusword bit 7: warning.
pub const SW_WARNING: u16 = 1 << 7;
/// Statusword bit 9: remote (controlword is processed).
pub const SW_REMOTE: u16 = 1 << 9;
/// Statusword bit 10: target reached.
pub const SW_TARGET_REACHED: u16 = 1 << 10;
/// Statusword bit 11: internal limit active.
pub const SW_INTERNAL_LIMIT: u16 = 1 << 11;
/// Statusword bit 12: operation-mode specific (CSP/CSV/CST: drive follows the command value).
pub const SW_OMS_12: u16 = 1 << 12;
/// Statusword bit 13: operation-mode specific (CSP: following error).
pub const SW_OMS_13: u16 = 1 << 13;

/// The CiA 402 power states.
#[derive(Clone, Copy, PartialEq, Eq, Debug, Hash)]
pub enum State402 {
    /// Initialising; no power.
    NotReadyToSwitchOn,
    /// Initialised; waiting for shutdown.
    SwitchOnDisabled,
    /// Ready; bridge off.
    ReadyToSwitchOn,
    /// Bridge may be powered; no torque.
    SwitchedOn,
    /// Drive function enabled.
    OperationEnabled,
    /// Quick stop ramp running (or finished, options 5–8).
    QuickStopActive,
    /// A fault was detected; the fault reaction runs.
    FaultReactionActive,
    /// Faulted; waiting for fault reset.
    Fault,
}

impl State402 {
    /// All states.
    pub const ALL: [State402; 8] = [
        State402::NotReadyToSwitchOn,
        State402::SwitchOnDisabled,
        State402::ReadyToSwitchOn,
        State402::SwitchedOn,
        State402::OperationEnabled,
        State402::QuickStopActive,
        State402::FaultReactionActive,
        State402::Fault,
    ];

    /// Statusword bits 0–3, 5 and 6 of this state.
    pub const fn status_bits(self) -> u16 {
        match self {
            State402::NotReadyToSwitchOn => 0x00,
            State402::SwitchOnDisabled => 0x40,
            State402::ReadyToSwitchOn => 0x21,
            State402::SwitchedOn => 0x23,
            State402::OperationEnabled => 0x27,
            State402::QuickStopActive => 0x07,
            State402::FaultReactionActive => 0x0F,
            State402::Fault => 0x08,
        }
    }

    /// The mask that identifies this state in a statusword (0x4F or 0x6F).
    pub const fn status_mask(self) -> u16 {
        match self {
            State402::ReadyToSwitchOn
            | State402::SwitchedOn
            | State402::OperationEnabled
            | State402::QuickStopActive => 0x6F,
            _ => 0x4F,
        }
    }

    /// Decode a statusword (master side).
    pub fn from_statusword(sw: u16) -> Option<State402> {
        State402::ALL
            .into_iter()
            .find(|s| sw & s.status_mask() == s.status_bits())
    }
}

/// A command decoded from a controlword.
#[derive(Clone, Copy, PartialEq, Eq, Debug, Hash)]
pub enum Command {
    /// `0xxx x110`.
    Shutdown,
    /// `0xxx 0111`; in Operation enabled this is "disable operation".
    SwitchOn,
    /// `0xxx 1111`; in Ready to switch on this is "switch on + enable operation".
    EnableOperation,
    /// `0xxx xx0x`.
    DisableVoltage,
    /// `0xxx x01x`.
    QuickStop,
}

impl Command {
    /// Decode bits 0–3 and 7. `None` while bit 7 is set (fault reset is edge-triggered).
    pub const fn decode(cw: u16) -> Option<Command> {
        if cw & CW_FAULT_RESET != 0 {
            None
        } else if cw & 0x02 == 0 {
            Some(Command::DisableVoltage)
        } else if cw & 0x04 == 0 {
            Some(Command::QuickStop)
        } else if cw & 0x01 == 0 {
            Some(Command::Shutdown)
        } else if cw & 0x08 == 0 {
            Some(Command::SwitchOn)
        } else {
            Some(Command::EnableOperation)
        }
    }

    /// The canonical controlword (master side): 0x06, 0x07, 0x0F, 0x00, 0x02.
    pub const fn controlword(self) -> u16 {
        match self {
            Command::Shutdown => 0x06,
            Command::SwitchOn => 0x07,
            Command::EnableOperation => 0x0F,
            Command::DisableVoltage => 0x00,
            Command::QuickStop => 0x02,
        }
    }
}

/// Modes of operation (0x6060/0x6061).
#[derive(Clone, Copy, PartialEq, Eq, Debug, Hash)]
#[repr(i8)]
pub enum OperationMode {
    /// No mode.
    NoMode = 0,
    /// Profile position.
    ProfilePosition = 1,
    /// Velocity.
    Velocity = 2,
    /// Profile velocity.
    ProfileVelocity = 3,
    /// Profile torque.
    ProfileTorque = 4,
    /// Homing.
    Homing = 6,
    /// Interpolated position.
    InterpolatedPosition = 7,
    /// Cyclic synchronous position.
    CyclicSyncPosition = 8,
    /// Cyclic synchronous velocity.
    CyclicSyncVelocity = 9,
    /// Cyclic synchronous torque.
    CyclicSyncTorque = 10,
}

impl TryFrom<i8> for OperationMode {
    type Error = Cia402Error;
    fn try_from(raw: i8) -> Result<Self, Cia402Error> {
        use OperationMode::*;
        [
            NoMode,
            ProfilePosition,
            Velocity,
            ProfileVelocity,
            ProfileTorque,
            Homing,
            InterpolatedPosition,
            CyclicSyncPosition,
            CyclicSyncVelocity,
            CyclicSyncTorque,
        ]
        .into_iter()
        .find(|m| *m as i8 == raw)
        .ok_or(Cia402Error::UnknownMode(raw))
    }
}

impl OperationMode {
    /// This mode's bit in 0x6502 (bit `mode − 1`); 0 for [`OperationMode::NoMode`].
    pub const fn supported_bit(self) -> u32 {
        match self {
            OperationMode::NoMode => 0,
            m => 1 << (m as i8 - 1),
        }
    }

    /// 0x6502 value for a list of modes.
    pub const fn supported_mask(modes: &[OperationMode]) -> u32 {
        let mut mask = 0;
        let mut i = 0;
        while i < modes.len() {
            mask |= modes[i].supported_bit();
            i += 1;
        }
        mask
    }
}

/// CiA 402 errors.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Cia402Error {
    /// Not a mode CiA 402 defines.
    UnknownMode(i8),
    /// A defined mode this drive does not list in 0x6502.
    UnsupportedMode(OperationMode),
}

impl fmt::Display for Cia402Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Cia402Error::UnknownMode(m) => write!(f, "mode of operation {m} is not defined"),
            Cia402Error::UnsupportedMode(m) => write!(f, "mode {m:?} is not supported"),
        }
    }
}

impl core::error::Error for Cia402Error {}

/// A state change with its CiA 402 transition number.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub struct Transition {
    /// Transition number (1–16; "3+4" is reported as 4).
    pub number: u8,
    /// Before.
    pub from: State402,
    /// After.
    pub to: State402,
}

/// Statusword bits the firmware reports (everything but the state bits).
#[derive(Clone, Copy, PartialEq, Eq, Debug, Default)]
pub struct StatusFlags {
    /// Bit 4: DC link up.
    pub voltage_enabled: bool,
    /// Bit 7.
    pub warning: bool,
    /// Bit 9.
    pub remote: bool,
    /// Bit 10.
    pub target_reached: bool,
    /// Bit 11.
    pub internal_limit: bool,
    /// Bit 12 (mode specific).
    pub oms12: bool,
    /// Bit 13 (mode specific).
    pub oms13: bool,
}

/// The drive side of CiA 402.
#[derive(Clone, Copy, Debug)]
pub struct Drive402 {
    state: State402,
    controlword: u16,
    quick_stop_option: i16,
    supported: u32,
    mode: OperationMode,
    /// Non-state statusword bits, set by the firmware.
    pub flags: StatusFlags,
}

impl Drive402 {
    /// A drive in Not ready to switch on, supporting the modes in mask `supported`
    /// (0x6502), starting in `mode`, with quick stop option code 2 (ramp, then Switch on
    /// disabled).
    pub const fn new(supported: u32, mode: OperationMode) -> Self {
        Drive402 {
            state: State402::NotReadyToSwitchOn,
            controlword: 0,
            quick_stop_option: 2,
            supported,
            mode,
            flags: StatusFlags {
                voltage_enabled: false,
                warning: false,
                remote: true,
                target_reached: false,
                internal_limit: false,
                oms12: false,
                oms13: false,
            },
        }
    }

    /// Current state.
    pub const fn state(&self) -> State402 {
        self.state
    }

    /// Last controlword.
    pub const fn controlword(&self) -> u16 {
        self.controlword
    }

    /// Halt bit (8) of the last controlword.
    pub const fn halt(&self) -> bool {
        self.controlword & CW_HALT != 0
    }

    /// Supported modes (0x6502).
    pub const fn supported_modes(&self) -> u32 {
        self.supported
    }

    /// Modes of operation display (0x6061).
    pub const fn mode(&self) -> OperationMode {
        self.mode
    }

    /// Set the quick stop option code (0x605A): 5–8 stay in Quick stop active.
    pub fn set_quick_stop_option(&mut self, code: i16) {
        self.quick_stop_option = code;
    }

    /// Check a mode of operation (0x6060) write without applying it.
    pub fn check_mode(&self, raw: i8) -> Result<OperationMode, Cia402Error> {
        let m = OperationMode::try_from(raw)?;
        if m != OperationMode::NoMode && self.supported & m.supported_bit() == 0 {
            return Err(Cia402Error::UnsupportedMode(m));
        }
        Ok(m)
    }

    /// Apply a mode of operation (0x6060); the display (0x6061) follows at once.
    pub fn set_mode(&mut self, raw: i8) -> Result<OperationMode, Cia402Error> {
        let m = self.check_mode(raw)?;
        self.mode = m;
        Ok(m)
    }

    /// The statusword: state bits plus [`Drive402::flags`].
    pub fn statusword(&self) -> u16 {
        let f = &self.flags;
        let bit = |on: bool, b: u16| if on { b } else { 0 };
        self.state.status_bits()
            | bit(f.voltage_enabled, SW_VOLTAGE_ENABLED)
            | bit(f.warning, SW_WARNING)
            | bit(f.remote, SW_REMOTE)
            | bit(f.target_reached, SW_TARGET_REACHED)
            | bit(f.internal_limit, SW_INTERNAL_LIMIT)
            | bit(f.oms12, SW_OMS_12)
            | bit(f.oms13, SW_OMS_13)
    }

    fn go(&mut self, number: u8, to: State402) -> Option<Transition> {
        let from = self.state;
        self.state = to;
        Some(Transition { number, from, to })
    }

    /// Transition 1: initialisation finished.
    pub fn init_done(&mut self) -> Option<Transition> {
        match self.state {
            State402::NotReadyToSwitchOn => self.go(1, State402::SwitchOnDisabled),
            _ => None,
        }
    }

    /// Transition 13: a fault was detected (ignored while already faulted).
    pub fn fault(&mut self) -> Option<Transition> {
        match self.state {
            State402::FaultReactionActive | State402::Fault => None,
            _ => self.go(13, State402::FaultReactionActive),
        }
    }

    /// Transition 14: the fault reaction finished.
    pub fn fault_reaction_done(&mut self) -> Option<Transition> {
        match self.state {
            State402::FaultReactionActive => self.go(14, State402::Fault),
            _ => None,
        }
    }

    /// Transition 12: the quick stop ramp finished (options 5–8 stay in Quick stop active).
    pub fn quick_stop_done(&mut self) -> Option<Transition> {
        match self.state {
            State402::QuickStopActive if !(5..=8).contains(&self.quick_stop_option) => {
                self.go(12, State402::SwitchOnDisabled)
            }
            _ => None,
        }
    }

    /// Process a new controlword (0x6040) and return the transition it caused.
    pub fn handle_controlword(&mut self, cw: u16) -> Option<Transition> {
        let rising_reset = cw & CW_FAULT_RESET != 0 && self.controlword & CW_FAULT_RESET == 0;
        self.controlword = cw;
        use Command::*;
        use State402::*;
        if self.state == Fault {
            return if rising_reset {
                self.go(15, SwitchOnDisabled)
            } else {
                None
            };
        }
        let cmd = Command::decode(cw)?;
        match (self.state, cmd) {
            (SwitchOnDisabled, Shutdown) => self.go(2, ReadyToSwitchOn),
            (ReadyToSwitchOn, SwitchOn) => self.go(3, SwitchedOn),
            (ReadyToSwitchOn, EnableOperation) => self.go(4, OperationEnabled),
            (ReadyToSwitchOn, DisableVoltage | QuickStop) => self.go(7, SwitchOnDisabled),
            (SwitchedOn, EnableOperation) => self.go(4, OperationEnabled),
            (SwitchedOn, Shutdown) => self.go(6, ReadyToSwitchOn),
            (SwitchedOn, DisableVoltage | QuickStop) => self.go(10, SwitchOnDisabled),
            (OperationEnabled, SwitchOn) => self.go(5, SwitchedOn),
            (OperationEnabled, Shutdown) => self.go(8, ReadyToSwitchOn),
            (OperationEnabled, DisableVoltage) => self.go(9, SwitchOnDisabled),
            (OperationEnabled, QuickStop) => self.go(11, QuickStopActive),
            (QuickStopActive, DisableVoltage) => self.go(12, SwitchOnDisabled),
            (QuickStopActive, EnableOperation) if (5..=8).contains(&self.quick_stop_option) => {
                self.go(16, OperationEnabled)
            }
            _ => None,
        }
    }
}

/// An object-dictionary [`crate::od::Validator`] for CiA 402 drives: refuses writes of
/// 0x6060 (modes of operation) naming a mode that 0x6502 does not list, with
/// [`AbortCode::InvalidValue`]. Install with `od.set_validator(Some(cia402::validate_write))`.
pub fn validate_write<const N: usize, const B: usize>(
    od: &ObjectDictionary<N, B>,
    desc: &ObjectDesc,
    value: WriteValue<'_>,
) -> Result<(), AbortCode> {
    if (desc.index, desc.sub) != (0x6060, 0) {
        return Ok(());
    }
    let WriteValue::Scalar(Value::I8(raw)) = value else {
        return Err(AbortCode::LengthMismatch);
    };
    let supported = od.read_u32(0x6502, 0).unwrap_or(0);
    Drive402::new(supported, OperationMode::NoMode)
        .check_mode(raw)
        .map(|_| ())
        .map_err(|_| AbortCode::InvalidValue)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_state_decodes_from_its_own_bits() {
        for s in State402::ALL {
            assert_eq!(State402::from_statusword(s.status_bits()), Some(s));
            // Flags outside the masks do not disturb decoding.
            let noisy = s.status_bits() | 0xFF90 & !s.status_mask();
            assert_eq!(State402::from_statusword(noisy), Some(s), "{s:?}");
        }
    }

    #[test]
    fn command_decoding_follows_the_cia_402_table() {
        assert_eq!(Command::decode(0x06), Some(Command::Shutdown));
        assert_eq!(Command::decode(0x0E), Some(Command::Shutdown));
        assert_eq!(Command::decode(0x07), Some(Command::SwitchOn));
        assert_eq!(Command::decode(0x0F), Some(Command::EnableOperation));
        assert_eq!(
            Command::decode(0x010F),
            Some(Command::EnableOperation),
            "halt bit"
        );
        assert_eq!(Command::decode(0x00), Some(Command::DisableVoltage));
        assert_eq!(Command::decode(0x0D), Some(Command::DisableVoltage));
        assert_eq!(Command::decode(0x02), Some(Command::QuickStop));
        assert_eq!(Command::decode(0x0B), Some(Command::QuickStop));
        assert_eq!(Command::decode(0x8F), None);
        for c in [
            Command::Shutdown,
            Command::SwitchOn,
            Command::EnableOperation,
            Command::DisableVoltage,
            Command::QuickStop,
        ] {
            assert_eq!(Command::decode(c.controlword()), Some(c));
        }
    }

    #[test]
    fn modes_and_supported_mask() {
        let mask = OperationMode::supported_mask(&[
            OperationMode::CyclicSyncPosition,
            OperationMode::CyclicSyncVelocity,
            OperationMode::CyclicSyncTorque,
        ]);
        assert_eq!(mask, 0b11_1000_0000);
        let mut d = Drive402::new(mask, OperationMode::CyclicSyncPosition);
        assert_eq!(d.set_mode(9), Ok(OperationMode::CyclicSyncVelocity));
        assert_eq!(d.mode(), OperationMode::CyclicSyncVelocity);
        assert_eq!(
            d.set_mode(1),
            Err(Cia402Error::UnsupportedMode(OperationMode::ProfilePosition))
        );
        assert_eq!(d.set_mode(5), Err(Cia402Error::UnknownMode(5)));
        assert_eq!(d.mode(), OperationMode::CyclicSyncVelocity);
    }

    #[test]
    fn od_validator_checks_modes_against_0x6502() {
        use crate::od::Access;
        static T: [ObjectDesc; 2] = [
            ObjectDesc::value(0x6060, "Modes of operation", Access::Rw, Value::I8(8)),
            ObjectDesc::value(
                0x6502,
                "Supported drive modes",
                Access::Ro,
                Value::U32(0x380),
            ),
        ];
        let node = crate::cob::NodeId::new(1).unwrap();
        let mut od = ObjectDictionary::<2, 0>::new(&T, node).unwrap();
        od.set_validator(Some(validate_write));
        assert_eq!(od.sdo_write(0x6060, 0, &[1]), Err(AbortCode::InvalidValue));
        assert_eq!(od.sdo_write(0x6060, 0, &[5]), Err(AbortCode::InvalidValue));
        assert_eq!(od.sdo_write(0x6060, 0, &[10]), Ok(()));
        assert_eq!(od.read_i8(0x6060, 0), Ok(10));
    }
}
