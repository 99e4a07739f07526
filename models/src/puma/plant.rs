//! The simulated PUMA 560 follower: six DC motors driving the rigid arm through gears,
//! with hard stops at the joint limits.
//!
//! **Per step** (terminal voltages held over `h`):
//! 1. each armature is stepped exactly for the held motor speed `ω_m = G q̇`
//!    ([`Armature::step`]); the joint feels `τ_m = G Kt i`;
//! 2. motor friction (viscous + regularised Coulomb, [`DcMotorParams::friction_torque_n_m`])
//!    is reflected to the joint as `τ_f = G T_f(G q̇)`;
//! 3. mechanics by **semi-implicit (symplectic) Euler**:
//!    `(M + h D) Δq̇ = h (τ_m − τ_f − C q̇ − g)`, `q̇ ← q̇ + Δq̇`, `q ← q + h q̇`,
//!    where `D = ∂τ_f/∂q̇` (diagonal) makes the friction *linearly implicit*.
//!
//! **Why this integrator at 100 µs.** The arm's own dynamics are slow: with the rotors
//! reflected, the stiffest mechanical rate is the back-EMF damping `G² Kt Ke / (R M_ii)`,
//! about 30 s⁻¹ (joints 1–3) and 90 s⁻¹ (4–6), so `h·rate ≤ 0.01` and the explicit
//! coupling to the held current is stable and accurate; the electrical part (L/R = 3 ms and
//! 1 ms) is integrated exactly. Only the Coulomb ramp is stiff (`G² Tc / band` is ~10⁴
//! N·m·s/rad at joint 1 for a 0.1 rad/s band), and the implicit `h D` term keeps it stable
//! for any band. Semi-implicit Euler is first order but symplectic-like: its energy error
//! stays bounded instead of drifting (see `tests/puma_plant.rs` for the measured figure),
//! and it costs one dynamics evaluation (M, RNEA, Cholesky) per step, which is what keeps a
//! step near a microsecond. Smaller steps trade cost for accuracy linearly.
//!
//! **Hard stops** are inelastic: a joint that would leave its range is put back on the
//! stop and an impulse through the stop removes its outward velocity, with the other joints
//! reacting through M (`Δq̇ = −M⁻¹ E p`, which never adds kinetic energy). The step report
//! flags it in `at_hard_stop`.
//!
//! **Brakes** ([`Plant::set_brake`]) lock joints: a locked joint's rate is zero, so its
//! angle is held exactly. Engaging a moving joint is an inelastic stop (the same impulse
//! as a hard stop); while locked, its row and column of `M + h D` are replaced by the
//! identity with a zero right-hand side, which is the exact reduced system of the free
//! joints (`Δq̇_L = 0`), so the free joints move on with the locked ones as their base.

use nalgebra::{Cholesky, Matrix6, Vector6};

use crate::motor::Armature;
use crate::plant::{Plant, StepReport};

use super::dh::JointRange;
use super::dynamics::PumaDynamics;
use super::params::FollowerRig;

/// The state could not be set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StateError {
    /// Joint `joint` (0-based) at `angle_rad` lies outside its hard stops.
    OutsideStops {
        /// The joint.
        joint: usize,
        /// The requested angle, rad.
        angle_rad: f64,
    },
    /// A value was NaN or infinite.
    NotFinite,
}

impl core::fmt::Display for StateError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            StateError::OutsideStops { joint, angle_rad } => write!(
                f,
                "joint {} at {:.4} rad lies outside its hard stops",
                joint + 1,
                angle_rad
            ),
            StateError::NotFinite => write!(f, "joint state must be finite"),
        }
    }
}

impl std::error::Error for StateError {}

/// The PUMA 560 follower plant.
#[derive(Clone, Debug)]
pub struct FollowerPlant {
    dynamics: PumaDynamics,
    motors: [Armature; 6],
    gear: [f64; 6],
    ranges: [JointRange; 6],
    supply_v: f64,
    stiction_band_rad_s: f64,
    open_circuit: bool,
    // Bit i: joint i's holding brake is engaged (the joint is locked).
    brakes: u8,
    external_n_m: Vector6<f64>,
    q: Vector6<f64>,
    qd: Vector6<f64>,
    time_s: f64,
}

