//! The drive's hardware as the firmware sees it: one [`Board`] per axis.
//!
//! [`HalBoard`] builds a board from `tether-hal` peripheral traits (two PWM half bridges,
//! an enable pin, an encoder counter, a current sense and a supply sense), so the same
//! firmware runs on a microcontroller's peripherals or on the simulator's.

use tether_hal::peripheral::{
    CurrentSense, EncoderCounter, HBridge, OutputPin, SetDutyCycle, SupplySense,
};

/// A sensor that failed to read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SensorFault {
    /// The encoder counter.
    Encoder,
    /// The current sense.
    Current,
    /// The supply sense.
    Supply,
}

/// What the firmware needs from one axis' hardware.
pub trait Board {
    /// Apply a signed bridge duty in [−1, 1]; returns what was applied after quantisation.
    fn set_duty(&mut self, duty: f32) -> f32;
    /// Power the bridge (true) or leave the motor floating (false).
    fn enable_bridge(&mut self, on: bool);
    /// Raw encoder counter (wraps at 2³²).
    fn encoder_count(&mut self) -> Result<u32, SensorFault>;
    /// Encoder counts per motor revolution.
    fn counts_per_revolution(&self) -> u32;
    /// Armature current, A.
    fn current_a(&mut self) -> Result<f32, SensorFault>;
    /// Supply voltage, V.
    fn supply_v(&mut self) -> Result<f32, SensorFault>;
}

/// A [`Board`] made of HAL peripherals.
pub struct HalBoard<A, B, EN, E, C, S> {
    /// The H-bridge (two PWM half bridges).
    pub bridge: HBridge<A, B>,
    /// Bridge enable line.
    pub enable: EN,
    /// Quadrature counter.
    pub encoder: E,
    /// Shunt current sense.
    pub current: C,
    /// DC-link sense.
    pub supply: S,
}

impl<A, B, EN, E, C, S> Board for HalBoard<A, B, EN, E, C, S>
where
    A: SetDutyCycle,
    B: SetDutyCycle<Error = A::Error>,
    EN: OutputPin,
    E: EncoderCounter,
    C: CurrentSense,
    S: SupplySense,
{
    fn set_duty(&mut self, duty: f32) -> f32 {
        // A PWM write that fails leaves the bridge where it was; report no drive.
        self.bridge.set_duty(duty).unwrap_or(0.0)
    }

    fn enable_bridge(&mut self, on: bool) {
        let _ = if on {
            self.enable.set_high()
        } else {
            let _ = self.bridge.coast();
            self.enable.set_low()
        };
    }

    fn encoder_count(&mut self) -> Result<u32, SensorFault> {
        self.encoder.count().map_err(|_| SensorFault::Encoder)
    }

    fn counts_per_revolution(&self) -> u32 {
        self.encoder.counts_per_revolution()
    }

    fn current_a(&mut self) -> Result<f32, SensorFault> {
        self.current.current_a().map_err(|_| SensorFault::Current)
    }

    fn supply_v(&mut self) -> Result<f32, SensorFault> {
        self.supply.supply_v().map_err(|_| SensorFault::Supply)
    }
}
