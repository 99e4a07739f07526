//! Firmware side: the peripherals a DC-motor drive's microcontroller has.
//!
//! - the H-bridge: two `embedded-hal` [`SetDutyCycle`] channels, driven by [`HBridge`];
//! - enable and brake lines: `embedded-hal` [`OutputPin`];
//! - the encoder counter ([`EncoderCounter`]) and the current sense ([`CurrentSense`]),
//!   which `embedded-hal` does not have, in its shape: `Error`/`ErrorKind`/`ErrorType`.
//!
//! ## For HAL authors
//!
//! An encoder counter is a free-running timer in quadrature mode: return its raw value; the
//! firmware unwraps the 32-bit roll-over itself.
//!
//! ```
//! use core::convert::Infallible;
//! use tether_hal::peripheral::{EncoderCounter, ErrorType};
//!
//! struct Tim2 { cnt: u32 }
//! impl ErrorType for Tim2 { type Error = Infallible; }
//! impl EncoderCounter for Tim2 {
//!     fn count(&mut self) -> Result<u32, Infallible> { Ok(self.cnt) }
//!     fn counts_per_revolution(&self) -> u32 { 4 * 500 } // 500-line encoder, x4 decoding
//! }
//! ```

use core::fmt;

pub use embedded_hal::digital::OutputPin;
pub use embedded_hal::pwm::SetDutyCycle;

/// A peripheral error, as generic firmware sees it.
pub trait Error: fmt::Debug {
    /// What kind of failure this is.
    fn kind(&self) -> ErrorKind;
}

/// Generic kinds of peripheral failure.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The sensor reports a hardware fault (broken wire, lost signal).
    Sensor,
    /// A conversion did not finish in time.
    Timeout,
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
        f.write_str(match self {
            ErrorKind::Sensor => "sensor fault",
            ErrorKind::Timeout => "conversion timed out",
            ErrorKind::Other => "peripheral error",
        })
    }
}

impl core::error::Error for ErrorKind {}

/// Holds a peripheral's error type.
pub trait ErrorType {
    /// The error this peripheral returns.
    type Error: Error;
}

impl<T: ErrorType + ?Sized> ErrorType for &mut T {
    type Error = T::Error;
}

/// A quadrature encoder counter.
pub trait EncoderCounter: ErrorType {
    /// The raw counter value; it wraps at 2³².
    fn count(&mut self) -> Result<u32, Self::Error>;

    /// Counts per motor revolution (lines × 4 for quadrature decoding).
    fn counts_per_revolution(&self) -> u32;
}

impl<T: EncoderCounter + ?Sized> EncoderCounter for &mut T {
    fn count(&mut self) -> Result<u32, Self::Error> {
        T::count(self)
    }
    fn counts_per_revolution(&self) -> u32 {
        T::counts_per_revolution(self)
    }
}

/// A motor-current sense (shunt amplifier + ADC).
pub trait CurrentSense: ErrorType {
    /// Armature current, A, signed in the direction of positive bridge voltage.
    fn current_a(&mut self) -> Result<f32, Self::Error>;
}

impl<T: CurrentSense + ?Sized> CurrentSense for &mut T {
    fn current_a(&mut self) -> Result<f32, Self::Error> {
        T::current_a(self)
    }
}

/// A supply (DC link) voltage sense.
pub trait SupplySense: ErrorType {
    /// Supply voltage, V.
    fn supply_v(&mut self) -> Result<f32, Self::Error>;
}

impl<T: SupplySense + ?Sized> SupplySense for &mut T {
    fn supply_v(&mut self) -> Result<f32, Self::Error> {
        T::supply_v(self)
    }
}

/// A full H-bridge made of two half-bridge PWM channels, sign-magnitude modulation: the
/// positive half carries the duty for positive voltage, the negative half for negative,
/// the idle half is held low (so both low sides conduct during the off time).
pub struct HBridge<A, B> {
    positive: A,
    negative: B,
}

impl<A: SetDutyCycle, B: SetDutyCycle<Error = A::Error>> HBridge<A, B> {
    /// Wrap the two half-bridge channels; both start fully off.
    pub fn new(mut positive: A, mut negative: B) -> Result<Self, A::Error> {
        positive.set_duty_cycle_fully_off()?;
        negative.set_duty_cycle_fully_off()?;
        Ok(HBridge { positive, negative })
    }

    /// Apply a signed duty in [-1, 1] (clamped; NaN counts as 0). Returns the duty actually
    /// applied after quantisation to the timer's resolution.
    pub fn set_duty(&mut self, duty: f32) -> Result<f32, A::Error> {
        let d = if duty.is_nan() {
            0.0
        } else {
            duty.clamp(-1.0, 1.0)
        };
        let max = self.positive.max_duty_cycle();
        // Round to the nearest timer step; `max` is at most u16::MAX so this cannot overflow.
        let steps = (if d < 0.0 { -d } else { d } * max as f32 + 0.5) as u16;
        let steps = steps.min(max);
        if d >= 0.0 {
            self.negative.set_duty_cycle_fully_off()?;
            self.positive.set_duty_cycle(steps)?;
        } else {
            self.positive.set_duty_cycle_fully_off()?;
            self.negative.set_duty_cycle(steps)?;
        }
        let applied = steps as f32 / max.max(1) as f32;
        Ok(if d < 0.0 { -applied } else { applied })
    }

    /// Both halves off: the motor coasts.
    pub fn coast(&mut self) -> Result<(), A::Error> {
        self.positive.set_duty_cycle_fully_off()?;
        self.negative.set_duty_cycle_fully_off()
    }

    /// The positive half-bridge channel.
    pub fn positive(&self) -> &A {
        &self.positive
    }

    /// The negative half-bridge channel.
    pub fn negative(&self) -> &B {
        &self.negative
    }

    /// Give back the two channels.
    pub fn release(self) -> (A, B) {
        (self.positive, self.negative)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_hal_mock::eh1::pwm::{Mock, Transaction as T};

    #[test]
    fn bridge_routes_sign_to_the_right_half_and_quantises() {
        // new(): both off; +0.25: read max, other half off, 250/1000; -1.7: clamps to -1.
        let pos = Mock::new(&[
            T::set_duty_cycle(0),
            T::max_duty_cycle(1000),
            T::set_duty_cycle(250),
            T::max_duty_cycle(1000),
            T::set_duty_cycle(0),
        ]);
        let neg = Mock::new(&[
            T::set_duty_cycle(0),
            T::set_duty_cycle(0),
            T::set_duty_cycle(1000),
        ]);
        let mut bridge = HBridge::new(pos, neg).unwrap();
        assert_eq!(bridge.set_duty(0.25).unwrap(), 0.25);
        // Beyond full scale clamps to fully on, negative side.
        assert_eq!(bridge.set_duty(-1.7).unwrap(), -1.0);
        let (mut a, mut b) = bridge.release();
        a.done();
        b.done();
    }
}
