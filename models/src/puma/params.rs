//! The follower rig description: everything the PUMA 560 plant and the controller's
//! follower kinematics are built from, loadable from TOML (`rigs/follower.toml`).
//!
//! Geometry and inertias are in the **standard DH frames** (see [`super`]); angles in the
//! file are in degrees (`_deg` keys) and converted on use. A real rig is a new file.

use nalgebra::{Vector3, Vector6};
use serde::{Deserialize, Serialize};

use crate::config::{require_non_negative, require_positive, Validate};
use crate::motor::DcMotorParams;

use super::dh::{DhChain, DhLink, JointRange};
use super::dynamics::{InertiaWarning, LinkInertial, PumaDynamics};
use super::dynamics::{ARMSTRONG_GEAR_RATIOS, ARMSTRONG_ROTOR_INERTIA_KG_M2};

/// The PUMA 560 follower rig.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FollowerRig {
    /// Bridge supply voltage, V: terminal voltages are clipped to ±this.
    pub supply_v: f64,
    /// Gravitational acceleration along −z of the base frame, m/s².
    pub gravity_m_s2: f64,
    /// Motor speed below which Coulomb friction is ramped linearly (regularised sign),
    /// rad/s at the motor.
    pub stiction_band_motor_rad_s: f64,
    /// Task-space tool point beyond frame 6 along z₆, m (the paper's d₆).
    pub tool_offset_z_m: f64,
    /// Rest pose for teleoperation (initial state of the plant), standard-frame joint
    /// angles, degrees.
    pub rest_pose_deg: [f64; 6],
    /// Joints 1–6, base to wrist.
    pub joints: [JointDesc; 6],
}

/// One joint: its DH row, travel, transmission, link inertia and motor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointDesc {
    /// DH twist αᵢ, degrees.
    pub alpha_deg: f64,
    /// DH length aᵢ, m.
    pub a_m: f64,
    /// DH offset dᵢ, m.
    pub d_m: f64,
    /// Constant added to the joint angle in the DH transform, degrees.
    #[serde(default)]
    pub theta_offset_deg: f64,
    /// Lower hard stop, degrees.
    pub min_deg: f64,
    /// Upper hard stop, degrees.
    pub max_deg: f64,
    /// Motor turns per joint turn, signed: motor angle = gear_ratio · joint angle.
    pub gear_ratio: f64,
    /// Link mass, kg.
    pub mass_kg: f64,
    /// Centre of mass in the link frame, m.
    pub com_m: [f64; 3],
    /// Principal inertias about the centre of mass along the link axes (Ixx, Iyy, Izz),
    /// kg·m².
    pub inertia_kg_m2: [f64; 3],
    /// The joint's motor, quantities at the motor shaft.
    pub motor: DcMotorParams,
}

fn require_finite(p: &mut Vec<(String, String)>, key: &str, value: f64) {
    if !value.is_finite() {
        p.push((key.to_string(), format!("a finite number, found {value}")));
    }
}

impl Validate for JointDesc {
    fn validate(&self, p: &mut Vec<(String, String)>) {
        for (k, v) in [
            ("alpha_deg", self.alpha_deg),
            ("a_m", self.a_m),
            ("d_m", self.d_m),
            ("theta_offset_deg", self.theta_offset_deg),
            ("min_deg", self.min_deg),
            ("max_deg", self.max_deg),
        ] {
            require_finite(p, k, v);
        }
        if self.min_deg.is_finite() && self.max_deg.is_finite() && self.min_deg >= self.max_deg {
            p.push((
                "max_deg".to_string(),
                format!(
                    "a value above min_deg = {}, found {}",
                    self.min_deg, self.max_deg
                ),
            ));
        }
        if !(self.gear_ratio.is_finite() && self.gear_ratio != 0.0) {
            p.push((
                "gear_ratio".to_string(),
                format!("a finite non-zero ratio, found {}", self.gear_ratio),
            ));
        }
        require_non_negative(p, "mass_kg", self.mass_kg);
        for (i, c) in self.com_m.iter().enumerate() {
            require_finite(p, &format!("com_m[{i}]"), *c);
        }
        for (i, v) in self.inertia_kg_m2.iter().enumerate() {
            require_non_negative(p, &format!("inertia_kg_m2[{i}]"), *v);
        }
        let mut motor = Vec::new();
        self.motor.validate(&mut motor);
        p.extend(motor.into_iter().map(|(k, e)| (format!("motor.{k}"), e)));
    }
}

