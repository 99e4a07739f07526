//! Sim rig descriptions (`rigs/leader-sim.toml`, `rigs/follower-sim.toml`): which plant,
//! the drives' node ids and "flashed" parameters, the simulated peripherals, and faults to
//! inject. Every number carries its unit in its key; a bad file is reported with the file
//! and the key ([`SimConfigError`]).
//!
//! ```toml
//! rig = "leader"               # plant model: "leader" (Stewart) or "follower" (PUMA 560)
//! plant = "leader.toml"        # the plant's own rig file, relative to this file
//! node_ids = [1, 2, 3, 4, 5, 6]
//! physics_step_s = 100e-6      # also the drives' current-loop period
//! supply_v = 24.0              # overrides the plant file's supply_v
//! encoder_counts_per_rev = 4096
//! pwm_steps = 4000
//! current_sense_full_scale_a = 10.0
//! current_noise_a = 0.0
//! [faults]                     # optional
//! silent = [{ node = 3, at_s = 2.0 }]
//! drop_rate = 0.01
//! [drive]                      # one DriveParams for all six drives, or [[drives]] × 6
//! ```
//!
//! The committed descriptions are built in ([`SimRigConfig::builtin`]), so `tether-sim
//! --rig leader` needs no files on disk; `--rig-file` loads another one.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use tether_hal::Instant;
use tether_models::config::{from_toml_str, require_non_negative, require_positive};
use tether_models::config::{ConfigError, Validate};
use tether_models::puma::{FollowerPlant, FollowerRig};
use tether_models::stewart::{LeaderPlant, LeaderRig};

use super::rig::{FaultChange, RigSettings, SimRig};
use crate::drive::{DriveParams, FirmwareError};

const LEADER_SIM_TOML: &str = include_str!("../../../rigs/leader-sim.toml");
const LEADER_TOML: &str = include_str!("../../../rigs/leader.toml");
const FOLLOWER_SIM_TOML: &str = include_str!("../../../rigs/follower-sim.toml");
const FOLLOWER_TOML: &str = include_str!("../../../rigs/follower.toml");

/// Which plant model a sim rig runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RigKind {
    /// The Stewart-platform leader ([`LeaderPlant`]).
    Leader,
    /// The PUMA 560 follower ([`FollowerPlant`]).
    Follower,
}

impl RigKind {
    /// `leader` or `follower`.
    pub fn name(self) -> &'static str {
        match self {
            RigKind::Leader => "leader",
            RigKind::Follower => "follower",
        }
    }
}

impl std::str::FromStr for RigKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "leader" => Ok(RigKind::Leader),
            "follower" => Ok(RigKind::Follower),
            _ => Err(format!(
                "unknown rig `{s}`: expected `leader` or `follower`"
            )),
        }
    }
}

/// A node and the simulated time a fault starts on it.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimedNode {
    /// Node id (one of `node_ids`).
    pub node: u8,
    /// Simulated time the fault starts, s (0: from the start).
    #[serde(default)]
    pub at_s: f64,
}

impl std::str::FromStr for TimedNode {
    type Err = String;
    /// `ID` or `ID@T` (T in seconds of simulated time).
    fn from_str(s: &str) -> Result<Self, String> {
        let (id, at) = match s.split_once('@') {
            Some((id, at)) => (id, Some(at)),
            None => (s, None),
        };
        let node = id
            .trim()
            .parse::<u8>()
            .map_err(|_| format!("`{s}`: expected a node id (1–127), optionally `@SECONDS`"))?;
        let at_s = match at {
            Some(t) => t
                .trim()
                .parse::<f64>()
                .ok()
                .filter(|t| t.is_finite() && *t >= 0.0)
                .ok_or_else(|| format!("`{s}`: the time after `@` must be seconds ≥ 0"))?,
            None => 0.0,
        };
        Ok(TimedNode { node, at_s })
    }
}

/// Default seed of the frame-drop generator.
pub const DEFAULT_DROP_SEED: u64 = 0x7E7E_5EED;

fn default_drop_seed() -> u64 {
    DEFAULT_DROP_SEED
}

