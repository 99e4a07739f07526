//! Errors of the CiA 402 axis driver, each naming the bus, the node and what was expected.
//! [`AxisError`] and [`RigError`] map onto the HAL's [`ErrorKind`] so generic controllers
//! can react; [`BringUpError`] says which step of which node failed.

use std::fmt;

use tether_canopen::sdo::{ObjectAddr, SdoFailure};
use tether_hal::axis::{Error, ErrorKind, FaultCause, Mode};

use super::profile::{DriveProfile, ProfileMismatch};
use crate::error::BusError;

/// A configuration that cannot work.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("rig bus `{bus}`: configuration `{field}`: {why}")]
pub struct ConfigError {
    /// The bus.
    pub bus: String,
    /// The field, e.g. `axes[2].soft_limits`.
    pub field: String,
    /// What is wrong.
    pub why: String,
}

/// A refused axis command or an axis without valid data.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum AxisError {
    /// The set point is outside the soft limits.
    #[error(
        "node {node}: {what} {value} is outside the soft limits [{min}, {max}]; command refused"
    )]
    SoftLimit {
        /// Node id.
        node: u8,
        /// What was checked ("target position", "position reached with this velocity").
        what: &'static str,
        /// The value.
        value: f64,
        /// Lower limit.
        min: f64,
        /// Upper limit.
        max: f64,
    },
    /// The set point moves further in one cycle than `max_step`.
    #[error(
        "node {node}: set point moves {step} in one cycle, more than max_step {max_step}; \
         command refused (ramp the set point)"
    )]
    Step {
        /// Node id.
        node: u8,
        /// The requested change per cycle.
        step: f64,
        /// The limit.
        max_step: f64,
    },
    /// The effort is beyond `max_effort`.
    #[error("node {node}: effort {value} exceeds max_effort {max}; command refused")]
    Effort {
        /// Node id.
        node: u8,
        /// The requested effort.
        value: f64,
        /// The limit.
        max: f64,
    },
    /// The set point does not fit the drive's object.
    #[error("node {node}: {value} does not fit the drive's {object}; command refused")]
    WireRange {
        /// Node id.
        node: u8,
        /// The object, e.g. "target torque 0x6071 (i16 ‰)".
        object: &'static str,
        /// The value in load units.
        value: f64,
    },
    /// NaN or infinite.
    #[error("node {node}: the command is not a finite number")]
    NotFinite {
        /// Node id.
        node: u8,
    },
    /// A command of another mode.
    #[error("node {node}: a {command:?} command does not fit the configured {configured:?} mode")]
    WrongMode {
        /// Node id.
        node: u8,
        /// The rig's mode.
        configured: Mode,
        /// The command's mode.
        command: Mode,
    },
    /// Modes are fixed by the PDO layout.
    #[error(
        "node {node}: the mode is fixed at bring-up by the PDO layout ({configured:?}); \
         bring the rig up again in {requested:?}"
    )]
    ModeFixed {
        /// Node id.
        node: u8,
        /// The rig's mode.
        configured: Mode,
        /// What was asked.
        requested: Mode,
    },
    /// The drive is in fault (or lost): reset it first.
    #[error("node {node}: the drive is in fault ({cause:?}); call fault_reset first")]
    Faulted {
        /// Node id.
        node: u8,
        /// Why.
        cause: FaultCause,
    },
    /// No feedback was ever received.
    #[error("node {node}: no feedback received from the drive yet")]
    NoFeedback {
        /// Node id.
        node: u8,
    },
    /// The last feedback is too old.
    #[error("node {node}: the last feedback is {cycles} cycles old")]
    Stale {
        /// Node id.
        node: u8,
        /// Its age.
        cycles: u64,
    },
}

impl Error for AxisError {
    fn kind(&self) -> ErrorKind {
        match self {
            AxisError::SoftLimit { .. }
            | AxisError::Step { .. }
            | AxisError::Effort { .. }
            | AxisError::WireRange { .. } => ErrorKind::Limit,
            AxisError::NotFinite { .. } | AxisError::WrongMode { .. } => ErrorKind::InvalidCommand,
            AxisError::ModeFixed { .. } => ErrorKind::Unsupported,
            AxisError::Faulted { .. } => ErrorKind::Fault,
            AxisError::NoFeedback { .. } | AxisError::Stale { .. } => ErrorKind::Communication,
        }
    }
}

