//! Drive profiles: what a CiA 402 drive family is (identity, device type, modes, objects,
//! PDO limits, units, heartbeat and SYNC limits), loaded from a TOML file
//! (`profiles/*.toml`), checked against a rig configuration before anything is sent
//! ([`DriveProfile::check_rig`]) and against what each drive reports at bring-up (the
//! `check_*` helpers, used by [`super::bring_up`]).
//!
//! A profile describes the drive as it is; where Tether cannot work with that (a velocity
//! unit its scaling does not handle, a PDO limit the layout exceeds), the checks refuse
//! with a [`ProfileMismatch`] that names the profile key, what was expected and what was
//! found. Nothing here does I/O except [`DriveProfile::load`].

use std::collections::HashSet;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use tether_canopen::cia402::OperationMode;
use tether_canopen::pdo::Direction;
use tether_canopen::sdo::ObjectAddr;
use tether_hal::axis::Mode;

/// Why a profile file could not be used. Every message names the file; `Invalid` the key.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    /// The file could not be read.
    #[error("{path}: cannot read the drive profile: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// Not TOML, or not the schema (the parser names the line and the key).
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's account.
        message: String,
    },
    /// The values parsed but break a rule.
    #[error("{path}: key `{key}`: {expected}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Dotted key, e.g. `pdo.max_bytes`.
        key: String,
        /// What was expected instead.
        expected: String,
    },
}

/// A drive or a rig configuration that does not fit a profile.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ProfileMismatch {
    /// The drive, when one drive differs (`None`: the rig configuration).
    pub node: Option<u8>,
    /// The profile key that decided, e.g. `identity.vendor_id`.
    pub key: String,
    /// What the profile asks.
    pub expected: String,
    /// What the drive or the configuration has.
    pub found: String,
}

/// An object address written `"0x6040:0"` (sub-index decimal or `0x` hex).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ObjectRef(pub ObjectAddr);

impl fmt::Display for ObjectRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

fn parse_u(s: &str) -> Option<u32> {
    let s = s.trim();
    match s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
        Some(h) => u32::from_str_radix(h, 16).ok(),
        None => s.parse().ok(),
    }
}

impl std::str::FromStr for ObjectRef {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("'{s}' is not an object address like \"0x6040:0\"");
        let (i, sub) = s.split_once(':').ok_or_else(bad)?;
        if !i.trim().to_ascii_lowercase().starts_with("0x") {
            return Err(bad());
        }
        let index = parse_u(i)
            .and_then(|v| u16::try_from(v).ok())
            .ok_or_else(bad)?;
        let sub = parse_u(sub)
            .and_then(|v| u8::try_from(v).ok())
            .ok_or_else(bad)?;
        Ok(ObjectRef(ObjectAddr::new(index, sub)))
    }
}

impl Serialize for ObjectRef {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.to_string())
    }
}

impl<'de> Deserialize<'de> for ObjectRef {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// `[identity]`: what 0x1018 must say.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IdentitySpec {
    /// 0x1018:1, the CiA-assigned vendor id.
    pub vendor_id: u32,
    /// 0x1018:2: any of these (a family has one product code per hardware variant).
    pub product_codes: Vec<u32>,
    /// Lowest accepted 0x1018:3 revision number.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub revision_min: Option<u32>,
    /// Highest accepted 0x1018:3 revision number.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub revision_max: Option<u32>,
}

/// A cyclic synchronous mode, as 0x6502 lists it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModeName {
    /// Cyclic synchronous position (8).
    Csp,
    /// Cyclic synchronous velocity (9).
    Csv,
    /// Cyclic synchronous torque (10).
    Cst,
}

impl ModeName {
    /// The CiA 402 mode.
    pub fn operation_mode(self) -> OperationMode {
        match self {
            ModeName::Csp => OperationMode::CyclicSyncPosition,
            ModeName::Csv => OperationMode::CyclicSyncVelocity,
            ModeName::Cst => OperationMode::CyclicSyncTorque,
        }
    }

    /// The profile name of a rig mode.
    pub fn of(mode: Mode) -> ModeName {
        match mode {
            Mode::Position => ModeName::Csp,
            Mode::Velocity => ModeName::Csv,
            Mode::Torque => ModeName::Cst,
        }
    }

    fn label(self) -> &'static str {
        match self {
            ModeName::Csp => "csp",
            ModeName::Csv => "csv",
            ModeName::Cst => "cst",
        }
    }
}

/// `[objects]`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectsSpec {
    /// Objects that must exist; bring-up reads each. Every object the PDO layout maps must
    /// be here, so a layout cannot map what the drive lacks.
    pub required: Vec<ObjectRef>,
}