/// Faults to inject (file section `[faults]`; the CLI adds to it).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultPlan {
    /// Drives that stop answering (and driving) from a time on.
    #[serde(default)]
    pub silent: Vec<TimedNode>,
    /// Drives whose encoder counter freezes from a time on.
    #[serde(default)]
    pub encoder_stuck: Vec<TimedNode>,
    /// Drives whose current sense reads full scale from a time on (trips over-current).
    #[serde(default)]
    pub over_current: Vec<TimedNode>,
    /// Probability that a frame is dropped, each direction independently, 0–1.
    #[serde(default)]
    pub drop_rate: f64,
    /// Seed of the drop generator (same seed, same frames: same drops).
    #[serde(default = "default_drop_seed")]
    pub drop_seed: u64,
}

impl Default for FaultPlan {
    fn default() -> Self {
        FaultPlan {
            silent: Vec::new(),
            encoder_stuck: Vec::new(),
            over_current: Vec::new(),
            drop_rate: 0.0,
            drop_seed: DEFAULT_DROP_SEED,
        }
    }
}

impl FaultPlan {
    /// Whether nothing is injected.
    pub fn is_empty(&self) -> bool {
        self.silent.is_empty()
            && self.encoder_stuck.is_empty()
            && self.over_current.is_empty()
            && self.drop_rate == 0.0
    }

    fn validate_for(&self, node_ids: &[u8; 6], p: &mut Vec<(String, String)>) {
        let lists = [
            ("faults.silent", &self.silent),
            ("faults.encoder_stuck", &self.encoder_stuck),
            ("faults.over_current", &self.over_current),
        ];
        for (key, list) in lists {
            for (k, t) in list.iter().enumerate() {
                if !node_ids.contains(&t.node) {
                    p.push((
                        format!("{key}[{k}].node"),
                        format!("one of the rig's node ids {node_ids:?}, found {}", t.node),
                    ));
                }
                require_non_negative(p, &format!("{key}[{k}].at_s"), t.at_s);
            }
        }
        if !(0.0..=1.0).contains(&self.drop_rate) {
            p.push((
                "faults.drop_rate".into(),
                format!("a probability in 0–1, found {}", self.drop_rate),
            ));
        }
    }
}

/// The file's schema.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimRigFile {
    /// Which plant model.
    pub rig: RigKind,
    /// The plant's rig description, relative to the sim file.
    pub plant: PathBuf,
    /// Node ids of the six drives, in axis order.
    pub node_ids: [u8; 6],
    /// Physics step and the drives' current-loop period, s.
    pub physics_step_s: f64,
    /// Bridge supply, V (overrides the plant file's `supply_v`).
    pub supply_v: f64,
    /// Encoder counts per motor revolution.
    pub encoder_counts_per_rev: u32,
    /// PWM timer steps of full duty.
    pub pwm_steps: u16,
    /// Current-sense full scale (±), A.
    pub current_sense_full_scale_a: f32,
    /// Uniform current-sense noise, ±A.
    #[serde(default)]
    pub current_noise_a: f32,
    /// Faults to inject.
    #[serde(default)]
    pub faults: FaultPlan,
    /// Parameters of all six drives (or give `drives`).
    #[serde(default)]
    pub drive: Option<DriveParams>,
    /// Parameters per drive, six of them, in axis order (or give `drive`).
    #[serde(default)]
    pub drives: Option<Vec<DriveParams>>,
    /// What the host keeps to on this rig (section `[host]`).
    #[serde(default)]
    pub host: HostSettings,
}

/// What the host keeps to on a rig (sim file section `[host]`): how far inside the plant's
/// travel its soft limits sit (0x607D, and the set points it refuses), and how long the
/// drives may take to reach Operation enabled. The margin's unit is the rig's: metres of
/// leg stroke on the leader, degrees of joint travel on the follower.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HostSettings {
    /// Leader: soft limits this far inside each leg's stroke end stops, m.
    #[serde(default)]
    pub soft_limit_margin_m: Option<f64>,
    /// Follower: soft limits this far inside each joint's hard stops, degrees.
    #[serde(default)]
    pub soft_limit_margin_deg: Option<f64>,
    /// Time every drive may take from the enable request to Operation enabled, s.
    #[serde(default = "default_enable_timeout_s")]
    pub enable_timeout_s: f64,
}