impl FollowerPlant {
    /// A plant at the rig's rest pose, at rest, with no current.
    pub fn new(rig: &FollowerRig) -> Self {
        FollowerPlant {
            dynamics: rig.dynamics(),
            motors: core::array::from_fn(|i| Armature::new(rig.joints[i].motor)),
            gear: core::array::from_fn(|i| rig.joints[i].gear_ratio),
            ranges: rig.chain().ranges,
            supply_v: rig.supply_v,
            stiction_band_rad_s: rig.stiction_band_motor_rad_s,
            open_circuit: false,
            brakes: 0,
            external_n_m: Vector6::zeros(),
            q: rig.rest_pose_rad(),
            qd: Vector6::zeros(),
            time_s: 0.0,
        }
    }

    /// Set the joint angles (rad) and rates (rad/s); currents are kept.
    pub fn set_state(&mut self, q: &Vector6<f64>, qd: &Vector6<f64>) -> Result<(), StateError> {
        if q.iter().chain(qd.iter()).any(|v| !v.is_finite()) {
            return Err(StateError::NotFinite);
        }
        for i in 0..6 {
            if !self.ranges[i].contains(q[i]) {
                return Err(StateError::OutsideStops {
                    joint: i,
                    angle_rad: q[i],
                });
            }
        }
        self.q = *q;
        self.qd = *qd;
        Ok(())
    }

    /// Disconnect (true) or connect the motor terminals. Open terminals carry no current:
    /// no torque and no back-EMF braking (a drive with its bridge off).
    pub fn set_open_circuit(&mut self, open: bool) {
        self.open_circuit = open;
        if open {
            for m in &mut self.motors {
                m.set_current_a(0.0);
            }
        }
    }

    /// An external torque at the joints (payload, contact, test springs), N·m, held
    /// until changed; it enters each step like the motor torque.
    pub fn set_external_torque_n_m(&mut self, tau: &Vector6<f64>) {
        self.external_n_m = *tau;
    }

    /// Joint angles, rad (standard frames).
    pub fn joint_angles(&self) -> &Vector6<f64> {
        &self.q
    }

    /// Joint rates, rad/s.
    pub fn joint_velocities(&self) -> &Vector6<f64> {
        &self.qd
    }

    /// The rigid-body model.
    pub fn dynamics(&self) -> &PumaDynamics {
        &self.dynamics
    }

    /// The six armatures.
    pub fn motors(&self) -> &[Armature; 6] {
        &self.motors
    }

    /// Bridge supply voltage, V.
    pub fn supply_v(&self) -> f64 {
        self.supply_v
    }

    fn apply_hard_stops(&mut self, m: &Matrix6<f64>) -> u8 {
        let mut at_stop = 0u8;
        let mut pushing = 0u8;
        for i in 0..6 {
            let r = self.ranges[i];
            if self.q[i] >= r.max_rad {
                self.q[i] = r.max_rad;
                at_stop |= 1 << i;
                if self.qd[i] > 0.0 {
                    pushing |= 1 << i;
                }
            } else if self.q[i] <= r.min_rad {
                self.q[i] = r.min_rad;
                at_stop |= 1 << i;
                if self.qd[i] < 0.0 {
                    pushing |= 1 << i;
                }
            }
        }
        if pushing != 0 {
            // Locked joints (at rest) stay part of the constraint set: the impulse on the
            // stopped joints must not set a braked joint moving.
            self.stop_impulse(m, pushing | self.brakes);
        }
        at_stop
    }