/// `[pdo]`: mapping limits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdoLimits {
    /// RPDOs the drive has (RPDO1..=n).
    pub rpdos: u8,
    /// TPDOs the drive has.
    pub tpdos: u8,
    /// Most entries one PDO maps.
    pub max_entries: u8,
    /// Most bytes one PDO carries.
    pub max_bytes: u8,
    /// Dummy entries (0x0002–0x0007) may be mapped.
    pub dummy_mapping: bool,
    /// TPDO communication parameters have the event timer (sub 5).
    pub tpdo_event_timer: bool,
}

/// Position unit of 0x6064/0x607A.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PositionUnit {
    /// Encoder increments (0x60A8 = 0x00B50000 where the drive has 0x60A8).
    Counts,
}

/// Velocity unit of 0x606C/0x60FF (0x60A9 where the drive has it).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VelocityUnit {
    /// Encoder increments per second: what Tether's scaling uses.
    CountsPerS,
    /// Motor revolutions per minute (0x60A9 = 0x00B44700).
    Rpm,
    /// 0.1 rpm (0xFFB44700).
    DeciRpm,
    /// 0.01 rpm (0xFEB44700).
    CentiRpm,
    /// 0.001 rpm (0xFDB44700).
    MilliRpm,
}

impl VelocityUnit {
    /// The name the file uses.
    pub fn label(self) -> &'static str {
        match self {
            VelocityUnit::CountsPerS => "counts_per_s",
            VelocityUnit::Rpm => "rpm",
            VelocityUnit::DeciRpm => "deci_rpm",
            VelocityUnit::CentiRpm => "centi_rpm",
            VelocityUnit::MilliRpm => "milli_rpm",
        }
    }
}

/// Unit of the rated current object.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum CurrentUnit {
    /// Milliampere (CiA 402's 0x6075).
    #[serde(rename = "mA")]
    MilliAmpere,
}

/// Unit of the rated torque object.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum TorqueUnit {
    /// Millinewton metre (CiA 402's 0x6076).
    #[serde(rename = "mN_m")]
    MilliNewtonMetre,
    /// Micronewton metre.
    #[serde(rename = "uN_m")]
    MicroNewtonMetre,
}

/// `[units]`: what the drive's numbers mean.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnitsSpec {
    /// 0x6064/0x607A.
    pub position: PositionUnit,
    /// 0x606C/0x60FF.
    pub velocity: VelocityUnit,
    /// Where the rated current lives (1000 ‰ of 0x6078/0x6073).
    pub rated_current_object: ObjectRef,
    /// Its unit.
    pub rated_current: CurrentUnit,
    /// Where the rated torque lives (1000 ‰ of 0x6071/0x6077).
    pub rated_torque_object: ObjectRef,
    /// Its unit.
    pub rated_torque: TorqueUnit,
}

/// `[heartbeat]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeartbeatLimits {
    /// Shortest producer heartbeat (0x1017) the drive takes, ms.
    pub producer_min_ms: u16,
    /// Longest, ms.
    pub producer_max_ms: u16,
    /// Consumer heartbeat slots (0x1016 subs); the host needs one.
    pub consumer_slots: u8,
}

/// Which object tells the drive the SYNC period.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum CyclePeriodObject {
    /// CiA 301 communication cycle period 0x1006, µs.
    #[serde(rename = "0x1006")]
    CommunicationCyclePeriod,
    /// CiA 402 interpolation time period 0x60C2: sub 1 the value, sub 2 the power of ten
    /// (written −3: ms).
    #[serde(rename = "0x60C2")]
    InterpolationTimePeriod,
}

/// `[sync]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SyncLimits {
    /// Shortest SYNC period the drive follows, µs.
    pub cycle_period_min_us: u32,
    /// Longest, µs.
    pub cycle_period_max_us: u32,
    /// The period must be a whole number of these, µs (the drive's loop step), if given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cycle_period_step_us: Option<u32>,
    /// Where bring-up writes the period.
    pub cycle_period_object: CyclePeriodObject,
}

/// A CiA 402 drive family as a file describes it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveProfile {
    /// Name for messages, e.g. `maxon-epos4`.
    pub name: String,
    /// 0x1018.
    pub identity: IdentitySpec,
    /// 0x1000 (low 16 bits 0x0192: CiA 402).
    pub device_type: u32,
    /// Modes 0x6502 must list.
    pub modes: Vec<ModeName>,
    /// Objects that must exist.
    pub objects: ObjectsSpec,
    /// PDO mapping limits.
    pub pdo: PdoLimits,
    /// Units and scaling.
    pub units: UnitsSpec,
    /// Heartbeat limits.
    pub heartbeat: HeartbeatLimits,
    /// SYNC limits.
    pub sync: SyncLimits,
}

