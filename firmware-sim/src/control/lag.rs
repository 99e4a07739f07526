//! The lag compensator (1 + T1 s)/(1 + T2 s) of the paper's eq. (55), which the leader's
//! legs put on the output of the position PID.
//!
//! Discretised with the bilinear (Tustin) transform at the position loop's period h:
//! `y[k] = b0 x[k] + b1 x[k−1] − a1 y[k−1]` with `b0 = (h + 2T1)/(h + 2T2)`,
//! `b1 = (h − 2T1)/(h + 2T2)`, `a1 = (h − 2T2)/(h + 2T2)`. Tustin keeps the continuous
//! filter's stability (T2 > 0 ⇒ |a1| < 1) and its DC gain of exactly 1, and needs no
//! transcendental functions, so it runs unchanged on an MCU without libm.
//! T1 = T2 makes it the identity.

/// Time constants of a lead/lag filter.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(deny_unknown_fields))]
pub struct LagParams {
    /// Zero time constant T1, s.
    pub t1_s: f32,
    /// Pole time constant T2, s (> 0; T2 > T1 makes it a lag).
    pub t2_s: f32,
}

/// A discrete (1 + T1 s)/(1 + T2 s) filter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LagCompensator {
    b0: f32,
    b1: f32,
    a1: f32,
    x1: f32,
    y1: f32,
}

impl LagCompensator {
    /// The filter for `params` at sample period `period_s`.
    pub fn new(params: LagParams, period_s: f32) -> Self {
        let h = period_s;
        let den = h + 2.0 * params.t2_s;
        LagCompensator {
            b0: (h + 2.0 * params.t1_s) / den,
            b1: (h - 2.0 * params.t1_s) / den,
            a1: (h - 2.0 * params.t2_s) / den,
            x1: 0.0,
            y1: 0.0,
        }
    }

    /// The identity filter.
    pub fn identity() -> Self {
        LagCompensator {
            b0: 1.0,
            b1: 0.0,
            a1: 0.0,
            x1: 0.0,
            y1: 0.0,
        }
    }

    /// Clear the history.
    pub fn reset(&mut self) {
        self.x1 = 0.0;
        self.y1 = 0.0;
    }

    /// One sample.
    pub fn update(&mut self, x: f32) -> f32 {
        let y = super::flush_subnormal(self.b0 * x + self.b1 * self.x1 - self.a1 * self.y1);
        self.x1 = x;
        self.y1 = y;
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dc_gain_is_one_and_high_frequency_gain_is_t1_over_t2() {
        let p = LagParams {
            t1_s: 0.01,
            t2_s: 0.05,
        };
        let mut f = LagCompensator::new(p, 1e-3);
        let mut y = 0.0;
        for _ in 0..5000 {
            y = f.update(1.0);
        }
        assert!((y - 1.0).abs() < 1e-4, "DC gain {y}");
        // Alternating input at Nyquist: Tustin maps s = ∞ to z = −1, gain T1/T2.
        let mut f = LagCompensator::new(p, 1e-3);
        let mut amp = 0.0f32;
        for k in 0..5000 {
            let x = if k % 2 == 0 { 1.0 } else { -1.0 };
            amp = f.update(x).abs();
        }
        assert!((amp - 0.2).abs() < 1e-3, "Nyquist gain {amp}");
    }

    #[test]
    fn equal_time_constants_are_the_identity() {
        let mut f = LagCompensator::new(
            LagParams {
                t1_s: 0.02,
                t2_s: 0.02,
            },
            1e-3,
        );
        for x in [0.0, 1.0, -3.0, 7.5] {
            assert!((f.update(x) - x).abs() < 1e-6);
        }
    }

    #[test]
    fn step_response_matches_the_continuous_filter() {
        // Continuous step response: 1 − (1 − T1/T2) e^(−t/T2).
        let (t1, t2, h) = (0.005f32, 0.02f32, 1e-4f32);
        let mut f = LagCompensator::new(LagParams { t1_s: t1, t2_s: t2 }, h);
        for k in 1..=400 {
            let y = f.update(1.0);
            let t = k as f32 * h - h / 2.0; // Tustin responds half a sample early
            let want = 1.0 - (1.0 - t1 / t2) * (-t / t2).exp();
            assert!((y - want).abs() < 2e-3, "k={k} y={y} want={want}");
        }
    }
}