/// The margins when a file gives none: 1 mm of leg stroke, 2° of joint travel.
pub const DEFAULT_SOFT_LIMIT_MARGIN_M: f64 = 1e-3;
/// See [`DEFAULT_SOFT_LIMIT_MARGIN_M`].
pub const DEFAULT_SOFT_LIMIT_MARGIN_DEG: f64 = 2.0;

fn default_enable_timeout_s() -> f64 {
    1.0
}

impl Default for HostSettings {
    fn default() -> Self {
        HostSettings {
            soft_limit_margin_m: None,
            soft_limit_margin_deg: None,
            enable_timeout_s: default_enable_timeout_s(),
        }
    }
}

impl HostSettings {
    /// The leader's margin, m.
    pub fn leader_margin_m(&self) -> f64 {
        self.soft_limit_margin_m
            .unwrap_or(DEFAULT_SOFT_LIMIT_MARGIN_M)
    }

    /// The follower's margin, degrees.
    pub fn follower_margin_deg(&self) -> f64 {
        self.soft_limit_margin_deg
            .unwrap_or(DEFAULT_SOFT_LIMIT_MARGIN_DEG)
    }

    fn validate_for(&self, kind: RigKind, p: &mut Vec<(String, String)>) {
        let (given, other, unit) = match kind {
            RigKind::Leader => (
                ("host.soft_limit_margin_m", self.soft_limit_margin_m),
                ("host.soft_limit_margin_deg", self.soft_limit_margin_deg),
                "m of leg stroke",
            ),
            RigKind::Follower => (
                ("host.soft_limit_margin_deg", self.soft_limit_margin_deg),
                ("host.soft_limit_margin_m", self.soft_limit_margin_m),
                "degrees of joint travel",
            ),
        };
        if other.1.is_some() {
            p.push((
                other.0.into(),
                format!("not for this rig: its margin is `{}`, in {unit}", given.0),
            ));
        }
        if let Some(m) = given.1 {
            require_non_negative(p, given.0, m);
        }
        require_positive(p, "host.enable_timeout_s", self.enable_timeout_s);
        if self.enable_timeout_s > 60.0 {
            p.push((
                "host.enable_timeout_s".into(),
                format!("at most 60 s, found {}", self.enable_timeout_s),
            ));
        }
    }
}

impl SimRigFile {
    /// How many physics steps a cycle period of `period_s` holds: `Ok(n)` when it is a whole
    /// number n ≥ 1, else `Err` with the fraction. The drives run their loops in these steps
    /// and refuse a 0x1006 between two of them; a lock-step rig would run such a period
    /// short.
    pub fn whole_steps_in(&self, period_s: f64) -> Result<u64, f64> {
        let steps = period_s / self.physics_step_s;
        let n = steps.round();
        // Absolute: the division's rounding error is ~1e-16 · steps, and a tolerance that
        // grew with the count would accept any period from 5·10⁵ steps up.
        if n >= 1.0 && (steps - n).abs() <= 1e-6 {
            Ok(n as u64)
        } else {
            Err(steps)
        }
    }

    /// The six drives' parameters (validated: exactly one of `drive` / six `drives`).
    pub fn axis_params(&self) -> Option<[DriveParams; 6]> {
        match (&self.drive, &self.drives) {
            (Some(d), None) => Some([*d; 6]),
            (None, Some(v)) => v.as_slice().try_into().ok(),
            _ => None,
        }
    }

    /// The rig settings.
    pub fn settings(&self) -> RigSettings {
        RigSettings {
            node_ids: self.node_ids,
            physics_step_s: self.physics_step_s,
            supply_v: self.supply_v,
            counts_per_revolution: self.encoder_counts_per_rev,
            pwm_steps: self.pwm_steps,
            current_sense_full_scale_a: self.current_sense_full_scale_a,
            current_noise_a: self.current_noise_a,
        }
    }