fn pdo_name(dir: Direction, num: u8) -> String {
    match dir {
        Direction::Rx => format!("RPDO{num}"),
        Direction::Tx => format!("TPDO{num}"),
    }
}

fn mismatch(node: Option<u8>, key: &str, expected: String, found: String) -> ProfileMismatch {
    ProfileMismatch {
        node,
        key: key.to_string(),
        expected,
        found,
    }
}

/// The profiles shipped in `profiles/`, by name (`tether-sim`, `maxon-epos4`).
const BUILTIN: [(&str, &str); 2] = [
    (
        "tether-sim",
        include_str!("../../../profiles/tether-sim.toml"),
    ),
    (
        "maxon-epos4",
        include_str!("../../../profiles/maxon-epos4.toml"),
    ),
];

impl DriveProfile {
    /// The names of the profiles shipped with Tether (the files in `profiles/`).
    pub fn builtin_names() -> impl Iterator<Item = &'static str> {
        BUILTIN.iter().map(|(n, _)| *n)
    }

    /// A profile shipped with Tether, by name; `None` for an unknown name.
    pub fn builtin(name: &str) -> Option<Result<Self, ProfileError>> {
        let (n, text) = BUILTIN.iter().find(|(n, _)| *n == name)?;
        Some(Self::parse(text, Path::new(&format!("profiles/{n}.toml"))))
    }

    /// Load and check a profile file.
    pub fn load(path: &Path) -> Result<Self, ProfileError> {
        let text = std::fs::read_to_string(path).map_err(|source| ProfileError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parse a profile text that claims to come from `origin`.
    pub fn parse(text: &str, origin: &Path) -> Result<Self, ProfileError> {
        let p: DriveProfile = toml::from_str(text).map_err(|e| ProfileError::Parse {
            path: origin.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })?;
        p.validate()
            .map_err(|(key, expected)| ProfileError::Invalid {
                path: origin.to_path_buf(),
                key: key.to_string(),
                expected,
            })?;
        Ok(p)
    }

    /// The rules a profile keeps on its own: (key, what was expected) of the first broken.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let id = &self.identity;
        if self.name.trim().is_empty() {
            return Err(("name", "a non-empty name".into()));
        }
        if id.product_codes.is_empty() {
            return Err(("identity.product_codes", "at least one product code".into()));
        }
        if let (Some(lo), Some(hi)) = (id.revision_min, id.revision_max) {
            if lo > hi {
                return Err((
                    "identity.revision_min",
                    format!("at most revision_max 0x{hi:08X}, found 0x{lo:08X}"),
                ));
            }
        }
        if self.device_type & 0xFFFF != 0x0192 {
            return Err((
                "device_type",
                format!(
                    "a CiA 402 device type (low 16 bits 0x0192), found 0x{:08X}",
                    self.device_type
                ),
            ));
        }
        let modes: HashSet<_> = self.modes.iter().collect();
        if self.modes.is_empty() || modes.len() != self.modes.len() {
            return Err(("modes", "one or more of csp, csv, cst, each once".into()));
        }
        let objects: HashSet<_> = self.objects.required.iter().collect();
        if objects.len() != self.objects.required.len() {
            return Err(("objects.required", "each object once".into()));
        }
        let p = &self.pdo;
        for (key, v, hi) in [
            ("pdo.rpdos", p.rpdos, 4),
            ("pdo.tpdos", p.tpdos, 4),
            ("pdo.max_entries", p.max_entries, 64),
            ("pdo.max_bytes", p.max_bytes, 8),
        ] {
            if v == 0 || v > hi {
                // Tether configures PDOs 1–4, classic CAN frames (8 bytes).
                return Err((key, format!("1..={hi}, found {v}")));
            }
        }
        let hb = &self.heartbeat;
        if hb.producer_min_ms == 0 || hb.producer_min_ms > hb.producer_max_ms {
            return Err((
                "heartbeat.producer_min_ms",
                format!(
                    "1..=producer_max_ms ({}), found {}",
                    hb.producer_max_ms, hb.producer_min_ms
                ),
            ));
        }
        let s = &self.sync;
        if s.cycle_period_min_us == 0 || s.cycle_period_min_us > s.cycle_period_max_us {
            return Err((
                "sync.cycle_period_min_us",
                format!(
                    "1..=cycle_period_max_us ({}), found {}",
                    s.cycle_period_max_us, s.cycle_period_min_us
                ),
            ));
        }
        if s.cycle_period_step_us == Some(0) {
            return Err((
                "sync.cycle_period_step_us",
                "at least 1 µs, or left out".into(),
            ));
        }
        Ok(())
    }
}

mod check;
mod drive;

#[cfg(test)]
mod tests;
