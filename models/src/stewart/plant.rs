//! The leader as a simulated plant: rigid-body mechanics with end stops ([`LeaderMechanics`])
//! and six exact-RL armatures ([`LeaderPlant`], implementing [`crate::plant::Plant`]).
//!
//! Integration: the armature currents are stepped exactly for the step's held motor speed
//! (see [`crate::motor`]); the mechanics uses, by default, semi-implicit (symplectic) Euler
//! in pose coordinates, `q̇ += h·q̈(q, q̇)`, then `q += h·q̇`, or classical RK4
//! ([`Integrator`]) with the motor torques held over the step. The pose is the state; leg lengths and
//! motor angles follow from it through the rigid transmission.
//!
//! **Brakes** ([`Plant::set_brake`]) lock legs at their length. With all six locked the
//! platform is held (the legs determine the pose). With some locked, each step is
//! integrated free and then projected back onto the constraint, M-weighted as an
//! impulse would act: the pose is corrected so that the locked legs regain their
//! lengths (one Newton step, `Δq = M⁻¹J_Lᵀ (J_L M⁻¹ J_Lᵀ)⁻¹ (ℓ*_L − ℓ_L)`), and the pose
//! rate loses its component along the locked legs the same way. Engaging a moving leg
//! is therefore an inelastic stop.

use nalgebra::{Cholesky, Matrix6, Vector6};

use super::dynamics::LeaderDynamics;
use super::geometry::{twist_from_pose_rate, Pose, PoseRate, Twist};
use super::kinematics::{Legs, Stroke};
use super::params::LeaderRig;
use crate::motor::Armature;
use crate::plant::{Plant, StepReport};

/// How [`LeaderMechanics::step`] integrates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Integrator {
    /// Semi-implicit (symplectic) Euler: one dynamics evaluation; energy error O(h).
    #[default]
    SymplecticEuler,
    /// Classical Runge–Kutta: four evaluations; energy error O(h⁴).
    RungeKutta4,
}

/// Platform mechanics: state (pose, pose rate), dynamics and the legs' end stops.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LeaderMechanics {
    dynamics: LeaderDynamics,
    stroke: Stroke,
    stop_stiffness_n_per_m: f64,
    stop_damping_n_s_per_m: f64,
    pose: Pose,
    rate: PoseRate,
    legs: Legs,
    leg_rates_m_s: Vector6<f64>,
    integrator: Integrator,
    // Bit i: leg i's brake is engaged, holding it at `locked_lengths_m[i]`.
    locked: u8,
    locked_lengths_m: Vector6<f64>,
}

/// All six legs.
const ALL_LEGS: u8 = 0x3F;

impl LeaderMechanics {
    /// At rest in the neutral pose.
    pub fn new(rig: &LeaderRig) -> Self {
        let dynamics = LeaderDynamics::new(rig);
        let pose = Pose::zeros();
        LeaderMechanics {
            dynamics,
            stroke: Stroke::new(&rig.actuator),
            stop_stiffness_n_per_m: rig.actuator.stop_stiffness_n_per_m,
            stop_damping_n_s_per_m: rig.actuator.stop_damping_n_s_per_m,
            pose,
            rate: PoseRate::zeros(),
            legs: Legs::new(dynamics.geometry(), &pose),
            leg_rates_m_s: Vector6::zeros(),
            integrator: Integrator::default(),
            locked: 0,
            locked_lengths_m: Vector6::zeros(),
        }
    }

    /// Engage (true) or release leg `i`'s brake; an engaged brake holds the leg at the
    /// length it has now.
    pub fn set_brake(&mut self, i: usize, engaged: bool) {
        if i >= 6 {
            return;
        }
        if engaged {
            if self.locked & (1 << i) == 0 {
                self.locked_lengths_m[i] = self.legs.lengths_m[i];
            }
            self.locked |= 1 << i;
        } else {
            self.locked &= !(1 << i);
        }
    }