    fn validate_drive(&self, key: &str, d: &DriveParams, p: &mut Vec<(String, String)>) {
        let c = &d.cascade;
        if c.counts_per_revolution != self.encoder_counts_per_rev {
            p.push((
                format!("{key}.cascade.counts_per_revolution"),
                format!(
                    "the same as encoder_counts_per_rev ({}), found {}",
                    self.encoder_counts_per_rev, c.counts_per_revolution
                ),
            ));
        }
        let period = f64::from(c.current_period_s);
        if (period - self.physics_step_s).abs() > 1e-6 * self.physics_step_s {
            p.push((
                format!("{key}.cascade.current_period_s"),
                format!(
                    "the same as physics_step_s ({}), found {period}",
                    self.physics_step_s
                ),
            ));
        }
        for (name, g) in [
            ("current", &c.current),
            ("speed", &c.speed),
            ("position", &c.position),
        ] {
            require_non_negative(p, &format!("{key}.cascade.{name}.kp"), f64::from(g.kp));
            require_non_negative(p, &format!("{key}.cascade.{name}.ki"), f64::from(g.ki));
            require_positive(
                p,
                &format!("{key}.cascade.{name}.output_limit"),
                f64::from(g.output_limit),
            );
        }
        let trip = d.protection.over_current_trip_a;
        if trip >= self.current_sense_full_scale_a {
            p.push((
                format!("{key}.protection.over_current_trip_a"),
                format!(
                    "below current_sense_full_scale_a ({} A), or the trip can never be seen; \
                     found {trip}",
                    self.current_sense_full_scale_a
                ),
            ));
        }
        require_positive(
            p,
            &format!("{key}.motor.rated_current_a"),
            f64::from(d.motor.rated_current_a),
        );
    }
}

impl Validate for SimRigFile {
    fn validate(&self, p: &mut Vec<(String, String)>) {
        require_positive(p, "physics_step_s", self.physics_step_s);
        if self.physics_step_s > 1e-3 {
            p.push((
                "physics_step_s".into(),
                format!(
                    "at most 0.001 s (the drives' current loop runs at it), found {}",
                    self.physics_step_s
                ),
            ));
        }
        // The drives publish it in whole µs (0x2004:1) and hold 0x1006 to multiples of
        // that: a fractional µs would refuse periods that are whole steps (62.5 µs → 63).
        let step_us = self.physics_step_s * 1e6;
        if self.physics_step_s > 0.0 && (step_us - step_us.round()).abs() > 1e-6 {
            p.push((
                "physics_step_s".into(),
                format!("a whole number of µs (the drives' 0x2004:1), found {step_us} µs"),
            ));
        }
        require_positive(p, "supply_v", self.supply_v);
        if self.encoder_counts_per_rev == 0 {
            p.push(("encoder_counts_per_rev".into(), "at least 1".into()));
        }
        if self.pwm_steps == 0 {
            p.push(("pwm_steps".into(), "at least 1".into()));
        }
        require_positive(
            p,
            "current_sense_full_scale_a",
            f64::from(self.current_sense_full_scale_a),
        );
        require_non_negative(p, "current_noise_a", f64::from(self.current_noise_a));
        for (k, &id) in self.node_ids.iter().enumerate() {
            if !(1..=127).contains(&id) {
                p.push((
                    format!("node_ids[{k}]"),
                    format!("a node id in 1–127, found {id}"),
                ));
            } else if self.node_ids[..k].contains(&id) {
                p.push((
                    format!("node_ids[{k}]"),
                    format!("distinct node ids, found {id} twice"),
                ));
            }
        }
        match (&self.drive, &self.drives) {
            (Some(d), None) => self.validate_drive("drive", d, p),
            (None, Some(v)) if v.len() == 6 => {
                for (k, d) in v.iter().enumerate() {
                    self.validate_drive(&format!("drives[{k}]"), d, p);
                }
            }
            (None, Some(v)) => p.push((
                "drives".into(),
                format!("six [[drives]] tables, one per axis, found {}", v.len()),
            )),
            (Some(_), Some(_)) => p.push((
                "drives".into(),
                "either [drive] (all axes) or six [[drives]], not both".into(),
            )),
            (None, None) => p.push((
                "drive".into(),
                "a [drive] table (all axes) or six [[drives]] tables".into(),
            )),
        }
        self.faults.validate_for(&self.node_ids, p);
        self.host.validate_for(self.rig, p);
    }
}