    /// Inelastic impact on the joints in `mask`: find the impulse p (on those joints only)
    /// with `(q̇ + M⁻¹ p)_S = 0`, i.e. `(M⁻¹)_SS p_S = −q̇_S`.
    fn stop_impulse(&mut self, m: &Matrix6<f64>, mask: u8) {
        let on = |i: usize| mask & (1 << i) != 0;
        let Some(chol) = Cholesky::new(*m) else {
            // Not reachable with a validated rig (M ≥ diag(G² Jm) > 0); fall back to a
            // plain velocity reset.
            for i in 0..6 {
                if on(i) {
                    self.qd[i] = 0.0;
                }
            }
            return;
        };
        let w = chol.inverse();
        let mut a = Matrix6::identity();
        let mut rhs = Vector6::zeros();
        for i in 0..6 {
            if on(i) {
                rhs[i] = -self.qd[i];
                for j in 0..6 {
                    if on(j) {
                        a[(i, j)] = w[(i, j)];
                    }
                }
            }
        }
        if let Some(c) = Cholesky::new(a) {
            let p = c.solve(&rhs);
            self.qd += w * p;
        }
        for i in 0..6 {
            if on(i) {
                self.qd[i] = 0.0; // exact, against round-off
            }
        }
    }
}

impl Plant for FollowerPlant {
    fn set_open_circuit(&mut self, i: usize, open: bool) {
        if let Some(m) = self.motors.get_mut(i) {
            m.set_open_circuit(open);
        }
    }

    fn set_brake(&mut self, i: usize, engaged: bool) {
        if i < 6 {
            if engaged {
                self.brakes |= 1 << i;
            } else {
                self.brakes &= !(1 << i);
            }
        }
    }

    fn brake_engaged(&self, i: usize) -> bool {
        i < 6 && self.brakes & (1 << i) != 0
    }

    fn step(&mut self, terminal_voltage_v: &[f64; 6], dt_s: f64) -> StepReport {
        let mut report = StepReport::default();
        if !(dt_s > 0.0 && dt_s.is_finite()) {
            return report;
        }
        let h = dt_s;
        let locked = self.brakes;
        let cfg = self.dynamics.configure(&self.q);
        let m = self.dynamics.mass_matrix_at(&cfg);
        if (0..6).any(|i| locked & (1 << i) != 0 && self.qd[i] != 0.0) {
            // A brake engaged on a moving joint: inelastic stop, the others react.
            self.stop_impulse(&m, locked);
        }
        let mut tau = Vector6::zeros();
        let mut damping = [0.0; 6];
        for i in 0..6 {
            let g = self.gear[i];
            let w_m = g * self.qd[i];
            if !self.open_circuit {
                let st = self.motors[i].step(terminal_voltage_v[i], self.supply_v, w_m, h);
                if st.voltage_clipped {
                    report.voltage_clipped |= 1 << i;
                }
            }
            let p = self.motors[i].params();
            let band = self.stiction_band_rad_s;
            let friction = p.friction_torque_n_m(w_m, band);
            // ∂T_f/∂ω_m of the law above: viscous plus the ramp's slope inside the band.
            let mut slope = p.viscous_n_m_s_per_rad;
            if w_m.abs() < band {
                let c = if w_m >= 0.0 {
                    p.coulomb_positive_n_m
                } else {
                    p.coulomb_negative_n_m
                };
                slope += c / band;
            }
            tau[i] = g * (self.motors[i].torque_n_m() - friction);
            damping[i] = g * g * slope;
        }
        let mut rhs = (tau + self.external_n_m - self.dynamics.bias_torque_at(&cfg, &self.qd)) * h;
        let mut a = m;
        for (i, d) in damping.iter().enumerate() {
            a[(i, i)] += h * d;
        }
        for i in (0..6).filter(|i| locked & (1 << i) != 0) {
            // Δq̇_i = 0: the reduced system of the free joints, exactly.
            a.row_mut(i).fill(0.0);
            a.column_mut(i).fill(0.0);
            a[(i, i)] = 1.0;
            rhs[i] = 0.0;
        }
        if let Some(dqd) = crate::spd6::solve_spd6(&a, &rhs) {
            self.qd += dqd;
            self.qd.apply(|v| *v = crate::math::flush_subnormal(*v));
        }
        self.q += self.qd * h;
        // Stops use M at the step's start configuration (the impact is instantaneous).
        report.at_hard_stop = self.apply_hard_stops(&m);
        self.time_s += h;
        report
    }