    /// Bitmask of legs whose brake is engaged.
    pub fn brakes(&self) -> u8 {
        self.locked
    }

    /// The inertial model.
    pub fn dynamics(&self) -> &LeaderDynamics {
        &self.dynamics
    }

    /// The legs' stroke (end stops).
    pub fn stroke(&self) -> &Stroke {
        &self.stroke
    }

    /// Pose relative to neutral.
    pub fn pose(&self) -> &Pose {
        &self.pose
    }

    /// Pose rate (Euler-angle rates for the angles).
    pub fn pose_rate(&self) -> &PoseRate {
        &self.rate
    }

    /// Twist `[v, ω]` in the base frame.
    pub fn twist(&self) -> Twist {
        twist_from_pose_rate(&self.pose, &self.rate)
    }

    /// Inverse kinematics at the current pose.
    pub fn legs(&self) -> &Legs {
        &self.legs
    }

    /// Leg speeds, m/s.
    pub fn leg_rates_m_s(&self) -> &Vector6<f64> {
        &self.leg_rates_m_s
    }

    /// Place the platform (initial conditions, tests).
    pub fn set_state(&mut self, pose: Pose, rate: PoseRate) {
        self.pose = pose;
        self.rate = rate;
        self.refresh();
        // Braked legs hold where the new pose puts them.
        for i in (0..6).filter(|i| self.locked & (1 << i) != 0) {
            self.locked_lengths_m[i] = self.legs.lengths_m[i];
        }
    }

    /// Project the state onto the locked legs' constraint (see the module doc).
    fn hold_locked_legs(&mut self) {
        let locked = self.locked;
        let Some(w) = Cholesky::new(self.dynamics.mass_matrix(&self.pose)).map(|c| c.inverse())
        else {
            return; // not reachable for a finite pose inside the stroke
        };
        // λ = (J_L W J_Lᵀ)⁻¹ r_L, as a 6×6 system with the free rows replaced by identity.
        let correction = |j: &Matrix6<f64>, target: &Vector6<f64>| -> Option<Vector6<f64>> {
            let mut s = j * w * j.transpose();
            let mut r = *target;
            for i in (0..6).filter(|i| locked & (1 << i) == 0) {
                s.row_mut(i).fill(0.0);
                s.column_mut(i).fill(0.0);
                s[(i, i)] = 1.0;
                r[i] = 0.0;
            }
            let lambda = Cholesky::new(s)?.solve(&r);
            Some(w * j.transpose() * lambda)
        };
        let j = self.legs.pose_jacobian(&self.pose);
        if let Some(dq) = correction(&j, &(self.locked_lengths_m - self.legs.lengths_m)) {
            self.pose += dq;
            self.refresh();
        }
        let j = self.legs.pose_jacobian(&self.pose);
        if let Some(dv) = correction(&j, &(-self.leg_rates_m_s)) {
            self.rate += dv;
            self.refresh();
        }
    }

    fn refresh(&mut self) {
        self.legs = Legs::new(self.dynamics.geometry(), &self.pose);
        self.leg_rates_m_s = self.legs.leg_rates(&self.pose, &self.rate);
    }

    /// End-stop force on each leg (N, positive lengthening) and the bitmask of engaged stops.
    /// A stop is a one-sided spring–damper beyond the stroke that only pushes back.
    pub fn stop_forces_n(&self) -> (Vector6<f64>, u8) {
        self.stops(&self.legs.lengths_m, &self.leg_rates_m_s)
    }

