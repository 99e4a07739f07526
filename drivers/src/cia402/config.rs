//! What a rig bus is: its axes, mode, cycle, PDO layout, heartbeats and timeouts. Plain
//! data, serde-loadable, so a real rig is a new file, not new code. Units are in the names.

use std::collections::HashSet;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use tether_canopen::NodeId;
use tether_hal::axis::{AxisKind, Mode};

use super::error::ConfigError;
use super::layout::PdoLayout;
use super::profile::DriveProfile;

/// Most axes one rig bus carries (the CANopen master has this many node slots).
pub const MAX_AXES: usize = 8;

#[derive(Serialize, Deserialize)]
#[serde(remote = "AxisKind", rename_all = "snake_case")]
enum AxisKindDef {
    Linear,
    Rotary,
}

#[derive(Serialize, Deserialize)]
#[serde(remote = "Mode", rename_all = "snake_case")]
enum ModeDef {
    Position,
    Velocity,
    Torque,
}

/// Load-side software limits of an axis, in m (linear) or rad (rotary).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SoftLimits {
    /// Lowest allowed position.
    pub min: f64,
    /// Highest allowed position.
    pub max: f64,
}

/// One axis: which node drives it and how motor counts become load-side SI units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisConfig {
    /// CANopen node id of the drive, 1..=127.
    pub node_id: u8,
    /// Linear (m, m/s, N) or rotary (rad, rad/s, N·m).
    #[serde(with = "AxisKindDef")]
    pub kind: AxisKind,
    /// Encoder counts per motor revolution (the drive's position unit, 0x6064).
    pub counts_per_revolution: u32,
    /// Load-side motion per motor radian, m/rad or rad/rad; the sign says which way the
    /// load moves for a positive motor turn (a Stewart leg: lead / (2π γ); a PUMA joint:
    /// 1 / gear ratio, signed).
    pub load_per_motor_rad: f64,
    /// Load-side position at encoder count 0, m or rad.
    pub load_at_zero_count: f64,
    /// Positions outside these are refused, m or rad (also written to the drive's 0x607D).
    pub soft_limits: SoftLimits,
    /// Largest set-point change per cycle, m or rad; a bigger jump is refused. In CSV it
    /// bounds |velocity| × cycle period.
    pub max_step: f64,
    /// Largest |effort| a CST command may ask, N or N·m; `None`: only the i16 range of 0x6071.
    #[serde(default)]
    pub max_effort: Option<f64>,
}

/// The identity a rig expects of every drive (0x1018 sub 1 and 2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpectedIdentity {
    /// Vendor id (0x1018:1).
    pub vendor_id: u32,
    /// Product code (0x1018:2).
    pub product_code: u32,
}

/// Heartbeats both ways.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeartbeatConfig {
    /// The host's node id on this bus (its heartbeat goes on 0x700 + id).
    pub host_node_id: u8,
    /// How often the host sends its heartbeat, ms.
    pub host_period_ms: u16,
    /// How long a drive waits for the host's heartbeat before it stops itself, ms (0x1016).
    pub host_timeout_ms: u16,
    /// How often each drive sends its heartbeat, ms (0x1017).
    pub drive_period_ms: u16,
    /// How long the host waits for a drive's heartbeat before it calls the drive lost, ms.
    pub drive_timeout_ms: u16,
}

impl Default for HeartbeatConfig {
    fn default() -> Self {
        HeartbeatConfig {
            host_node_id: 0x7F,
            host_period_ms: 50,
            host_timeout_ms: 200,
            drive_period_ms: 50,
            drive_timeout_ms: 200,
        }
    }
}

/// How cycles are paced.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Pacing {
    /// No sleeping: each cycle runs as soon as the controller asks, protocol time is
    /// `start + index × period`, and a cycle waits for the drives' answers however long
    /// they take (a simulator computing the step), up to a wall-clock watchdog that turns
    /// a dead simulator into an error.
    LockStep {
        /// Wall-clock watchdog per cycle, ms.
        watchdog_ms: u32,
    },
    /// Absolute deadlines `t0 + k × period` on the monotonic clock; feedback that misses
    /// its window is flagged missing.
    RealTime,
}

impl Default for Pacing {
    fn default() -> Self {
        Pacing::LockStep { watchdog_ms: 2000 }
    }
}

