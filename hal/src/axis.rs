//! Host side: one DC-motor axis as a controller sees it.
//!
//! An axis is a [`MotorDrive`] (mode, state requests, the command for the next cycle,
//! status) and an [`Encoder`] (position and velocity with the time they were sampled).
//! Both are *staged*: setters record what the next bus cycle sends and getters return what
//! the last cycle received, so they never block. The bus itself moves in
//! [`crate::cycle::ControlCycle::cycle`].
//!
//! Units are those of the axis' load side, always SI: metres and metres per second for a
//! linear axis (a Stewart leg), radians and radians per second for a rotary one (a PUMA
//! joint); effort is newtons or newton-metres accordingly. [`AxisKind`] says which.
//!
//! ## For controller authors
//!
//! ```
//! use tether_hal::axis::{Command, DriveState, Encoder, MotorDrive};
//!
//! /// Proportional position hold on top of a velocity-mode drive.
//! fn hold<A: MotorDrive + Encoder>(axis: &mut A, target_rad: f64) -> Result<(), A::Error> {
//!     if axis.status().state != DriveState::Enabled {
//!         return axis.enable();
//!     }
//!     let sample = axis.sample()?;
//!     axis.set_command(Command::Velocity(4.0 * (target_rad - sample.position)))
//! }
//! ```
//!
//! ## For driver authors
//!
//! Implement [`ErrorType`], [`MotorDrive`] and [`Encoder`] over whatever moves the bits
//! (a CiA 402 driver over CANopen, a simulated drive). Keep detailed errors of your own
//! and map them onto [`ErrorKind`] so generic code can react.

use core::fmt;

use crate::time::Instant;

/// An axis error, as generic code sees it.
pub trait Error: fmt::Debug {
    /// What kind of failure this is.
    fn kind(&self) -> ErrorKind;
}

/// Generic kinds of axis failure.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The bus or the link to the drive failed (no answer, lost heartbeat, bus off).
    Communication,
    /// The drive did not do what was asked within the allowed time.
    Timeout,
    /// The drive is in fault; [`MotorDrive::fault_reset`] may clear it.
    Fault,
    /// The command does not fit the drive's current mode or state.
    InvalidCommand,
    /// The command is outside a configured limit and was refused.
    Limit,
    /// The drive does not support this mode or request.
    Unsupported,
    /// Anything else.
    Other,
}

impl Error for ErrorKind {
    fn kind(&self) -> ErrorKind {
        *self
    }
}

impl Error for core::convert::Infallible {
    fn kind(&self) -> ErrorKind {
        match *self {}
    }
}

impl fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self {
            ErrorKind::Communication => "communication with the drive failed",
            ErrorKind::Timeout => "the drive did not respond in time",
            ErrorKind::Fault => "the drive is in fault",
            ErrorKind::InvalidCommand => "the command does not fit the drive's mode or state",
            ErrorKind::Limit => "the command exceeds a configured limit",
            ErrorKind::Unsupported => "the drive does not support this",
            ErrorKind::Other => "axis error",
        };
        f.write_str(s)
    }
}

impl core::error::Error for ErrorKind {}

/// Holds the error type of an axis.
pub trait ErrorType {
    /// The error this axis returns.
    type Error: Error;
}

impl<T: ErrorType + ?Sized> ErrorType for &mut T {
    type Error = T::Error;
}

/// Whether the axis' load side moves along a line or turns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AxisKind {
    /// Metres, metres per second, newtons.
    Linear,
    /// Radians, radians per second, newton-metres.
    Rotary,
}

/// Which loop the drive closes: the CiA 402 cyclic synchronous modes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Cyclic synchronous position (CSP, 8): the drive runs position, speed and current loops.
    Position,
    /// Cyclic synchronous velocity (CSV, 9): speed and current loops.
    Velocity,
    /// Cyclic synchronous torque (CST, 10): current loop only.
    Torque,
}

/// Why a drive is in fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum FaultCause {
    /// Motor current above its limit.
    OverCurrent,
    /// Supply voltage out of range.
    Supply,
    /// Position or speed error beyond the following-error window.
    FollowingError,
    /// A position limit or hard stop was reached.
    PositionLimit,
    /// The encoder stopped counting or reported an error.
    Encoder,
    /// The drive lost the host's heartbeat and stopped itself.
    HostLost,
    /// The host lost the drive (no heartbeat, no feedback).
    DriveLost,
    /// Any other drive-reported fault, by its CiA 301 EMCY error code.
    Other(u16),
}

/// The drive's power state, as CiA 402 defines it, reduced to what a controller acts on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DriveState {
    /// Not ready to switch on, or switch on disabled: the bridge is off.
    Disabled,
    /// Ready to switch on or switched on: powered, not following commands.
    Ready,
    /// Operation enabled: the drive follows commands.
    Enabled,
    /// Quick stop active: the drive decelerates and holds.
    QuickStop,
    /// Fault (or fault reaction active), with its cause.
    Fault(FaultCause),
}