    fn stops(&self, lengths_m: &Vector6<f64>, rates_m_s: &Vector6<f64>) -> (Vector6<f64>, u8) {
        let mut f = Vector6::zeros();
        let mut mask = 0u8;
        let (k, c) = (self.stop_stiffness_n_per_m, self.stop_damping_n_s_per_m);
        for i in 0..6 {
            let (l, ld) = (lengths_m[i], rates_m_s[i]);
            if l < self.stroke.min_length_m {
                f[i] = (k * (self.stroke.min_length_m - l) - c * ld).max(0.0);
                mask |= 1 << i;
            } else if l > self.stroke.max_length_m {
                f[i] = (-k * (l - self.stroke.max_length_m) - c * ld).min(0.0);
                mask |= 1 << i;
            }
        }
        (f, mask)
    }

    /// Energy stored in engaged end stops, J.
    pub fn stop_energy_j(&self) -> f64 {
        let mut e = 0.0;
        for l in self.legs.lengths_m.iter() {
            let d = if *l < self.stroke.min_length_m {
                self.stroke.min_length_m - l
            } else if *l > self.stroke.max_length_m {
                l - self.stroke.max_length_m
            } else {
                0.0
            };
            e += 0.5 * self.stop_stiffness_n_per_m * d * d;
        }
        e
    }

    /// The integration scheme.
    pub fn integrator(&self) -> Integrator {
        self.integrator
    }

    /// Choose the integration scheme.
    pub fn set_integrator(&mut self, integrator: Integrator) {
        self.integrator = integrator;
    }

    /// q̈ with actuator and end-stop forces. The forward dynamics cannot fail for a finite
    /// state inside the stroke (the mass matrix is positive definite, |θ| stays far from
    /// 90°); should it fail on a non-finite input, the platform holds its velocity.
    fn acceleration(
        &self,
        legs: &Legs,
        pose: &Pose,
        rate: &PoseRate,
        actuator_forces_n: &Vector6<f64>,
    ) -> PoseRate {
        // The leg rates only matter to a leg beyond its stroke: mostly none is.
        let beyond = legs
            .lengths_m
            .iter()
            .any(|l| *l < self.stroke.min_length_m || *l > self.stroke.max_length_m);
        let stop = if beyond {
            self.stops(&legs.lengths_m, &legs.leg_rates(pose, rate)).0
        } else {
            Vector6::zeros()
        };
        self.dynamics
            .forward_with_legs(legs, pose, rate, &(actuator_forces_n + stop))
            .unwrap_or_else(|_| PoseRate::zeros())
    }

    /// Advance by `dt_s` with these actuator forces (N, at the legs, positive lengthening;
    /// end-stop forces are added here), held over the step. Returns the end stops engaged
    /// after the step.
    pub fn step(&mut self, actuator_forces_n: &Vector6<f64>, dt_s: f64) -> u8 {
        if self.locked == ALL_LEGS {
            // Six locked legs fix the platform: nothing moves.
            self.rate = PoseRate::zeros();
            self.refresh();
            return self.stop_forces_n().1;
        }
        let f = actuator_forces_n;
        match self.integrator {
            Integrator::SymplecticEuler => {
                let accel = self.acceleration(&self.legs, &self.pose, &self.rate, f);
                self.rate += accel * dt_s;
                self.pose += self.rate * dt_s;
            }
            Integrator::RungeKutta4 => {
                let geo = *self.dynamics.geometry();
                let (q0, v0) = (self.pose, self.rate);
                let a1 = self.acceleration(&self.legs, &q0, &v0, f);
                let (q2, v2) = (q0 + v0 * (0.5 * dt_s), v0 + a1 * (0.5 * dt_s));
                let a2 = self.acceleration(&Legs::new(&geo, &q2), &q2, &v2, f);
                let (q3, v3) = (q0 + v2 * (0.5 * dt_s), v0 + a2 * (0.5 * dt_s));
                let a3 = self.acceleration(&Legs::new(&geo, &q3), &q3, &v3, f);
                let (q4, v4) = (q0 + v3 * dt_s, v0 + a3 * dt_s);
                let a4 = self.acceleration(&Legs::new(&geo, &q4), &q4, &v4, f);
                self.pose = q0 + (v0 + (v2 + v3) * 2.0 + v4) * (dt_s / 6.0);
                self.rate = v0 + (a1 + (a2 + a3) * 2.0 + a4) * (dt_s / 6.0);
            }
        }
        self.rate.apply(|v| *v = crate::math::flush_subnormal(*v));
        self.refresh();
        if self.locked != 0 {
            self.hold_locked_legs();
        }
        self.stop_forces_n().1
    }

