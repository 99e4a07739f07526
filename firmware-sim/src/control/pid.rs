//! A discrete PID stage for a fixed sample period, as a drive MCU runs it.
//!
//! - derivative on the measurement (no kick when the set point steps), through a first-order
//!   filter with time constant `derivative_filter_s`;
//! - output clamped to `±output_limit`;
//! - anti-windup by conditional integration: the integrator does not grow while the output
//!   is saturated in the direction the error pushes, and is itself clamped to the limit, so
//!   it recovers as soon as the error changes sign.
//!
//! All arithmetic is `f32` and allocation-free: this runs at 10 kHz on a microcontroller.

/// Gains and limits of one PID stage.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(deny_unknown_fields))]
pub struct PidGains {
    /// Proportional gain (output unit per error unit).
    pub kp: f32,
    /// Integral gain (output unit per error unit per second).
    #[cfg_attr(feature = "std", serde(default))]
    pub ki: f32,
    /// Derivative gain (output unit per error unit per second⁻¹).
    #[cfg_attr(feature = "std", serde(default))]
    pub kd: f32,
    /// Time constant of the derivative filter, s (0: unfiltered).
    #[cfg_attr(feature = "std", serde(default))]
    pub derivative_filter_s: f32,
    /// Symmetric output limit (> 0).
    pub output_limit: f32,
}

/// One PID stage with its state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pid {
    gains: PidGains,
    period_s: f32,
    // Derived from the gains and the period once, not every sample (what a drive MCU
    // precomputes when the gains are written): the derivative filter's h/(τ+h), and ki·h.
    derivative_alpha: f32,
    ki_h: f32,
    integral: f32,
    derivative: f32,
    last_measurement: Option<f32>,
    saturated: bool,
}

impl Pid {
    /// A stage sampled every `period_s` seconds, at rest.
    pub fn new(gains: PidGains, period_s: f32) -> Self {
        Pid {
            gains,
            period_s,
            derivative_alpha: derivative_alpha(&gains, period_s),
            ki_h: gains.ki * period_s,
            integral: 0.0,
            derivative: 0.0,
            last_measurement: None,
            saturated: false,
        }
    }

    /// The gains in use.
    pub fn gains(&self) -> &PidGains {
        &self.gains
    }

    /// Replace the gains (e.g. written through the object dictionary); state is kept.
    pub fn set_gains(&mut self, gains: PidGains) {
        self.gains = gains;
        self.derivative_alpha = derivative_alpha(&gains, self.period_s);
        self.ki_h = gains.ki * self.period_s;
        self.integral = self.integral.clamp(-gains.output_limit, gains.output_limit);
    }

    /// Forget the integrator and the derivative history (on enable, mode change).
    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.derivative = 0.0;
        self.last_measurement = None;
        self.saturated = false;
    }

    /// Whether the last output hit the limit.
    pub fn is_saturated(&self) -> bool {
        self.saturated
    }

    /// One sample: returns the clamped output for `setpoint` and `measurement`; the
    /// derivative is taken of the measurement by differencing.
    pub fn update(&mut self, setpoint: f32, measurement: f32) -> f32 {
        // A stage without derivative gain (every PI stage) needs no rate: skip its division.
        let rate = match self.last_measurement {
            Some(last) if self.gains.kd != 0.0 => (measurement - last) / self.period_s,
            _ => 0.0,
        };
        self.last_measurement = Some(measurement);
        self.update_error(setpoint - measurement, rate)
    }

    /// One sample with the error and the measurement's rate of change supplied by the
    /// caller. The position loop uses this: its error comes from integer encoder counts
    /// (an `f32` position of thousands of radians would lose the resolution) and its rate
    /// is the speed estimate the speed loop already has.
    pub fn update_error(&mut self, error: f32, measurement_rate: f32) -> f32 {
        // A non-finite input (a broken sensor) must not poison the integrator for good.
        let error = if error.is_finite() { error } else { 0.0 };
        let measurement_rate = if measurement_rate.is_finite() {
            measurement_rate
        } else {
            0.0
        };
        let g = &self.gains;
        let limit = g.output_limit;

        // Filtered derivative: d ← d + h/(τ+h)·(raw − d). Only with a derivative gain: a
        // gain set later starts the filter from rest.
        let d_term = if g.kd != 0.0 {
            self.derivative = super::flush_subnormal(
                self.derivative + self.derivative_alpha * (measurement_rate - self.derivative),
            );
            g.kd * self.derivative
        } else {
            0.0
        };

        let unsaturated = g.kp * error + self.integral - d_term;
        let pushes_further =
            (unsaturated >= limit && error > 0.0) || (unsaturated <= -limit && error < 0.0);
        if !pushes_further {
            self.integral =
                super::flush_subnormal((self.integral + self.ki_h * error).clamp(-limit, limit));
        }
        let out = g.kp * error + self.integral - d_term;
        let clamped = if out.is_nan() {
            0.0
        } else {
            out.clamp(-limit, limit)
        };
        self.saturated = clamped != out;
        clamped
    }
}

/// The derivative filter's `h/(τ+h)`.
fn derivative_alpha(g: &PidGains, period_s: f32) -> f32 {
    period_s / (g.derivative_filter_s + period_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gains(kp: f32, ki: f32, kd: f32, limit: f32) -> PidGains {
        PidGains {
            kp,
            ki,
            kd,
            derivative_filter_s: 0.0,
            output_limit: limit,
        }
    }

    #[test]
    fn pi_drives_a_first_order_plant_to_the_setpoint() {
        // Plant: y' = (u − y)/τ, τ = 10 ms, sampled at 1 kHz.
        let mut pid = Pid::new(gains(2.0, 50.0, 0.0, 10.0), 1e-3);
        let mut y = 0.0f32;
        for _ in 0..2000 {
            let u = pid.update(1.0, y);
            y += (u - y) * (1e-3 / 10e-3);
        }
        assert!((y - 1.0).abs() < 1e-3, "y = {y}");
    }

    #[test]
    fn output_is_clamped_and_integrator_does_not_wind_up() {
        let mut pid = Pid::new(gains(1.0, 100.0, 0.0, 1.0), 1e-3);
        // Long saturation with a large error…
        for _ in 0..10_000 {
            assert!(pid.update(100.0, 0.0) <= 1.0);
        }
        assert!(pid.is_saturated());
        // …then the error reverses: the output must leave the positive limit at once
        // (a wound-up integrator would hold it there for a long time).
        let out = pid.update(-0.5, 0.0);
        assert!(out < 1.0, "out = {out}");
        let mut n = 0;
        while pid.update(-0.5, 0.0) > 0.0 {
            n += 1;
            assert!(n < 50, "integrator wound up");
        }
    }

    #[test]
    fn derivative_acts_on_measurement_not_setpoint() {
        let mut pid = Pid::new(gains(0.0, 0.0, 1.0, 1e3), 1e-3);
        pid.update(0.0, 0.0);
        // A set-point step gives no derivative kick.
        assert_eq!(pid.update(5.0, 0.0), 0.0);
        // A measurement ramp of 1 unit/s gives −kd·1.
        let out = pid.update(5.0, 1e-3);
        assert!((out + 1.0).abs() < 1e-3, "{out}");
    }

    #[test]
    fn nan_input_gives_a_safe_zero_output() {
        let mut pid = Pid::new(gains(1.0, 0.0, 0.0, 1.0), 1e-3);
        assert_eq!(pid.update(f32::NAN, 0.0), 0.0);
    }
}