/// Why a sim rig description could not be used.
#[derive(Debug, thiserror::Error)]
pub enum SimConfigError {
    /// The sim file itself: unreadable, bad TOML, unknown or invalid key (names file and
    /// key).
    #[error(transparent)]
    File(#[from] ConfigError),
    /// The plant file the sim file names (its message names that file and key).
    #[error("{sim}: key `plant`: {source}")]
    Plant {
        /// The sim file.
        sim: PathBuf,
        /// The plant file's error.
        source: ConfigError,
    },
    /// A drive refused its parameters.
    #[error("{path}: key `{key}`: the drive firmware refused it: {error}")]
    Firmware {
        /// The sim file.
        path: PathBuf,
        /// Which table.
        key: String,
        /// The firmware's reason.
        error: String,
    },
}

/// The plant description a sim file named, loaded.
#[derive(Clone, Debug, PartialEq)]
pub enum PlantDesc {
    /// A Stewart leader.
    Leader(Box<LeaderRig>),
    /// A PUMA follower.
    Follower(Box<FollowerRig>),
}

/// A rig built from a description: the plant type differs per kind.
#[allow(clippy::large_enum_variant)] // built once, moved once
pub enum BuiltRig {
    /// A simulated leader.
    Leader(SimRig<LeaderPlant>),
    /// A simulated follower.
    Follower(SimRig<FollowerPlant>),
}

/// A loaded, validated sim rig description.
#[derive(Clone, Debug, PartialEq)]
pub struct SimRigConfig {
    /// Where it came from (a path, or `<built-in>/NAME-sim.toml`).
    pub origin: PathBuf,
    /// The file's contents.
    pub file: SimRigFile,
    /// The plant description, with the sim file's supply.
    pub plant: PlantDesc,
}

impl SimRigConfig {
    /// The committed description of `kind` (built into the binary).
    pub fn builtin(kind: RigKind) -> Result<Self, SimConfigError> {
        let (sim, plant) = match kind {
            RigKind::Leader => (LEADER_SIM_TOML, LEADER_TOML),
            RigKind::Follower => (FOLLOWER_SIM_TOML, FOLLOWER_TOML),
        };
        let origin = PathBuf::from(format!("rigs/{}-sim.toml", kind.name()));
        let file: SimRigFile = from_toml_str(sim, &origin)?;
        let plant_origin = Path::new("rigs").join(&file.plant);
        Self::assemble(origin, file, |kind| parse_plant(kind, plant, &plant_origin))
    }

    /// Load a sim file from disk; its `plant` path is taken relative to it.
    pub fn load(path: &Path) -> Result<Self, SimConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parse a sim file's text; `origin` names it and anchors its `plant` path.
    pub fn parse(text: &str, origin: &Path) -> Result<Self, SimConfigError> {
        let file: SimRigFile = from_toml_str(text, origin)?;
        let plant_path = origin
            .parent()
            .unwrap_or_else(|| Path::new(""))
            .join(&file.plant);
        Self::assemble(origin.to_path_buf(), file, |kind| {
            let text = std::fs::read_to_string(&plant_path).map_err(|source| ConfigError::Io {
                path: plant_path.clone(),
                source,
            })?;
            parse_plant(kind, &text, &plant_path)
        })
    }

    fn assemble(
        origin: PathBuf,
        file: SimRigFile,
        plant: impl FnOnce(RigKind) -> Result<PlantDesc, ConfigError>,
    ) -> Result<Self, SimConfigError> {
        let mut plant = plant(file.rig).map_err(|source| SimConfigError::Plant {
            sim: origin.clone(),
            source,
        })?;
        match &mut plant {
            PlantDesc::Leader(r) => r.supply_v = file.supply_v,
            PlantDesc::Follower(r) => r.supply_v = file.supply_v,
        }
        Ok(SimRigConfig {
            origin,
            file,
            plant,
        })
    }

