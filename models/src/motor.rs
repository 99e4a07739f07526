//! Brushed / coreless DC motor (paper eqs. 48–51).
//!
//! Electrical: `L di/dt = v − R i − Ke ω`; magnetic torque `T = Kt i`. The armature time
//! constant L/R is 61 µs for the Stewart motors, shorter than the 100 µs physics step, so
//! the RL part is stepped **exactly**: over a step the shaft speed is held (the mechanics
//! moves four orders of magnitude slower) and the linear ODE has the closed form
//! `i(t+h) = i∞ + (i(t) − i∞) e^(−h R/L)`, `i∞ = (v − Ke ω)/R`. That is stable and exact
//! for any step size; explicit Euler would diverge for h > 2L/R.
//!
//! Mechanics (rotor inertia, viscous and Coulomb friction) is owned by the plant, which
//! reflects the rotor through its transmission into its own equations of motion; this type
//! only offers the friction law so every plant uses the same one.

use serde::{Deserialize, Serialize};

use crate::config::{require_non_negative, require_positive, Validate};

/// Data sheet of one DC motor, in SI units.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DcMotorParams {
    /// Armature resistance, Ω.
    pub resistance_ohm: f64,
    /// Armature inductance, H.
    pub inductance_h: f64,
    /// Torque constant, N·m/A.
    pub torque_constant_n_m_per_a: f64,
    /// Back-EMF constant, V·s/rad.
    pub back_emf_v_s_per_rad: f64,
    /// Rotor inertia, kg·m².
    pub rotor_inertia_kg_m2: f64,
    /// Viscous friction at the motor shaft, N·m·s/rad.
    #[serde(default)]
    pub viscous_n_m_s_per_rad: f64,
    /// Coulomb friction at the motor shaft for positive speed, N·m (≥ 0).
    #[serde(default)]
    pub coulomb_positive_n_m: f64,
    /// Coulomb friction magnitude for negative speed, N·m (≥ 0).
    #[serde(default)]
    pub coulomb_negative_n_m: f64,
    /// Maximum continuous armature current the drive must respect, A.
    pub max_current_a: f64,
}

impl Validate for DcMotorParams {
    fn validate(&self, p: &mut Vec<(String, String)>) {
        require_positive(p, "resistance_ohm", self.resistance_ohm);
        require_positive(p, "inductance_h", self.inductance_h);
        require_positive(
            p,
            "torque_constant_n_m_per_a",
            self.torque_constant_n_m_per_a,
        );
        require_positive(p, "back_emf_v_s_per_rad", self.back_emf_v_s_per_rad);
        require_positive(p, "rotor_inertia_kg_m2", self.rotor_inertia_kg_m2);
        require_non_negative(p, "viscous_n_m_s_per_rad", self.viscous_n_m_s_per_rad);
        require_non_negative(p, "coulomb_positive_n_m", self.coulomb_positive_n_m);
        require_non_negative(p, "coulomb_negative_n_m", self.coulomb_negative_n_m);
        require_positive(p, "max_current_a", self.max_current_a);
    }
}

impl DcMotorParams {
    /// Electrical time constant L/R, s.
    pub fn electrical_time_constant_s(&self) -> f64 {
        self.inductance_h / self.resistance_ohm
    }

    /// Friction torque opposing motion at `speed_rad_s`, N·m, with the Coulomb part
    /// regularised linearly below `stiction_band_rad_s` so that the stiff sign function
    /// does not chatter at zero speed under a fixed-step integrator.
    pub fn friction_torque_n_m(&self, speed_rad_s: f64, stiction_band_rad_s: f64) -> f64 {
        let coulomb = if speed_rad_s >= 0.0 {
            self.coulomb_positive_n_m
        } else {
            self.coulomb_negative_n_m
        };
        let ramp = if stiction_band_rad_s > 0.0 {
            (speed_rad_s / stiction_band_rad_s).clamp(-1.0, 1.0)
        } else {
            speed_rad_s.signum()
        };
        self.viscous_n_m_s_per_rad * speed_rad_s + coulomb * ramp
    }
}

/// The armature circuit of one motor: its state is the current.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Armature {
    params: DcMotorParams,
    current_a: f64,
    // Terminals disconnected (bridge off): no current can flow.
    open_circuit: bool,
    // e^(−h R/L) for the last step size, cached: the step size rarely changes.
    decay_step_s: f64,
    decay: f64,
}

/// What one armature step saw.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ArmatureStep {
    /// Terminal voltage actually applied after clipping to the supply, V.
    pub applied_v: f64,
    /// The request exceeded the supply.
    pub voltage_clipped: bool,
    /// The current ended the step above the motor's continuous limit.
    pub over_current: bool,
}

impl Armature {
    /// A motor at rest with no current.
    pub fn new(params: DcMotorParams) -> Self {
        Armature {
            params,
            current_a: 0.0,
            open_circuit: false,
            decay_step_s: f64::NAN,
            decay: 0.0,
        }
    }

    /// The data sheet.
    pub fn params(&self) -> &DcMotorParams {
        &self.params
    }

    /// Armature current, A.
    pub fn current_a(&self) -> f64 {
        self.current_a
    }

    /// Magnetic torque on the rotor, N·m.
    pub fn torque_n_m(&self) -> f64 {
        self.params.torque_constant_n_m_per_a * self.current_a
    }

    /// Energy in the winding's field, J.
    pub fn magnetic_energy_j(&self) -> f64 {
        0.5 * self.params.inductance_h * self.current_a * self.current_a
    }

