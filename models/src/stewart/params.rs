//! The leader's rig description: serde types with units in every key, loaded from
//! `rigs/leader.toml` (paper Tables II and III with the unit fixes of docs/design.md §3).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::config::{from_toml_str, require_non_negative, require_positive, ConfigError, Validate};
use crate::motor::DcMotorParams;

/// The committed rig file, compiled in so that [`LeaderRig::paper`] needs no file system.
const PAPER_RIG_TOML: &str = include_str!("../../../rigs/leader.toml");

/// Everything that describes one Stewart-platform leader.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeaderRig {
    /// Gravitational acceleration, along −z of the base frame, m/s².
    pub gravity_m_s2: f64,
    /// Bridge supply voltage; terminal voltages are clipped to ±this, V.
    pub supply_v: f64,
    /// Joint layout and neutral pose.
    pub geometry: GeometryParams,
    /// The moving platform as a rigid body.
    pub platform: PlatformParams,
    /// One leg: its two parts, transmission and stroke.
    pub actuator: ActuatorParams,
    /// Task-space limits of the paper (Section V), relative to the neutral pose.
    pub workspace: WorkspaceParams,
    /// Leg motor data sheet (Table III), the same for all six legs.
    pub motor: DcMotorParams,
}

/// Joint layout (Table II). Base pairs are centred at `base_pair_azimuth_deg` + 0°, 120°,
/// 240°; platform pairs halfway between, at +60°, 180°, 300°.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeometryParams {
    /// Radius of the platform (upper) joint circle, m.
    pub platform_joint_radius_m: f64,
    /// Radius of the base (lower) joint circle, m.
    pub base_joint_radius_m: f64,
    /// Angle between the two joints of a platform pair, deg.
    pub platform_pair_spacing_deg: f64,
    /// Angle between the two joints of a base pair, deg.
    pub base_pair_spacing_deg: f64,
    /// Height of the platform joint plane above the base joint plane at the neutral pose, m.
    pub neutral_height_m: f64,
    /// Azimuth of the first base pair's centre from the base x axis, deg.
    #[serde(default)]
    pub base_pair_azimuth_deg: f64,
}

/// The moving platform. Its centre of mass is the centre of the platform joint circle (the
/// origin of the platform frame); its principal axes are the platform frame's axes.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlatformParams {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Principal inertias about the centre of mass in the platform frame (x, y, z), kg·m².
    pub inertia_kg_m2: [f64; 3],
}

/// One leg (paper Section II-B): a rotating part (ball screw, hinged at the base) and an
/// actuating part (the nut tube, hinged at the platform), the belt and the screw.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorParams {
    /// Mass of the actuating (upper) part, kg.
    pub actuating_mass_kg: f64,
    /// Its inertia about its centre of mass, about an axis across the leg, kg·m².
    pub actuating_inertia_kg_m2: f64,
    /// Distance from the platform joint down the leg to its centre of mass, m.
    pub actuating_com_from_platform_joint_m: f64,
    /// Mass of the rotating (lower) part, kg.
    pub rotating_mass_kg: f64,
    /// Its inertia about its centre of mass, about an axis across the leg, kg·m².
    pub rotating_inertia_kg_m2: f64,
    /// Distance from the base joint up the leg to its centre of mass, m.
    pub rotating_com_from_base_joint_m: f64,
    /// Belt reduction γ: motor turns per screw turn.
    pub belt_reduction: f64,
    /// Ball-screw lead: leg travel per screw turn, m.
    pub screw_lead_m: f64,
    /// Shortest leg (joint centre to joint centre) before the end stop, m.
    pub min_length_m: f64,
    /// Longest leg before the end stop, m.
    pub max_length_m: f64,
    /// Stiffness of the end stops (a one-sided spring beyond the stroke), N/m.
    pub stop_stiffness_n_per_m: f64,
    /// Damping of the end stops while engaged, N·s/m.
    pub stop_damping_n_s_per_m: f64,
    /// Speed below which the motor's Coulomb friction is ramped linearly, rad/s.
    pub friction_stiction_band_rad_s: f64,
}

/// Task-space limits relative to the neutral pose (paper Section V), each ±.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkspaceParams {
    /// |x| limit, m.
    pub max_x_m: f64,
    /// |y| limit, m.
    pub max_y_m: f64,
    /// |z| limit, m.
    pub max_z_m: f64,
    /// |φ| (roll) limit, deg.
    pub max_roll_deg: f64,
    /// |θ| (pitch) limit, deg.
    pub max_pitch_deg: f64,
    /// |ψ| (yaw) limit, deg.
    pub max_yaw_deg: f64,
}

/// Run `validate` on a nested part and prefix its keys with `prefix.`.
fn nested(problems: &mut Vec<(String, String)>, prefix: &str, part: &dyn Validate) {
    let mut inner = Vec::new();
    part.validate(&mut inner);
    problems.extend(inner.into_iter().map(|(k, e)| (format!("{prefix}.{k}"), e)));
}