/// What a controller asks of the drive's state machine.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StateRequest {
    /// Walk to operation enabled.
    Enable,
    /// Remove power from the bridge (switch on disabled).
    Disable,
    /// Quick stop: decelerate and hold.
    QuickStop,
    /// Clear a fault (rising edge of controlword bit 7).
    FaultReset,
}

/// The set point of the next cycle, in load-side SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Command {
    /// Position in m or rad (CSP), with velocity feed-forward in m/s or rad/s.
    Position {
        /// Target position.
        position: f64,
        /// Velocity feed-forward; 0 when unknown.
        velocity_ff: f64,
    },
    /// Velocity in m/s or rad/s (CSV).
    Velocity(f64),
    /// Effort in N or N·m (CST).
    Effort(f64),
}

impl Command {
    /// The mode this command belongs to.
    pub fn mode(&self) -> Mode {
        match self {
            Command::Position { .. } => Mode::Position,
            Command::Velocity(_) => Mode::Velocity,
            Command::Effort(_) => Mode::Torque,
        }
    }
}

/// What the drive reported in the last cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriveStatus {
    /// Power state.
    pub state: DriveState,
    /// Mode the drive reports it is in.
    pub mode: Option<Mode>,
    /// Motor current, A.
    pub current_a: f64,
    /// Load-side effort, N or N·m.
    pub effort: f64,
    /// When the drive sampled this.
    pub sample_time: Instant,
}

/// What the encoder reported in the last cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EncoderSample {
    /// Load-side position, m or rad.
    pub position: f64,
    /// Load-side velocity, m/s or rad/s.
    pub velocity: f64,
    /// When the drive sampled this.
    pub sample_time: Instant,
}

/// A DC-motor drive, as the host sees it.
pub trait MotorDrive: ErrorType {
    /// Ask the state machine for a transition; it takes effect over the next cycles.
    fn request(&mut self, request: StateRequest) -> Result<(), Self::Error>;

    /// Choose the loop the drive closes. Drives may refuse a change while enabled.
    fn set_mode(&mut self, mode: Mode) -> Result<(), Self::Error>;

    /// Stage the set point sent in the next cycle. A command of the wrong mode is an
    /// [`ErrorKind::InvalidCommand`]; one beyond a configured limit is [`ErrorKind::Limit`].
    fn set_command(&mut self, command: Command) -> Result<(), Self::Error>;

    /// What the drive reported in the last cycle.
    fn status(&self) -> DriveStatus;

    /// Whether the axis moves along a line or turns.
    fn kind(&self) -> AxisKind;

    /// Shorthand for [`StateRequest::Enable`].
    fn enable(&mut self) -> Result<(), Self::Error> {
        self.request(StateRequest::Enable)
    }

    /// Shorthand for [`StateRequest::Disable`].
    fn disable(&mut self) -> Result<(), Self::Error> {
        self.request(StateRequest::Disable)
    }

    /// Shorthand for [`StateRequest::QuickStop`].
    fn quick_stop(&mut self) -> Result<(), Self::Error> {
        self.request(StateRequest::QuickStop)
    }

    /// Shorthand for [`StateRequest::FaultReset`].
    fn fault_reset(&mut self) -> Result<(), Self::Error> {
        self.request(StateRequest::FaultReset)
    }

    /// Whether the drive follows commands now.
    fn is_enabled(&self) -> bool {
        self.status().state == DriveState::Enabled
    }
}

/// An axis encoder, as the host sees it.
pub trait Encoder: ErrorType {
    /// The last sample. An error means no valid sample exists (never received, stale).
    fn sample(&self) -> Result<EncoderSample, Self::Error>;

    /// Position of the last sample, m or rad.
    fn position(&self) -> Result<f64, Self::Error> {
        self.sample().map(|s| s.position)
    }

    /// Velocity of the last sample, m/s or rad/s.
    fn velocity(&self) -> Result<f64, Self::Error> {
        self.sample().map(|s| s.velocity)
    }
}

impl<T: MotorDrive + ?Sized> MotorDrive for &mut T {
    fn request(&mut self, request: StateRequest) -> Result<(), Self::Error> {
        T::request(self, request)
    }
    fn set_mode(&mut self, mode: Mode) -> Result<(), Self::Error> {
        T::set_mode(self, mode)
    }
    fn set_command(&mut self, command: Command) -> Result<(), Self::Error> {
        T::set_command(self, command)
    }
    fn status(&self) -> DriveStatus {
        T::status(self)
    }
    fn kind(&self) -> AxisKind {
        T::kind(self)
    }
}

impl<T: Encoder + ?Sized> Encoder for &mut T {
    fn sample(&self) -> Result<EncoderSample, Self::Error> {
        T::sample(self)
    }
}