impl Validate for FollowerRig {
    fn validate(&self, p: &mut Vec<(String, String)>) {
        require_positive(p, "supply_v", self.supply_v);
        require_non_negative(p, "gravity_m_s2", self.gravity_m_s2);
        require_positive(
            p,
            "stiction_band_motor_rad_s",
            self.stiction_band_motor_rad_s,
        );
        require_non_negative(p, "tool_offset_z_m", self.tool_offset_z_m);
        for (i, j) in self.joints.iter().enumerate() {
            let mut sub = Vec::new();
            j.validate(&mut sub);
            p.extend(
                sub.into_iter()
                    .map(|(k, e)| (format!("joints[{i}].{k}"), e)),
            );
            let r = self.rest_pose_deg[i];
            if !(r >= j.min_deg && r <= j.max_deg) {
                p.push((
                    format!("rest_pose_deg[{i}]"),
                    format!("a value within [{}, {}], found {r}", j.min_deg, j.max_deg),
                ));
            }
        }
    }
}

/// Table I of the paper and the consensus motor data (see the rig file for sources).
fn puma_motor(joint: usize) -> DcMotorParams {
    // Coulomb friction at the motor, (positive speed, |negative speed|), N·m.
    const TC: [(f64, f64); 6] = [
        (0.395, 0.435),
        (0.126, 0.071),
        (0.132, 0.105),
        (11.2e-3, 16.9e-3),
        (9.26e-3, 14.5e-3),
        (3.96e-3, 10.5e-3),
    ];
    const B: [f64; 6] = [1.48e-3, 0.817e-3, 1.38e-3, 71.2e-6, 82.6e-6, 36.7e-6];
    let big = joint < 3;
    DcMotorParams {
        resistance_ohm: if big { 1.6 } else { 3.9 },
        inductance_h: if big { 4.8e-3 } else { 3.9e-3 },
        torque_constant_n_m_per_a: if big { 0.2611 } else { 0.0988 },
        back_emf_v_s_per_rad: if big { 0.19 } else { 0.12 },
        rotor_inertia_kg_m2: ARMSTRONG_ROTOR_INERTIA_KG_M2[joint],
        viscous_n_m_s_per_rad: B[joint],
        coulomb_positive_n_m: TC[joint].0,
        coulomb_negative_n_m: TC[joint].1,
        max_current_a: if big { 6.0 } else { 3.0 },
    }
}

impl FollowerRig {
    /// The built-in rig: standard-frame Armstrong model, Table I motors, 48 V supply,
    /// 56.5 mm tool, rest pose (0, 45, −150, 0, −60, 0)°. `rigs/follower.toml` holds the
    /// same numbers (a test keeps them equal).
    pub fn standard() -> Self {
        let chain = DhChain::standard();
        let dynamics = PumaDynamics::armstrong();
        let joints = core::array::from_fn(|i| {
            let l = &chain.links[i];
            let r = &chain.ranges[i];
            let li = &dynamics.links[i];
            JointDesc {
                alpha_deg: l.alpha_rad.to_degrees().round(),
                a_m: l.a_m,
                d_m: l.d_m,
                theta_offset_deg: 0.0,
                min_deg: r.min_rad.to_degrees().round(),
                max_deg: r.max_rad.to_degrees().round(),
                gear_ratio: ARMSTRONG_GEAR_RATIOS[i],
                mass_kg: li.mass_kg,
                com_m: li.com_m.into(),
                inertia_kg_m2: li.inertia_kg_m2.into(),
                motor: puma_motor(i),
            }
        });
        FollowerRig {
            supply_v: 48.0,
            gravity_m_s2: 9.81,
            stiction_band_motor_rad_s: 0.1,
            tool_offset_z_m: 0.0565,
            rest_pose_deg: [0.0, 45.0, -150.0, 0.0, -60.0, 0.0],
            joints,
        }
    }