    /// The kind of rig.
    pub fn kind(&self) -> RigKind {
        self.file.rig
    }

    /// Add faults (from the command line) to the file's.
    pub fn add_faults(&mut self, extra: &FaultPlan) -> Result<(), SimConfigError> {
        let f = &mut self.file.faults;
        f.silent.extend_from_slice(&extra.silent);
        f.encoder_stuck.extend_from_slice(&extra.encoder_stuck);
        f.over_current.extend_from_slice(&extra.over_current);
        if extra.drop_rate > 0.0 {
            f.drop_rate = extra.drop_rate;
        }
        if extra.drop_seed != DEFAULT_DROP_SEED {
            f.drop_seed = extra.drop_seed;
        }
        let mut p = Vec::new();
        f.validate_for(&self.file.node_ids, &mut p);
        match p.into_iter().next() {
            None => Ok(()),
            Some((key, expected)) => Err(ConfigError::Invalid {
                path: self.origin.clone(),
                key,
                expected,
            }
            .into()),
        }
    }

    /// Build the rig (plant at its initial state, drives flashed, brakes engaged, faults
    /// scheduled), not yet booted.
    pub fn build(&self) -> Result<BuiltRig, SimConfigError> {
        Ok(match &self.plant {
            PlantDesc::Leader(r) => BuiltRig::Leader(self.build_with(LeaderPlant::new(r))?),
            PlantDesc::Follower(r) => BuiltRig::Follower(self.build_with(FollowerPlant::new(r))?),
        })
    }

