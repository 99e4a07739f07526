//! Simulated drive-MCU peripherals: plain registers that the simulated rig writes from the
//! plant (encoder, current, supply) and reads back into the plant (PWM duty, enable pin).
//! They implement the same HAL traits a real MCU's peripherals would, so the firmware
//! cannot tell the difference.
//!
//! Fault injection lives here too, at the level a real fault would appear: a stuck
//! encoder keeps its count, a current-sense offset looks like an over-current.

use core::convert::Infallible;
use tether_models::rng::SplitMix64;

use tether_hal::peripheral::{
    CurrentSense, EncoderCounter, ErrorType, OutputPin, SetDutyCycle, SupplySense,
};

/// One PWM channel of a half bridge: the compare register.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SimPwm {
    duty: u16,
    max: u16,
}

impl SimPwm {
    /// A channel with `max` steps of resolution (the timer's auto-reload value).
    pub fn new(max: u16) -> Self {
        SimPwm {
            duty: 0,
            max: max.max(1),
        }
    }

    /// The duty the firmware set, as a fraction in [0, 1].
    pub fn fraction(&self) -> f64 {
        self.duty as f64 / self.max as f64
    }
}

impl embedded_hal::pwm::ErrorType for SimPwm {
    type Error = Infallible;
}

impl SetDutyCycle for SimPwm {
    fn max_duty_cycle(&self) -> u16 {
        self.max
    }
    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Infallible> {
        self.duty = duty.min(self.max);
        Ok(())
    }
}

/// A digital output (bridge enable, brake release).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SimPin {
    high: bool,
}

impl SimPin {
    /// The level the firmware set.
    pub fn is_high(&self) -> bool {
        self.high
    }
}

impl embedded_hal::digital::ErrorType for SimPin {
    type Error = Infallible;
}

impl OutputPin for SimPin {
    fn set_low(&mut self) -> Result<(), Infallible> {
        self.high = false;
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Infallible> {
        self.high = true;
        Ok(())
    }
}

/// A quadrature counter fed from the motor angle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimEncoder {
    count: u32,
    counts_per_revolution: u32,
    /// Fault injection: the counter stops following the shaft.
    pub stuck: bool,
}

impl SimEncoder {
    /// A counter at zero with this resolution.
    pub fn new(counts_per_revolution: u32) -> Self {
        SimEncoder {
            count: 0,
            counts_per_revolution: counts_per_revolution.max(1),
            stuck: false,
        }
    }

    /// Latch the shaft angle, as the quadrature decoder would (floor to whole counts,
    /// wrap at 2³² like the 32-bit timer).
    pub fn set_motor_angle_rad(&mut self, angle_rad: f64) {
        if self.stuck {
            return;
        }
        let counts =
            (angle_rad / core::f64::consts::TAU * self.counts_per_revolution as f64).floor();
        // i64 holds any reachable angle; `as u32` is the intended 2³² wrap.
        self.count = (counts as i64) as u32;
    }
}

impl ErrorType for SimEncoder {
    type Error = Infallible;
}

impl EncoderCounter for SimEncoder {
    fn count(&mut self) -> Result<u32, Infallible> {
        Ok(self.count)
    }
    fn counts_per_revolution(&self) -> u32 {
        self.counts_per_revolution
    }
}

/// A shunt current sense: the plant's current, quantised like a 12-bit ADC over
/// ±`full_scale_a`, plus optional deterministic noise and an injectable offset.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimCurrentSense {
    value_a: f32,
    full_scale_a: f32,
    noise_a: f32,
    rng: SplitMix64,
    /// Fault injection: added to every reading, A.
    pub offset_a: f32,
}

impl SimCurrentSense {
    /// A sense with ±`full_scale_a` range and uniform noise of ±`noise_a` (0 for none),
    /// seeded so that runs repeat exactly.
    pub fn new(full_scale_a: f32, noise_a: f32, seed: u64) -> Self {
        SimCurrentSense {
            value_a: 0.0,
            full_scale_a: full_scale_a.abs().max(1e-3),
            noise_a,
            rng: SplitMix64::new(seed),
            offset_a: 0.0,
        }
    }

    /// Latch the plant's armature current.
    pub fn set_current_a(&mut self, current_a: f64) {
        // A current decaying toward zero (an axis without gravity load at rest) is a normal
        // f64 long after it is an f32 subnormal, which would slow every reading ~100x.
        self.value_a = crate::control::flush_subnormal(current_a as f32);
    }

    fn next_uniform(&mut self) -> f32 {
        self.rng.symmetric() as f32
    }
}

impl ErrorType for SimCurrentSense {
    type Error = Infallible;
}

impl CurrentSense for SimCurrentSense {
    fn current_a(&mut self) -> Result<f32, Infallible> {
        let noise = if self.noise_a > 0.0 {
            self.noise_a * self.next_uniform()
        } else {
            0.0
        };
        let raw =
            (self.value_a + self.offset_a + noise).clamp(-self.full_scale_a, self.full_scale_a);
        let lsb = 2.0 * self.full_scale_a / 4096.0;
        Ok((raw / lsb).round() * lsb)
    }
}

/// The DC-link voltage sense.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimSupply {
    /// Supply voltage, V (fault injection: change it).
    pub voltage_v: f32,
}

impl ErrorType for SimSupply {
    type Error = Infallible;
}

impl SupplySense for SimSupply {
    fn supply_v(&mut self) -> Result<f32, Infallible> {
        Ok(self.voltage_v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encoder_floors_and_wraps_like_a_32_bit_timer() {
        let mut e = SimEncoder::new(4096);
        e.set_motor_angle_rad(core::f64::consts::TAU * 1.5);
        assert_eq!(e.count().unwrap(), 6144);
        e.set_motor_angle_rad(-1e-9);
        assert_eq!(e.count().unwrap(), u32::MAX);
        e.stuck = true;
        e.set_motor_angle_rad(10.0);
        assert_eq!(e.count().unwrap(), u32::MAX);
    }

    #[test]
    fn current_sense_quantises_and_repeats() {
        let mut a = SimCurrentSense::new(10.0, 0.05, 7);
        let mut b = SimCurrentSense::new(10.0, 0.05, 7);
        a.set_current_a(1.234);
        b.set_current_a(1.234);
        for _ in 0..100 {
            let x = a.current_a().unwrap();
            assert_eq!(x, b.current_a().unwrap());
            assert!((x - 1.234).abs() <= 0.05 + 20.0 / 4096.0);
        }
        a.offset_a = 50.0;
        assert_eq!(a.current_a().unwrap(), 10.0, "clips at full scale");
    }

    #[test]
    fn pwm_clamps_to_its_resolution() {
        let mut p = SimPwm::new(1000);
        p.set_duty_cycle(5000).unwrap();
        assert_eq!(p.fraction(), 1.0);
        p.set_duty_cycle_fraction(1, 4).unwrap();
        assert_eq!(p.fraction(), 0.25);
    }
}