/// A failure of a running rig.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RigError {
    /// The transport failed.
    #[error("rig bus `{bus}`: {source}")]
    Bus {
        /// The bus.
        bus: String,
        /// The transport's error.
        source: BusError,
    },
    /// Lock-step: nothing came back within the watchdog, or from a settled in-process bus.
    #[error("rig bus `{bus}`: no drive answered SYNC {cycle} {}", stalled_why(*.settled, *.waited_ms))]
    Stalled {
        /// The bus.
        bus: String,
        /// The cycle.
        cycle: u64,
        /// How long it waited, ms.
        waited_ms: u64,
        /// The bus was settled ([`crate::CanBus::settled`]): nothing more could come.
        settled: bool,
    },
    /// An axis refused a command.
    #[error(transparent)]
    Axis(#[from] AxisError),
    /// An SDO transfer failed.
    #[error("rig bus `{bus}`, node {node}, SDO {addr}: {failure}")]
    Sdo {
        /// The bus.
        bus: String,
        /// Node id.
        node: u8,
        /// The object.
        addr: ObjectAddr,
        /// Why.
        failure: SdoFailure,
    },
    /// The master refused to start an SDO transfer (e.g. more than 64 bytes).
    #[error("rig bus `{bus}`, node {node}: SDO request refused: {why}")]
    SdoRequest {
        /// The bus.
        bus: String,
        /// Node id.
        node: u8,
        /// Why.
        why: String,
    },
    /// Another SDO transfer to that node is running.
    #[error("rig bus `{bus}`, node {node}: an SDO transfer is already running; wait for it")]
    SdoBusy {
        /// The bus.
        bus: String,
        /// Node id.
        node: u8,
    },
    /// A state walk did not reach its state in time.
    #[error(
        "rig bus `{bus}`, node {node}: expected {expected} within {waited_ms} ms, the \
         statusword still says {found}"
    )]
    StateWalk {
        /// The bus.
        bus: String,
        /// Node id.
        node: u8,
        /// The state asked for.
        expected: &'static str,
        /// The state reported last.
        found: String,
        /// How long it waited, ms of protocol time.
        waited_ms: u64,
    },
    /// No axis with that index.
    #[error("rig bus `{bus}` has no axis {axis}")]
    NoSuchAxis {
        /// The bus.
        bus: String,
        /// The index asked for.
        axis: usize,
    },
}

impl Error for RigError {
    fn kind(&self) -> ErrorKind {
        match self {
            RigError::Bus { .. } | RigError::SdoBusy { .. } => ErrorKind::Communication,
            RigError::SdoRequest { .. } => ErrorKind::InvalidCommand,
            RigError::Stalled { .. } | RigError::StateWalk { .. } => ErrorKind::Timeout,
            RigError::Axis(e) => e.kind(),
            RigError::Sdo { failure, .. } => match failure {
                SdoFailure::Timeout => ErrorKind::Timeout,
                _ => ErrorKind::Communication,
            },
            RigError::NoSuchAxis { .. } => ErrorKind::InvalidCommand,
        }
    }
}

/// A step of the bring-up, for error messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Step {
    /// The configuration against the drive profile, before anything is sent.
    ProfileCheck,
    /// NMT reset communication and the boot-up messages.
    ResetCommunication,
    /// 0x1000.
    DeviceType,
    /// 0x1018.
    Identity,
    /// 0x6502.
    SupportedModes,
    /// The drive profile's required objects, each read.
    RequiredObjects,
    /// 0x6075 / 0x6076 (or the profile's rated-value objects).
    RatedValues,
    /// 0x1006, 0x1017, 0x1016.
    Communication,
    /// 0x1400–0x1BFF.
    PdoMapping,
    /// 0x607D.
    PositionLimits,
    /// 0x6060 written, 0x6061 read back.
    Mode,
    /// NMT start and the first SYNC's feedback.
    Start,
}