    /// The plant's kinematic chain (standard frames, with the hard stops as ranges and
    /// no tool).
    pub fn chain(&self) -> DhChain {
        DhChain {
            links: core::array::from_fn(|i| {
                let j = &self.joints[i];
                DhLink::new(
                    j.alpha_deg.to_radians(),
                    j.a_m,
                    j.d_m,
                    j.theta_offset_deg.to_radians(),
                )
            }),
            ranges: core::array::from_fn(|i| {
                JointRange::from_deg(self.joints[i].min_deg, self.joints[i].max_deg)
            }),
            tool_z_m: 0.0,
        }
    }

    /// The chain for the controller's task space: the plant's chain with the tool point.
    pub fn task_chain(&self) -> DhChain {
        self.chain().with_tool(self.tool_offset_z_m)
    }

    /// Rigid-body model with reflected rotor inertia `G² Jm` per joint.
    pub fn dynamics(&self) -> PumaDynamics {
        PumaDynamics {
            chain: self.chain(),
            links: core::array::from_fn(|i| {
                let j = &self.joints[i];
                LinkInertial {
                    mass_kg: j.mass_kg,
                    com_m: Vector3::from(j.com_m),
                    inertia_kg_m2: Vector3::from(j.inertia_kg_m2),
                }
            }),
            rotor_reflected_kg_m2: core::array::from_fn(|i| {
                let j = &self.joints[i];
                j.gear_ratio * j.gear_ratio * j.motor.rotor_inertia_kg_m2
            }),
            gravity_m_s2: self.gravity_m_s2,
        }
    }

    /// The physical-consistency warnings of the link inertias (not errors).
    pub fn warnings(&self) -> Vec<InertiaWarning> {
        self.dynamics().physical_warnings()
    }

    /// Rest pose, rad.
    pub fn rest_pose_rad(&self) -> Vector6<f64> {
        Vector6::from_fn(|i, _| self.rest_pose_deg[i].to_radians())
    }

    /// No-load joint speed the supply allows, `V / (Ke |G|)`, rad/s per joint.
    pub fn no_load_joint_speed_rad_s(&self) -> [f64; 6] {
        core::array::from_fn(|i| {
            let j = &self.joints[i];
            self.supply_v / (j.motor.back_emf_v_s_per_rad * j.gear_ratio.abs())
        })
    }

    /// Joint torque at the motors' current limit, `|G| Kt I_max`, N·m per joint.
    pub fn max_joint_torque_n_m(&self) -> [f64; 6] {
        core::array::from_fn(|i| {
            let m = &self.joints[i].motor;
            self.joints[i].gear_ratio.abs() * m.torque_constant_n_m_per_a * m.max_current_a
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_built_in_rig_is_valid_and_rebuilds_the_armstrong_model() {
        let rig = FollowerRig::standard();
        let mut p = Vec::new();
        rig.validate(&mut p);
        assert!(p.is_empty(), "{p:?}");
        let d = rig.dynamics();
        let a = PumaDynamics::armstrong();
        assert_eq!(d.links, a.links);
        for i in 0..6 {
            assert!((d.rotor_reflected_kg_m2[i] - a.rotor_reflected_kg_m2[i]).abs() < 1e-15);
            assert!((d.chain.links[i].alpha_rad - a.chain.links[i].alpha_rad).abs() < 1e-15);
            assert!((d.chain.ranges[i].min_rad - a.chain.ranges[i].min_rad).abs() < 1e-15);
        }
    }

    #[test]
    fn nested_keys_are_named_in_problems() {
        let mut rig = FollowerRig::standard();
        rig.joints[3].motor.resistance_ohm = -1.0;
        rig.joints[1].max_deg = -90.0;
        let mut p = Vec::new();
        rig.validate(&mut p);
        let keys: Vec<&str> = p.iter().map(|(k, _)| k.as_str()).collect();
        assert!(keys.contains(&"joints[3].motor.resistance_ohm"), "{keys:?}");
        assert!(keys.contains(&"joints[1].max_deg"), "{keys:?}");
        assert!(keys.contains(&"rest_pose_deg[1]"), "{keys:?}");
    }
}