/// Bring-up choices.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BringUpOptions {
    /// Reset communication first and wait for every boot-up; `false` only sends "enter
    /// pre-operational" (for drives known to be freshly booted).
    pub reset_communication: bool,
    /// How long to wait for boot-up messages, ms.
    pub boot_timeout_ms: u32,
    /// Write the soft limits, converted to counts, into the drives' 0x607D as a second line.
    pub write_position_limits: bool,
    /// How long a state walk (enable, disable, quick stop, fault reset) may take, ms of
    /// protocol time.
    pub state_timeout_ms: u32,
    /// How many times reset communication goes again to nodes whose boot-up was not heard,
    /// and NMT start to nodes whose feedback does not come (a lost command or answer).
    pub nmt_retries: u8,
}

impl Default for BringUpOptions {
    fn default() -> Self {
        BringUpOptions {
            reset_communication: true,
            boot_timeout_ms: 1000,
            write_position_limits: true,
            state_timeout_ms: 500,
            nmt_retries: 2,
        }
    }
}

/// Cycle details.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CycleOptions {
    /// Event timer of the status TPDO (statusword, current, error code), ms: it also goes
    /// out on every statusword change.
    pub status_event_timer_ms: u16,
    /// Inhibit time of the status TPDO in cycles: at most one per this many cycles, so a
    /// flickering statusword bit cannot flood the bus.
    pub status_inhibit_cycles: u16,
    /// Send every controlword again after this many cycles even when unchanged (0: never).
    /// An event-driven RPDO the drive missed (it was not yet Operational, its queue
    /// overflowed) is otherwise never repeated, and the state walk would stall.
    pub controlword_refresh_cycles: u32,
    /// Real time: how much of the period after SYNC the rig waits for feedback, percent.
    pub feedback_window_percent: u8,
    /// A sample older than this many cycles is stale (Encoder::sample errs).
    pub stale_after_cycles: u32,
    /// Lock-step: once some feedback of a cycle arrived, how long a quiet bus means the
    /// rest is not coming, µs of wall clock.
    pub lockstep_settle_us: u32,
    /// Real time: sleep to this long before each deadline, then busy-wait the rest, µs.
    /// tokio's timers fire up to 1 ms late, so 0 (sleep only) puts SYNC about 1 ms late
    /// every cycle; the default spins about half a millisecond per cycle on average.
    pub realtime_spin_us: u32,
}

impl Default for CycleOptions {
    fn default() -> Self {
        CycleOptions {
            status_event_timer_ms: 10,
            status_inhibit_cycles: 2,
            controlword_refresh_cycles: 50,
            feedback_window_percent: 75,
            stale_after_cycles: 10,
            lockstep_settle_us: 20_000,
            realtime_spin_us: 1100,
        }
    }
}

fn default_sdo_timeout_ms() -> u32 {
    200
}

fn default_sdo_retries() -> u8 {
    2
}

/// One rig bus: up to [`MAX_AXES`] drives in one mode, cycled together.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigBusConfig {
    /// Name for messages ("leader", "follower").
    pub name: String,
    /// The axes, in controller order.
    pub axes: Vec<AxisConfig>,
    /// The cyclic synchronous mode every drive runs (fixed at bring-up by the PDO layout).
    #[serde(with = "ModeDef")]
    pub mode: Mode,
    /// SYNC period, µs (also written to the drives' 0x1006, which they interpolate over).
    pub cycle_period_us: u32,
    /// PDO layout.
    #[serde(default)]
    pub layout: PdoLayout,
    /// Heartbeats.
    #[serde(default)]
    pub heartbeat: HeartbeatConfig,
    /// SDO answer timeout, ms.
    #[serde(default = "default_sdo_timeout_ms")]
    pub sdo_timeout_ms: u32,
    /// Bring-up: how many times a timed-out SDO transfer is sent again before bring-up
    /// fails (a lost request or answer; an abort is an answer and is never retried).
    #[serde(default = "default_sdo_retries")]
    pub sdo_retries: u8,
    /// Cycle pacing.
    #[serde(default)]
    pub pacing: Pacing,
    /// Identity every drive must report; `None`: any.
    #[serde(default)]
    pub identity: Option<ExpectedIdentity>,
    /// Bring-up choices.
    #[serde(default)]
    pub bring_up: BringUpOptions,
    /// Cycle details.
    #[serde(default)]
    pub cycle: CycleOptions,
    /// The drive family every drive must be (identity, modes, objects, PDO limits,
    /// units), checked before anything is sent and at bring-up; `None`: no profile.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile: Option<DriveProfile>,
}