    /// Advance the current by `dt_s` with `terminal_v` applied (clipped to ±`supply_v`)
    /// and the shaft turning at `speed_rad_s`, exactly for a held speed.
    pub fn step(
        &mut self,
        terminal_v: f64,
        supply_v: f64,
        speed_rad_s: f64,
        dt_s: f64,
    ) -> ArmatureStep {
        let p = &self.params;
        if self.open_circuit {
            // Floating terminals show the back-EMF; the winding carries nothing (the
            // bridge's body diodes would conduct only above the supply, ignored here).
            self.current_a = 0.0;
            return ArmatureStep {
                applied_v: p.back_emf_v_s_per_rad * speed_rad_s,
                voltage_clipped: false,
                over_current: false,
            };
        }
        let v_req = if terminal_v.is_nan() { 0.0 } else { terminal_v };
        let applied_v = v_req.clamp(-supply_v, supply_v);
        if dt_s != self.decay_step_s {
            self.decay = crate::math::exp(-dt_s * p.resistance_ohm / p.inductance_h);
            self.decay_step_s = dt_s;
        }
        let steady_a = (applied_v - p.back_emf_v_s_per_rad * speed_rad_s) / p.resistance_ohm;
        self.current_a =
            crate::math::flush_subnormal(steady_a + (self.current_a - steady_a) * self.decay);
        ArmatureStep {
            applied_v,
            voltage_clipped: applied_v != v_req,
            over_current: self.current_a.abs() > p.max_current_a,
        }
    }

    /// Disconnect (true) or reconnect the terminals. A drive with its bridge off leaves the
    /// motor open: no current, so no torque and no back-EMF braking. A bridge that is on
    /// with zero duty shorts the winding instead, which brakes.
    pub fn set_open_circuit(&mut self, open: bool) {
        self.open_circuit = open;
        if open {
            self.current_a = 0.0;
        }
    }

    /// Whether the terminals are disconnected.
    pub fn is_open_circuit(&self) -> bool {
        self.open_circuit
    }

    /// Set the current directly (tests, initial conditions).
    pub fn set_current_a(&mut self, current_a: f64) {
        self.current_a = current_a;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Stewart leg motor, docs/design.md §3 (Table III with the unit fixes).
    fn stewart_motor() -> DcMotorParams {
        DcMotorParams {
            resistance_ohm: 3.6,
            inductance_h: 0.22e-3,
            torque_constant_n_m_per_a: 0.0117,
            back_emf_v_s_per_rad: 0.011746,
            rotor_inertia_kg_m2: 1.85e-7,
            viscous_n_m_s_per_rad: 0.0,
            coulomb_positive_n_m: 0.0,
            coulomb_negative_n_m: 0.0,
            max_current_a: 3.4,
        }
    }

    #[test]
    fn exact_step_matches_the_closed_form_at_any_step_size() {
        let p = stewart_motor();
        for &h in &[10e-6, 100e-6, 1e-3] {
            let mut a = Armature::new(p);
            let st = a.step(12.0, 24.0, 100.0, h);
            let i_inf = (12.0 - p.back_emf_v_s_per_rad * 100.0) / p.resistance_ohm;
            let want = i_inf * (1.0 - crate::math::exp(-h / p.electrical_time_constant_s()));
            assert!((a.current_a() - want).abs() < 1e-12, "h={h}");
            assert!(!st.voltage_clipped);
        }
    }

    #[test]
    fn steps_compose_like_one_long_step() {
        // Exactness: ten 10 µs steps equal one 100 µs step for a held speed.
        let mut a = Armature::new(stewart_motor());
        let mut b = a;
        for _ in 0..10 {
            a.step(5.0, 24.0, -50.0, 10e-6);
        }
        b.step(5.0, 24.0, -50.0, 100e-6);
        assert!((a.current_a() - b.current_a()).abs() < 1e-12);
    }

    #[test]
    fn supply_clips_and_says_so() {
        let mut a = Armature::new(stewart_motor());
        let st = a.step(40.0, 24.0, 0.0, 1.0);
        assert!(st.voltage_clipped);
        assert_eq!(st.applied_v, 24.0);
        // Stalled motor at 24 V: 6.67 A, above the 3.4 A limit.
        assert!((a.current_a() - 24.0 / 3.6).abs() < 1e-9);
        assert!(st.over_current);
    }

    #[test]
    fn open_terminals_carry_no_current_and_do_not_brake() {
        let mut a = Armature::new(stewart_motor());
        a.set_current_a(1.0);
        a.set_open_circuit(true);
        let st = a.step(24.0, 24.0, 500.0, 1e-4);
        assert_eq!(a.current_a(), 0.0);
        assert_eq!(a.torque_n_m(), 0.0);
        assert!((st.applied_v - 0.011746 * 500.0).abs() < 1e-12);
        // Shorted (connected, 0 V) at speed: a braking current flows.
        a.set_open_circuit(false);
        a.step(0.0, 24.0, 500.0, 1e-3);
        assert!(a.current_a() < -1.0);
    }

    #[test]
    fn electrical_time_constant_is_61_us() {
        let tau = stewart_motor().electrical_time_constant_s();
        assert!((tau - 61.1e-6).abs() < 0.1e-6, "{tau}");
    }

    #[test]
    fn friction_opposes_motion_and_is_continuous_at_zero() {
        let p = DcMotorParams {
            viscous_n_m_s_per_rad: 1e-3,
            coulomb_positive_n_m: 0.4,
            coulomb_negative_n_m: 0.43,
            ..stewart_motor()
        };
        assert_eq!(p.friction_torque_n_m(0.0, 0.01), 0.0);
        assert!(p.friction_torque_n_m(1.0, 0.01) > 0.4);
        assert!(p.friction_torque_n_m(-1.0, 0.01) < -0.43);
        assert!(p.friction_torque_n_m(0.005, 0.01).abs() < 0.21);
    }
}