impl Validate for GeometryParams {
    fn validate(&self, p: &mut Vec<(String, String)>) {
        require_positive(p, "platform_joint_radius_m", self.platform_joint_radius_m);
        require_positive(p, "base_joint_radius_m", self.base_joint_radius_m);
        require_positive(p, "neutral_height_m", self.neutral_height_m);
        for (key, v) in [
            ("platform_pair_spacing_deg", self.platform_pair_spacing_deg),
            ("base_pair_spacing_deg", self.base_pair_spacing_deg),
        ] {
            // A pair must stay inside its 120° sector, or legs cross.
            if !(v.is_finite() && v > 0.0 && v < 120.0) {
                p.push((key.into(), format!("a value in (0, 120) deg, found {v}")));
            }
        }
        if !self.base_pair_azimuth_deg.is_finite() {
            p.push((
                "base_pair_azimuth_deg".into(),
                format!("a finite angle, found {}", self.base_pair_azimuth_deg),
            ));
        }
    }
}

impl Validate for PlatformParams {
    fn validate(&self, p: &mut Vec<(String, String)>) {
        require_positive(p, "mass_kg", self.mass_kg);
        let [a, b, c] = self.inertia_kg_m2;
        if !([a, b, c].iter().all(|v| v.is_finite() && *v > 0.0)) {
            p.push((
                "inertia_kg_m2".into(),
                format!("three finite values > 0, found {:?}", self.inertia_kg_m2),
            ));
        } else if a + b < c || b + c < a || a + c < b {
            p.push((
                "inertia_kg_m2".into(),
                format!(
                    "principal inertias obeying the triangle inequality, found {:?}",
                    self.inertia_kg_m2
                ),
            ));
        }
    }
}

impl Validate for ActuatorParams {
    fn validate(&self, p: &mut Vec<(String, String)>) {
        require_non_negative(p, "actuating_mass_kg", self.actuating_mass_kg);
        require_non_negative(p, "actuating_inertia_kg_m2", self.actuating_inertia_kg_m2);
        require_non_negative(
            p,
            "actuating_com_from_platform_joint_m",
            self.actuating_com_from_platform_joint_m,
        );
        require_non_negative(p, "rotating_mass_kg", self.rotating_mass_kg);
        require_non_negative(p, "rotating_inertia_kg_m2", self.rotating_inertia_kg_m2);
        require_non_negative(
            p,
            "rotating_com_from_base_joint_m",
            self.rotating_com_from_base_joint_m,
        );
        require_positive(p, "belt_reduction", self.belt_reduction);
        require_positive(p, "screw_lead_m", self.screw_lead_m);
        require_positive(p, "min_length_m", self.min_length_m);
        require_positive(p, "max_length_m", self.max_length_m);
        if self.max_length_m <= self.min_length_m {
            p.push((
                "max_length_m".into(),
                format!(
                    "a value > min_length_m = {}, found {}",
                    self.min_length_m, self.max_length_m
                ),
            ));
        }
        require_non_negative(p, "stop_stiffness_n_per_m", self.stop_stiffness_n_per_m);
        require_non_negative(p, "stop_damping_n_s_per_m", self.stop_damping_n_s_per_m);
        require_non_negative(
            p,
            "friction_stiction_band_rad_s",
            self.friction_stiction_band_rad_s,
        );
    }
}

impl Validate for WorkspaceParams {
    fn validate(&self, p: &mut Vec<(String, String)>) {
        require_positive(p, "max_x_m", self.max_x_m);
        require_positive(p, "max_y_m", self.max_y_m);
        require_positive(p, "max_z_m", self.max_z_m);
        require_positive(p, "max_roll_deg", self.max_roll_deg);
        require_positive(p, "max_pitch_deg", self.max_pitch_deg);
        require_positive(p, "max_yaw_deg", self.max_yaw_deg);
        // Euler angles ZYX are singular at |θ| = 90°; keep well clear.
        if self.max_pitch_deg >= 60.0 {
            p.push((
                "max_pitch_deg".into(),
                format!("a value < 60 deg, found {}", self.max_pitch_deg),
            ));
        }
    }
}

impl Validate for LeaderRig {
    fn validate(&self, p: &mut Vec<(String, String)>) {
        require_non_negative(p, "gravity_m_s2", self.gravity_m_s2);
        require_positive(p, "supply_v", self.supply_v);
        nested(p, "geometry", &self.geometry);
        nested(p, "platform", &self.platform);
        nested(p, "actuator", &self.actuator);
        nested(p, "workspace", &self.workspace);
        nested(p, "motor", &self.motor);
    }
}

impl LeaderRig {
    /// The paper's rig (the committed `rigs/leader.toml`).
    pub fn paper() -> Self {
        // Invariant: the committed file is valid; `tests/stewart_rig.rs` loads it.
        from_toml_str(PAPER_RIG_TOML, Path::new("rigs/leader.toml"))
            .expect("rigs/leader.toml is valid (tested)")
    }

    /// Load a rig file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        crate::config::load_toml(path)
    }

    /// Parse a rig description; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &Path) -> Result<Self, ConfigError> {
        from_toml_str(text, origin)
    }

    /// Leg travel per motor radian, lead / (2π γ), m/rad (paper eq. 14 with ηN = 1).
    pub fn leg_m_per_motor_rad(&self) -> f64 {
        self.actuator.screw_lead_m / (2.0 * std::f64::consts::PI * self.actuator.belt_reduction)
    }
}