    /// Kinetic + gravitational + end-stop energy, J.
    pub fn energy_j(&self) -> f64 {
        self.dynamics.energy_j(&self.pose, &self.rate) + self.stop_energy_j()
    }
}

/// The Stewart-platform leader with its six motors: the plant the simulated drives see.
#[derive(Clone, Debug, PartialEq)]
pub struct LeaderPlant {
    mechanics: LeaderMechanics,
    armatures: [Armature; 6],
    supply_v: f64,
    stiction_band_rad_s: f64,
    neutral_lengths_m: Vector6<f64>,
    motor_rad_per_leg_m: f64,
    time_s: f64,
}

impl LeaderPlant {
    /// At rest in the neutral pose with no current.
    pub fn new(rig: &LeaderRig) -> Self {
        let mechanics = LeaderMechanics::new(rig);
        LeaderPlant {
            neutral_lengths_m: mechanics.legs().lengths_m,
            motor_rad_per_leg_m: mechanics.dynamics().motor_rad_per_leg_m(),
            mechanics,
            armatures: [Armature::new(rig.motor); 6],
            supply_v: rig.supply_v,
            stiction_band_rad_s: rig.actuator.friction_stiction_band_rad_s,
            time_s: 0.0,
        }
    }

    /// The mechanics (pose, legs, dynamics).
    pub fn mechanics(&self) -> &LeaderMechanics {
        &self.mechanics
    }

    /// Place the platform (initial conditions); currents are left as they are.
    pub fn set_state(&mut self, pose: Pose, rate: PoseRate) {
        self.mechanics.set_state(pose, rate);
    }

    /// Choose the mechanics' integration scheme (default semi-implicit Euler).
    pub fn set_integrator(&mut self, integrator: Integrator) {
        self.mechanics.set_integrator(integrator);
    }

    /// The six armatures.
    pub fn armatures(&self) -> &[Armature; 6] {
        &self.armatures
    }

    /// Set one armature current (initial conditions, tests).
    pub fn set_current_a(&mut self, i: usize, current_a: f64) {
        if let Some(a) = self.armatures.get_mut(i) {
            a.set_current_a(current_a);
        }
    }

    /// Supply voltage, V.
    pub fn supply_v(&self) -> f64 {
        self.supply_v
    }

    /// Leg lengths at the neutral pose (the zero of the motor angles), m.
    pub fn neutral_lengths_m(&self) -> &Vector6<f64> {
        &self.neutral_lengths_m
    }
}

impl Plant for LeaderPlant {
    fn set_open_circuit(&mut self, i: usize, open: bool) {
        if let Some(a) = self.armatures.get_mut(i) {
            a.set_open_circuit(open);
        }
    }

    fn set_brake(&mut self, i: usize, engaged: bool) {
        self.mechanics.set_brake(i, engaged);
    }

    fn brake_engaged(&self, i: usize) -> bool {
        i < 6 && self.mechanics.brakes() & (1 << i) != 0
    }

    fn step(&mut self, terminal_voltage_v: &[f64; 6], dt_s: f64) -> StepReport {
        let mut report = StepReport::default();
        let mut forces = Vector6::zeros();
        let k = self.motor_rad_per_leg_m;
        for (i, arm) in self.armatures.iter_mut().enumerate() {
            let speed = k * self.mechanics.leg_rates_m_s[i];
            let st = arm.step(terminal_voltage_v[i], self.supply_v, speed, dt_s);
            if st.voltage_clipped {
                report.voltage_clipped |= 1 << i;
            }
            let friction = arm
                .params()
                .friction_torque_n_m(speed, self.stiction_band_rad_s);
            forces[i] = k * (arm.torque_n_m() - friction);
        }
        report.at_hard_stop = self.mechanics.step(&forces, dt_s);
        self.time_s += dt_s;
        report
    }

    fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Zero at the neutral pose; positive turning lengthens the leg.
    fn motor_angle_rad(&self, i: usize) -> f64 {
        match (
            self.mechanics.legs.lengths_m.get(i),
            self.neutral_lengths_m.get(i),
        ) {
            (Some(l), Some(l0)) => self.motor_rad_per_leg_m * (l - l0),
            _ => f64::NAN,
        }
    }

    fn motor_speed_rad_s(&self, i: usize) -> f64 {
        self.mechanics
            .leg_rates_m_s
            .get(i)
            .map_or(f64::NAN, |v| self.motor_rad_per_leg_m * v)
    }

    fn current_a(&self, i: usize) -> f64 {
        self.armatures.get(i).map_or(f64::NAN, Armature::current_a)
    }

    fn axis_position(&self, i: usize) -> f64 {
        self.mechanics
            .legs
            .lengths_m
            .get(i)
            .copied()
            .unwrap_or(f64::NAN)
    }

    fn axis_velocity(&self, i: usize) -> f64 {
        self.mechanics
            .leg_rates_m_s
            .get(i)
            .copied()
            .unwrap_or(f64::NAN)
    }

    fn axis_per_motor_rad(&self, i: usize) -> f64 {
        if i < 6 {
            1.0 / self.motor_rad_per_leg_m
        } else {
            f64::NAN
        }
    }

    fn energy_j(&self) -> f64 {
        self.mechanics.energy_j()
            + self
                .armatures
                .iter()
                .map(Armature::magnetic_energy_j)
                .sum::<f64>()
    }
}

#[cfg(test)]
mod brake_tests {
    use super::*;

    fn sag(plant: &mut LeaderPlant, seconds: f64) {
        for i in 0..6 {
            plant.set_open_circuit(i, true);
        }
        for _ in 0..(seconds / 1e-4).round() as usize {
            plant.step(&[0.0; 6], 1e-4);
        }
    }

    #[test]
    fn six_engaged_brakes_hold_the_platform_and_none_let_it_sag() {
        let rig = LeaderRig::paper();
        let mut held = LeaderPlant::new(&rig);
        for i in 0..6 {
            held.set_brake(i, true);
        }
        let legs0 = held.mechanics().legs().lengths_m;
        sag(&mut held, 0.3);
        assert_eq!(held.mechanics().legs().lengths_m, legs0);

        let mut free = LeaderPlant::new(&rig);
        sag(&mut free, 0.3);
        let moved = (free.mechanics().legs().lengths_m - legs0).amax();
        assert!(moved > 1e-5, "back-drivable legs sag: {moved} m");
    }

    #[test]
    fn locked_legs_keep_their_length_while_the_free_ones_move() {
        let rig = LeaderRig::paper();
        let mut p = LeaderPlant::new(&rig);
        let legs0 = p.mechanics().legs().lengths_m;
        for i in 0..3 {
            p.set_brake(i, true);
        }
        assert!(p.brake_engaged(2) && !p.brake_engaged(3));
        sag(&mut p, 0.3);
        let legs = p.mechanics().legs().lengths_m;
        for i in 0..3 {
            assert!(
                (legs[i] - legs0[i]).abs() < 1e-9,
                "leg {i}: {}",
                legs[i] - legs0[i]
            );
            assert!(p.motor_speed_rad_s(i).abs() < 1e-6, "leg {i} at rest");
        }
        let free = (3..6)
            .map(|i| (legs[i] - legs0[i]).abs())
            .fold(0.0, f64::max);
        assert!(free > 1e-6, "free legs move: {free} m");
    }
}