    fn time_s(&self) -> f64 {
        self.time_s
    }

    fn motor_angle_rad(&self, i: usize) -> f64 {
        if i < 6 {
            self.gear[i] * self.q[i]
        } else {
            f64::NAN
        }
    }

    fn motor_speed_rad_s(&self, i: usize) -> f64 {
        if i < 6 {
            self.gear[i] * self.qd[i]
        } else {
            f64::NAN
        }
    }

    fn current_a(&self, i: usize) -> f64 {
        self.motors.get(i).map_or(f64::NAN, |m| m.current_a())
    }

    fn axis_position(&self, i: usize) -> f64 {
        if i < 6 {
            self.q[i]
        } else {
            f64::NAN
        }
    }

    fn axis_velocity(&self, i: usize) -> f64 {
        if i < 6 {
            self.qd[i]
        } else {
            f64::NAN
        }
    }

    fn axis_per_motor_rad(&self, i: usize) -> f64 {
        if i < 6 {
            1.0 / self.gear[i]
        } else {
            f64::NAN
        }
    }

    fn energy_j(&self) -> f64 {
        let cfg = self.dynamics.configure(&self.q);
        let m = self.dynamics.mass_matrix_at(&cfg);
        let kinetic = 0.5 * self.qd.dot(&(m * self.qd));
        let magnetic: f64 = self.motors.iter().map(|m| m.magnetic_energy_j()).sum();
        kinetic + self.dynamics.potential_energy_at(&cfg) + magnetic
    }
}

#[cfg(test)]
mod brake_tests {
    use super::*;

    fn fall(plant: &mut FollowerPlant, seconds: f64) {
        for i in 0..6 {
            Plant::set_open_circuit(plant, i, true);
        }
        let steps = (seconds / 1e-4).round() as usize;
        for _ in 0..steps {
            plant.step(&[0.0; 6], 1e-4);
        }
    }

    #[test]
    fn engaged_brakes_hold_the_arm_against_gravity_and_released_ones_let_it_fall() {
        let rig = FollowerRig::standard();
        let mut held = FollowerPlant::new(&rig);
        for i in 0..6 {
            held.set_brake(i, true);
            assert!(held.brake_engaged(i));
        }
        let q0 = *held.joint_angles();
        fall(&mut held, 0.5);
        assert_eq!(*held.joint_angles(), q0, "locked joints do not move at all");
        assert_eq!(*held.joint_velocities(), Vector6::zeros());

        let mut free = FollowerPlant::new(&rig);
        fall(&mut free, 0.5);
        let sag = (free.joint_angles()[1] - q0[1]).abs();
        assert!(sag > 0.01, "unbraked shoulder falls: {sag} rad");
    }

    #[test]
    fn a_partly_braked_arm_moves_only_its_free_joints() {
        let rig = FollowerRig::standard();
        let mut p = FollowerPlant::new(&rig);
        let q0 = *p.joint_angles();
        p.set_brake(1, true); // shoulder locked, elbow free
        fall(&mut p, 0.3);
        assert_eq!(p.joint_angles()[1], q0[1]);
        assert!((p.joint_angles()[2] - q0[2]).abs() > 1e-3, "elbow falls");
        // Engaging the elbow's brake while it moves stops it at once.
        assert!(p.joint_velocities()[2].abs() > 0.0);
        p.set_brake(2, true);
        p.step(&[0.0; 6], 1e-4);
        assert_eq!(p.joint_velocities()[2], 0.0);
        let q2 = p.joint_angles()[2];
        fall(&mut p, 0.1);
        assert_eq!(p.joint_angles()[2], q2);
        // Released, it falls again.
        p.set_brake(2, false);
        fall(&mut p, 0.1);
        assert_ne!(p.joint_angles()[2], q2);
    }
}