impl RigBusConfig {
    /// A configuration with every default: packed layout, lock-step, host node 0x7F.
    pub fn new(name: impl Into<String>, axes: Vec<AxisConfig>, mode: Mode, period_us: u32) -> Self {
        RigBusConfig {
            name: name.into(),
            axes,
            mode,
            cycle_period_us: period_us,
            layout: PdoLayout::default(),
            heartbeat: HeartbeatConfig::default(),
            sdo_timeout_ms: default_sdo_timeout_ms(),
            sdo_retries: default_sdo_retries(),
            pacing: Pacing::default(),
            identity: None,
            bring_up: BringUpOptions::default(),
            cycle: CycleOptions::default(),
            profile: None,
        }
    }

    /// The SYNC period.
    pub fn cycle_period(&self) -> Duration {
        Duration::from_micros(self.cycle_period_us.into())
    }

    /// The SDO timeout.
    pub fn sdo_timeout(&self) -> Duration {
        Duration::from_millis(self.sdo_timeout_ms.into())
    }

    /// The node ids, in axis order (call after [`Self::validate`]).
    pub fn node_ids(&self) -> Vec<NodeId> {
        self.axes
            .iter()
            .filter_map(|a| NodeId::new(a.node_id))
            .collect()
    }

    /// Check everything a bring-up relies on; the error names the field and the axis.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |field: &str, why: String| {
            Err(ConfigError {
                bus: self.name.clone(),
                field: field.to_string(),
                why,
            })
        };
        if self.axes.is_empty() || self.axes.len() > MAX_AXES {
            return bad(
                "axes",
                format!("{} axes; a rig bus has 1 to {MAX_AXES}", self.axes.len()),
            );
        }
        if self.cycle_period_us < 100 {
            return bad(
                "cycle_period_us",
                format!("{} µs; at least 100", self.cycle_period_us),
            );
        }
        if self.sdo_timeout_ms == 0 {
            return bad("sdo_timeout_ms", "must be positive".into());
        }
        let hb = &self.heartbeat;
        if NodeId::new(hb.host_node_id).is_none() {
            return bad(
                "heartbeat.host_node_id",
                format!("{} is outside 1..=127", hb.host_node_id),
            );
        }
        for (name, period, timeout) in [
            ("host", hb.host_period_ms, hb.host_timeout_ms),
            ("drive", hb.drive_period_ms, hb.drive_timeout_ms),
        ] {
            if period == 0 || timeout <= period {
                return bad(
                    &format!("heartbeat.{name}_timeout_ms"),
                    format!(
                        "period {period} ms, timeout {timeout} ms: the period must be positive \
                         and the timeout longer than the period"
                    ),
                );
            }
        }
        if self.cycle.status_inhibit_cycles == 0 {
            return bad(
                "cycle.status_inhibit_cycles",
                "must be at least 1 (an event PDO without inhibit time can flood the bus)".into(),
            );
        }
        if self.cycle.feedback_window_percent == 0 || self.cycle.feedback_window_percent > 100 {
            return bad("cycle.feedback_window_percent", "must be 1..=100".into());
        }
        let mut seen = HashSet::new();
        for (i, a) in self.axes.iter().enumerate() {
            let field = |f: &str| format!("axes[{i}].{f}");
            if NodeId::new(a.node_id).is_none() {
                return bad(
                    &field("node_id"),
                    format!("{} is outside 1..=127", a.node_id),
                );
            }
            if a.node_id == hb.host_node_id {
                return bad(
                    &field("node_id"),
                    format!("{} is the host's own heartbeat id", a.node_id),
                );
            }
            if !seen.insert(a.node_id) {
                return bad(
                    &field("node_id"),
                    format!("node {} appears twice", a.node_id),
                );
            }
            if a.counts_per_revolution == 0 {
                return bad(&field("counts_per_revolution"), "must be positive".into());
            }
            if !a.load_per_motor_rad.is_finite() || a.load_per_motor_rad == 0.0 {
                return bad(
                    &field("load_per_motor_rad"),
                    format!("{} must be finite and non-zero", a.load_per_motor_rad),
                );
            }
            let l = a.soft_limits;
            if !(l.min.is_finite() && l.max.is_finite() && l.min < l.max) {
                return bad(
                    &field("soft_limits"),
                    format!("min {} must be below max {}", l.min, l.max),
                );
            }
            if !a.load_at_zero_count.is_finite() {
                return bad(&field("load_at_zero_count"), "must be finite".into());
            }
            if !(a.max_step.is_finite() && a.max_step > 0.0) {
                return bad(
                    &field("max_step"),
                    format!("{} must be positive", a.max_step),
                );
            }
            if a.max_effort.is_some_and(|e| !(e.is_finite() && e > 0.0)) {
                return bad(&field("max_effort"), "must be positive".into());
            }
        }
        Ok(())
    }
}