impl fmt::Display for Step {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Step::ProfileCheck => "before anything was sent",
            Step::ResetCommunication => "reset communication",
            Step::DeviceType => "device type check (0x1000)",
            Step::Identity => "identity check (0x1018)",
            Step::SupportedModes => "supported modes check (0x6502)",
            Step::RequiredObjects => "required objects check",
            Step::RatedValues => "rated current/torque (0x6075/0x6076)",
            Step::Communication => "cycle period and heartbeats (0x1006 or 0x60C2/0x1017/0x1016)",
            Step::PdoMapping => "PDO mapping",
            Step::PositionLimits => "software position limits (0x607D)",
            Step::Mode => "mode of operation (0x6060/0x6061)",
            Step::Start => "NMT start",
        })
    }
}

/// Why a rig could not be brought up. Nothing was enabled.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BringUpError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The transport failed.
    #[error("rig bus `{bus}`, {step}: {source}")]
    Bus {
        /// The bus.
        bus: String,
        /// The step.
        step: Step,
        /// The transport's error.
        source: BusError,
    },
    /// Nodes that sent no boot-up message after reset communication (or no feedback after
    /// NMT start).
    #[error(
        "rig bus `{bus}`, {step}: no boot-up from node(s) {nodes:?} within {waited_ms} ms{}; \
         are they powered and on this bus with these ids?",
        after(*.retries)
    )]
    Silent {
        /// The bus.
        bus: String,
        /// The step.
        step: Step,
        /// The silent nodes.
        nodes: Vec<u8>,
        /// How long it waited (each time).
        waited_ms: u64,
        /// How many times the command was sent again to the silent nodes before this.
        retries: u8,
    },
    /// An SDO transfer failed (a timeout only after `retries` more attempts).
    #[error(
        "rig bus `{bus}`, node {node}, {step}: SDO {addr}: {failure}{}",
        after(*.retries)
    )]
    Sdo {
        /// The bus.
        bus: String,
        /// Node id.
        node: u8,
        /// The step.
        step: Step,
        /// The object.
        addr: ObjectAddr,
        /// Why.
        failure: SdoFailure,
        /// How many times the transfer was sent again after a timeout before this one.
        retries: u8,
    },
    /// A drive, or the rig configuration, is not what the drive profile describes.
    #[error(
        "rig bus `{bus}`, {}, {step}: drive profile `{profile}`, key `{key}`: expected \
         {expected}, found {found}",
        at(.node)
    )]
    Profile {
        /// The bus.
        bus: String,
        /// The drive that differs; `None`: the rig configuration does.
        node: Option<u8>,
        /// The step.
        step: Step,
        /// The profile's name.
        profile: String,
        /// The profile key that decided, e.g. `identity.vendor_id`, `pdo.max_entries`.
        key: String,
        /// What the profile asks.
        expected: String,
        /// What the drive reported or the configuration has.
        found: String,
    },
    /// A drive is not what the configuration expects.
    #[error("rig bus `{bus}`, node {node}, {step}: expected {expected}, found {found}")]
    Mismatch {
        /// The bus.
        bus: String,
        /// Node id.
        node: u8,
        /// The step.
        step: Step,
        /// What the configuration asks.
        expected: String,
        /// What the drive said.
        found: String,
    },
}

impl BringUpError {
    /// A profile mismatch found at `step` of bus `bus`.
    pub(crate) fn from_profile(
        bus: &str,
        p: &DriveProfile,
        step: Step,
        m: ProfileMismatch,
    ) -> BringUpError {
        BringUpError::Profile {
            bus: bus.to_string(),
            node: m.node,
            step,
            profile: p.name.clone(),
            key: m.key,
            expected: m.expected,
            found: m.found,
        }
    }
}

fn after(retries: u8) -> String {
    match retries {
        0 => String::new(),
        1 => " after 1 retry".into(),
        n => format!(" after {n} retries"),
    }
}

fn at(node: &Option<u8>) -> String {
    match node {
        Some(n) => format!("node {n}"),
        None => "the configuration".into(),
    }
}

fn stalled_why(settled: bool, waited_ms: u64) -> String {
    if settled {
        "and none will: the in-process simulator answered everything it was sent (a lost \
         SYNC or lost answers stop lock-step time, or the simulator stopped)"
            .into()
    } else {
        format!(
            "within the {waited_ms} ms lock-step watchdog; is the simulator for this bus running?"
        )
    }
}