    /// Build the rig on a plant of your own (tests, other initial states).
    pub fn build_with<P: tether_models::plant::Plant>(
        &self,
        plant: P,
    ) -> Result<SimRig<P>, SimConfigError> {
        let params = self
            .file
            .axis_params()
            .ok_or_else(|| ConfigError::Invalid {
                path: self.origin.clone(),
                key: "drive".into(),
                expected: "a [drive] table (all axes) or six [[drives]] tables".into(),
            })?;
        let mut rig = SimRig::with_axis_params(plant, params, self.file.settings()).map_err(
            |e: FirmwareError| SimConfigError::Firmware {
                path: self.origin.clone(),
                key: if self.file.drive.is_some() {
                    "drive".into()
                } else {
                    "drives".into()
                },
                error: e.to_string(),
            },
        )?;
        let full_scale = self.file.current_sense_full_scale_a;
        let f = &self.file.faults;
        let ids = &self.file.node_ids;
        let lists: [(&[TimedNode], FaultChange); 3] = [
            (&f.silent, FaultChange::Silent(true)),
            (&f.encoder_stuck, FaultChange::EncoderStuck(true)),
            // Reads full scale whatever flows: above any trip level (validated).
            (
                &f.over_current,
                FaultChange::CurrentOffsetA(2.0 * full_scale),
            ),
        ];
        for (list, change) in lists {
            for t in list {
                if let Some(axis) = ids.iter().position(|&id| id == t.node) {
                    rig.schedule_fault(Instant::from_secs_f64(t.at_s), axis, change);
                }
            }
        }
        Ok(rig)
    }
}

fn parse_plant(kind: RigKind, text: &str, origin: &Path) -> Result<PlantDesc, ConfigError> {
    Ok(match kind {
        RigKind::Leader => PlantDesc::Leader(Box::new(LeaderRig::from_toml(text, origin)?)),
        RigKind::Follower => {
            PlantDesc::Follower(Box::new(from_toml_str::<FollowerRig>(text, origin)?))
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cycle_period_holds_whole_physics_steps_or_says_how_many() {
        let file = SimRigConfig::builtin(RigKind::Leader).unwrap().file;
        assert_eq!(file.physics_step_s, 100e-6);
        assert_eq!(file.whole_steps_in(2e-3), Ok(20));
        assert_eq!(file.whole_steps_in(100e-6), Ok(1));
        // 3e-4 / 100e-6 is 2.9999999999999996 in floating point: still three steps.
        assert!(
            std::hint::black_box(3e-4) / 100e-6 < 3.0,
            "the edge is real"
        );
        assert_eq!(file.whole_steps_in(3e-4), Ok(3));
        // As `tether demo` computes a period from run.period_us.
        assert_eq!(file.whole_steps_in(2000_f64 * 1e-6), Ok(20));
        // Far beyond 5·10⁵ steps, 0.5 steps off is still refused.
        assert!(file.whole_steps_in(50.000_05).is_err());
        for (period_s, steps) in [(2.05e-3, 20.5), (50e-6, 0.5), (0.0, 0.0)] {
            let got = file.whole_steps_in(period_s).unwrap_err();
            assert!((got - steps).abs() < 1e-9, "{period_s}: {got}");
        }
    }

    #[test]
    fn the_built_in_descriptions_load_and_build() {
        for kind in [RigKind::Leader, RigKind::Follower] {
            let c = SimRigConfig::builtin(kind).unwrap();
            assert_eq!(c.kind(), kind);
            assert!(c.build().is_ok(), "{kind:?}");
        }
    }

    #[test]
    fn timed_nodes_parse_with_and_without_a_time() {
        assert_eq!(
            "3".parse::<TimedNode>().unwrap(),
            TimedNode { node: 3, at_s: 0.0 }
        );
        assert_eq!(
            "4@2.5".parse::<TimedNode>().unwrap(),
            TimedNode { node: 4, at_s: 2.5 }
        );
        assert!("x@1".parse::<TimedNode>().is_err());
        assert!("3@-1".parse::<TimedNode>().is_err());
    }

    fn parse_err(text: &str) -> String {
        SimRigConfig::parse(text, Path::new("/nonexistent/x-sim.toml"))
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn rule_violations_name_the_file_and_the_key() {
        let e = parse_err(&LEADER_SIM_TOML.replace(
            "counts_per_revolution = 4096",
            "counts_per_revolution = 1024",
        ));
        assert!(e.starts_with("/nonexistent/x-sim.toml: "), "{e}");
        assert!(
            e.contains("key `drive.cascade.counts_per_revolution`"),
            "{e}"
        );
        let e = parse_err(&LEADER_SIM_TOML.replace(
            "node_ids = [1, 2, 3, 4, 5, 6]",
            "node_ids = [1, 2, 3, 4, 5, 5]",
        ));
        assert!(e.contains("key `node_ids[5]`"), "{e}");
        // 62.5 µs: the drives could publish it only as 63 µs in 0x2004:1.
        let e = parse_err(
            &LEADER_SIM_TOML.replace("physics_step_s = 100e-6", "physics_step_s = 62.5e-6"),
        );
        assert!(
            e.contains("key `physics_step_s`") && e.contains("a whole number of µs"),
            "{e}"
        );
        let e = parse_err(
            &LEADER_SIM_TOML.replace("over_current_trip_a = 5.0", "over_current_trip_a = 12.0"),
        );
        assert!(
            e.contains("key `drive.protection.over_current_trip_a`"),
            "{e}"
        );
        // Five [[drives]] tables instead of six.
        let cut = FOLLOWER_SIM_TOML.rfind("[[drives]]").unwrap();
        let e = parse_err(&FOLLOWER_SIM_TOML[..cut]);
        assert!(e.contains("key `drives`") && e.contains("found 5"), "{e}");
        // The plant file is read relative to the sim file: here it is missing.
        let e = parse_err(LEADER_SIM_TOML);
        assert!(
            e.contains("key `plant`") && e.contains("/nonexistent/leader.toml"),
            "{e}"
        );
    }

    #[test]
    fn faults_on_unknown_nodes_name_the_key() {
        let mut c = SimRigConfig::builtin(RigKind::Leader).unwrap();
        let err = c
            .add_faults(&FaultPlan {
                silent: vec![TimedNode { node: 9, at_s: 0.0 }],
                ..FaultPlan::default()
            })
            .unwrap_err()
            .to_string();
        assert!(err.contains("faults.silent[0].node"), "{err}");
    }
}
