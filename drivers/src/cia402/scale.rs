//! Unit scaling between the drive's CiA 402 units and load-side SI.
//!
//! On the bus: position in encoder increments (motor side), velocity in increments/s,
//! current and torque in ‰ of the rated current 0x6075 (mA) and rated torque 0x6076
//! (mN·m). On the host: m, m/s, N for a linear axis; rad, rad/s, N·m for a rotary one.
//!
//! With r = load motion per motor radian (signed) and c = counts per motor revolution:
//! `load = load_at_zero + r · counts · 2π / c`, `v_load = r · ω_motor`, and by power balance
//! (no losses) `τ_motor = effort · r`.

use std::f64::consts::TAU;

use super::config::AxisConfig;

/// Why a value cannot go on the wire.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ScaleError {
    /// Not a finite number.
    NotFinite,
    /// Beyond the wire type's range; the value in wire units.
    OutOfRange(f64),
}

/// The conversion of one axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scaling {
    /// Load units per count.
    load_per_count: f64,
    /// Load position at count 0.
    zero: f64,
    /// Signed load motion per motor radian.
    load_per_motor_rad: f64,
    /// Rated current, A (1000 ‰ of 0x6078).
    rated_current_a: f64,
    /// Rated torque, N·m (1000 ‰ of 0x6071/0x6077).
    rated_torque_n_m: f64,
}

fn to_i32(x: f64) -> Result<i32, ScaleError> {
    if !x.is_finite() {
        return Err(ScaleError::NotFinite);
    }
    let r = x.round();
    if r < f64::from(i32::MIN) || r > f64::from(i32::MAX) {
        return Err(ScaleError::OutOfRange(r));
    }
    Ok(r as i32)
}

impl Scaling {
    /// The scaling of `axis` with the drive's rated current (0x6075, mA) and torque
    /// (0x6076, mN·m).
    pub fn new(axis: &AxisConfig, rated_current_ma: u32, rated_torque_mnm: u32) -> Self {
        let rad_per_count = TAU / f64::from(axis.counts_per_revolution.max(1));
        Scaling {
            load_per_count: axis.load_per_motor_rad * rad_per_count,
            zero: axis.load_at_zero_count,
            load_per_motor_rad: axis.load_per_motor_rad,
            rated_current_a: f64::from(rated_current_ma.max(1)) * 1e-3,
            rated_torque_n_m: f64::from(rated_torque_mnm.max(1)) * 1e-3,
        }
    }

    /// Load-side position of a count.
    pub fn position(&self, counts: i32) -> f64 {
        self.zero + self.load_per_count * f64::from(counts)
    }

    /// The count of a load-side position.
    pub fn position_counts(&self, position: f64) -> Result<i32, ScaleError> {
        to_i32((position - self.zero) / self.load_per_count)
    }

    /// Load-side velocity of increments/s.
    pub fn velocity(&self, counts_per_s: i32) -> f64 {
        self.load_per_count * f64::from(counts_per_s)
    }

    /// Increments/s of a load-side velocity.
    pub fn velocity_counts(&self, velocity: f64) -> Result<i32, ScaleError> {
        to_i32(velocity / self.load_per_count)
    }

    /// Motor current, A, of a ‰ reading.
    pub fn current_a(&self, per_mille: i16) -> f64 {
        f64::from(per_mille) * 1e-3 * self.rated_current_a
    }

    /// Load-side effort (N or N·m) of a current (torque ∝ current with the rated ratio).
    pub fn effort_of_current(&self, current_a: f64) -> f64 {
        let motor_torque = current_a * self.rated_torque_n_m / self.rated_current_a;
        motor_torque / self.load_per_motor_rad
    }

    /// ‰ of rated torque (0x6071) of a load-side effort.
    pub fn torque_per_mille(&self, effort: f64) -> Result<i16, ScaleError> {
        let pm = to_i32(effort * self.load_per_motor_rad / self.rated_torque_n_m * 1e3)?;
        i16::try_from(pm).map_err(|_| ScaleError::OutOfRange(f64::from(pm)))
    }

    /// The soft limits in counts, ordered (a negative ratio swaps them).
    pub fn limits_counts(&self, min: f64, max: f64) -> Result<(i32, i32), ScaleError> {
        let (a, b) = (self.position_counts(min)?, self.position_counts(max)?);
        Ok((a.min(b), a.max(b)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cia402::config::SoftLimits;
    use tether_hal::axis::AxisKind;

    fn leg() -> AxisConfig {
        AxisConfig {
            node_id: 1,
            kind: AxisKind::Linear,
            counts_per_revolution: 4096,
            // 2 mm lead, 16:1 belt: 1.989e-5 m per motor radian.
            load_per_motor_rad: 0.002 / (16.0 * TAU),
            load_at_zero_count: 0.2485,
            soft_limits: SoftLimits {
                min: 0.22,
                max: 0.28,
            },
            max_step: 1e-3,
            max_effort: None,
        }
    }

    #[test]
    fn positions_round_trip_to_a_count() {
        let s = Scaling::new(&leg(), 3400, 39);
        // One screw turn (16 motor turns) is 2 mm.
        let c = s.position_counts(0.2485 + 0.002).unwrap();
        assert_eq!(c, 16 * 4096);
        assert!((s.position(c) - 0.2505).abs() < 1e-12);
        let per_count = 0.002 / (16.0 * 4096.0);
        for x in [0.22, 0.2485, 0.27991] {
            let back = s.position(s.position_counts(x).unwrap());
            assert!((back - x).abs() <= per_count / 2.0 + 1e-15, "{x} → {back}");
        }
    }

    #[test]
    fn a_negative_ratio_flips_direction_and_limit_order() {
        let mut a = leg();
        a.load_per_motor_rad = -a.load_per_motor_rad;
        let s = Scaling::new(&a, 3400, 39);
        assert!(s.position_counts(0.25).unwrap() < 0);
        assert!(s.velocity(100) < 0.0);
        let (lo, hi) = s.limits_counts(0.22, 0.28).unwrap();
        assert!(lo < hi);
        assert_eq!(hi, s.position_counts(0.22).unwrap());
    }

    #[test]
    fn effort_and_current_use_the_rated_values() {
        // Stewart motor: 3.4 A rated, Kt 0.0117 → 39 mN·m rated torque.
        let s = Scaling::new(&leg(), 3400, 39);
        assert!((s.current_a(500) - 1.7).abs() < 1e-12);
        // 1 A gives 0.0117 N·m (rounded rating 39/3.4) at the motor; F = τ / r.
        let f = s.effort_of_current(1.0);
        let r = 0.002 / (16.0 * TAU);
        assert!((f - 0.039 / 3.4 / r).abs() < 1e-9, "{f}");
        // And back: that effort is 1 A / 3.4 A = 294 ‰ of rated torque.
        assert_eq!(s.torque_per_mille(f).unwrap(), 294);
    }

    #[test]
    fn values_beyond_the_wire_range_are_errors() {
        let s = Scaling::new(&leg(), 3400, 39);
        assert_eq!(s.position_counts(f64::NAN), Err(ScaleError::NotFinite));
        assert!(matches!(
            s.position_counts(1e6),
            Err(ScaleError::OutOfRange(_))
        ));
        assert!(matches!(
            s.torque_per_mille(1e9),
            Err(ScaleError::OutOfRange(_))
        ));
    }
}
