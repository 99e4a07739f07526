//! The run configuration (`config/*.toml`): timing, both rigs and their buses, the
//! controller. Paths inside are relative to the file that names them. Errors name the file,
//! the key and what was expected.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use tether_models::stewart::trajectory::PAPER_FREQUENCY_HZ;

use serde::Deserialize;
use tether_drivers::cia402::{AxisConfig, DriveProfile, Pacing, RigBusConfig, SoftLimits};
use tether_firmware_sim::sim::config::{PlantDesc, SimRigConfig};
use tether_hal::axis::{AxisKind, Mode};
use tether_host::run::LoopPlacement;
use tether_host::teleop::{
    leader_no_load_leg_speed_m_s, DampingSettings, FileTrajectory, LeaderTrajectory,
    TeleopSettings, TrajectoryErrorKind, TrajectoryLimits,
};
use tether_models::plant::Plant;
use tether_models::stewart::{Geometry, LeaderRig, Workspace};

/// A configuration that could not be used: the rig files' error type, so every file
/// names its problems the same way (file, key, what was expected).
pub use tether_models::config::ConfigError;

/// How a rig's bus is reached.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Transport {
    /// The in-process virtual bus with the simulator in the same process (embedded default).
    InProcess,
    /// A SocketCAN interface (a real adapter, or vcan with `tether-sim` on the other end).
    Socketcan {
        /// Interface name, e.g. `can0`, `vcan0`.
        interface: String,
    },
    /// python-can's `udp_multicast` bus: a multicast group with `tether-sim` (or python-can
    /// tools) on the other end, no kernel CAN needed.
    UdpMulticast {
        /// Multicast group (default python-can's 239.74.163.2; IPv6 groups too).
        #[serde(default = "default_udp_group")]
        group: std::net::IpAddr,
        /// UDP port (default 43113). Two rigs on one group need two ports.
        #[serde(default = "default_udp_port")]
        port: u16,
        /// Interface to join on and send through (default: the routing table decides).
        #[serde(default)]
        interface: Option<String>,
        /// TTL / hop limit of sent datagrams (python-can's `hop_limit`, default 1: the
        /// local network only).
        #[serde(default = "default_hop_limit")]
        hop_limit: u32,
    },
}

fn default_udp_group() -> std::net::IpAddr {
    std::net::IpAddr::V4(tether_drivers::udp_multicast::DEFAULT_GROUP_V4)
}

fn default_udp_port() -> u16 {
    tether_drivers::udp_multicast::DEFAULT_PORT
}

fn default_hop_limit() -> u32 {
    tether_drivers::udp_multicast::DEFAULT_HOP_LIMIT
}

impl Transport {
    /// The bus this transport names, checked (a unicast group, port 0, a bad interface
    /// name); `Ok(None)` for the in-process bus. Errors say what is wrong, without the key.
    pub fn bus_spec(&self) -> Result<Option<tether_drivers::BusSpec>, String> {
        use tether_drivers::{BusSpec, UdpMulticastSpec};
        match self {
            Transport::InProcess => Ok(None),
            Transport::Socketcan { interface } => match BusSpec::parse(interface) {
                Ok(spec @ BusSpec::SocketCan { .. }) => Ok(Some(spec)),
                Ok(_) => Err(format!(
                    "`{interface}` is not a SocketCAN interface: write {{ kind = \"udp-multicast\", group = \"239.74.163.2\", port = 43113 }} for UDP multicast"
                )),
                Err(e) => Err(e.to_string()),
            },
            Transport::UdpMulticast {
                group,
                port,
                interface,
                hop_limit,
            } => {
                let mut spec = UdpMulticastSpec::new(*group, *port).map_err(|e| e.to_string())?;
                if let Some(i) = interface {
                    // The interface's name rules are the spec's: check them through it.
                    BusSpec::parse(i)
                        .ok()
                        .filter(|s| matches!(s, BusSpec::SocketCan { .. }))
                        .ok_or_else(|| format!("`{i}` is not an interface name"))?;
                    spec.interface = Some(i.clone());
                }
                spec.hop_limit = *hop_limit;
                Ok(Some(BusSpec::UdpMulticast(spec)))
            }
        }
    }
}

/// Pacing as written in the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PacingName {
    /// Each SYNC advances a lock-step simulator by one period: deterministic.
    LockStep,
    /// Wall-clock deadlines: hardware in the loop, or `tether-sim --mode real-time`.
    RealTime,
}

/// One rig's section.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigSection {
    /// The simulator description of this rig (plant file, drives, node ids), relative to
    /// the config file. The controller takes the rig's kinematics and unit scaling from it.
    pub sim: PathBuf,
    /// How the bus is reached.
    pub transport: Transport,
    /// Nominal bitrate, bit/s (for the bus-load figures).
    #[serde(default = "default_bitrate")]
    pub bitrate_bit_s: f64,
    /// Largest set-point change per cycle, m (leader) or rad (follower).
    pub max_step: f64,
    /// The drive profile every drive of this rig must match: the name of one shipped in
    /// `profiles/` (`"tether-sim"`) or a `.toml` file relative to the config file
    /// (`"../profiles/maxon-epos4.toml"`). Bring-up checks it before it sends anything and
    /// against what each drive reports.
    #[serde(default)]
    pub profile: Option<PathBuf>,
    /// The profile file, loaded by [`RunConfig::parse`].
    #[serde(skip)]
    pub drive_profile: Option<DriveProfile>,
}

fn default_bitrate() -> f64 {
    1e6
}

/// `[run]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    /// SYNC period, µs.
    pub period_us: u32,
    /// Each phase's duration, s.
    pub phase_duration_s: f64,
    /// Pacing.
    pub pacing: PacingName,
    /// Where the position loops run.
    #[serde(default = "default_placement")]
    pub placement: LoopPlacement,
    /// Output folder, relative to the config file unless absolute.
    pub output_dir: PathBuf,
    /// The λ policies to run the experiment with, one run each (fixed and adaptive, to
    /// compare them).
    pub dampings: Vec<DampingSettings>,
    /// What the leader follows in phase 1 (default: trajectory (80)). A file's trajectory
    /// must not outlast `phase_duration_s`; phase 1 holds its last sample (the neutral
    /// pose, at rest) until the phase ends.
    #[serde(default)]
    pub trajectory: TrajectorySpec,
    /// The most of a bus one cycle's steady traffic may take, % of its bitrate (wire time
    /// with worst-case stuffing over the SYNC period). A configuration above it is refused
    /// before anything starts: past 100 % the frames of one cycle run into the next.
    #[serde(default = "default_max_bus_load_percent")]
    pub max_bus_load_percent: f64,
}

fn default_max_bus_load_percent() -> f64 {
    100.0
}

/// `run.trajectory` as written in the file.
#[derive(Clone, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum TrajectorySpec {
    /// The paper's eq. 80.
    #[default]
    Paper,
    /// A CSV file (docs/trajectories.md), relative to the config file unless absolute.
    File {
        /// The file.
        path: PathBuf,
    },
}

fn default_placement() -> LoopPlacement {
    LoopPlacement::Drive
}

/// The whole file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Timing, outputs, λ policies.
    pub run: RunSection,
    /// The Stewart platform.
    pub leader: RigSection,
    /// The PUMA 560.
    pub follower: RigSection,
    /// The controller (damping is taken from `run.dampings`).
    #[serde(default)]
    pub teleop: TeleopSettings,
    /// Where the file was (paths resolve against its folder).
    #[serde(skip)]
    pub origin: PathBuf,
}

impl RunConfig {
    /// Load and check a configuration file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| {
            // The default `config/demo.toml` is relative: say where it was looked for.
            let source = match std::env::current_dir() {
                Ok(cwd) if path.is_relative() && source.kind() == std::io::ErrorKind::NotFound => {
                    std::io::Error::new(
                        source.kind(),
                        format!(
                            "{source} (looked for in {}: run from the repository root or pass \
                             --config FILE)",
                            cwd.display()
                        ),
                    )
                }
                _ => source,
            };
            ConfigError::Io {
                path: path.to_path_buf(),
                source,
            }
        })?;
        Self::parse(&text, path)
    }

    /// Parse a configuration text claiming to come from `origin`; the drive profiles it
    /// names are read relative to `origin`'s folder.
    pub fn parse(text: &str, origin: &Path) -> Result<Self, ConfigError> {
        let mut c: RunConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: origin.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })?;
        c.origin = origin.to_path_buf();
        let bad = |key: &str, expected: String| ConfigError::Invalid {
            path: origin.to_path_buf(),
            key: key.to_string(),
            expected,
        };
        if !(500..=100_000).contains(&c.run.period_us) {
            return Err(bad(
                "run.period_us",
                format!("500..=100000 µs, found {}", c.run.period_us),
            ));
        }
        if !(c.run.phase_duration_s.is_finite() && c.run.phase_duration_s > 1.0) {
            return Err(bad(
                "run.phase_duration_s",
                format!(
                    "a duration > 1 s (metrics skip the first second), found {}",
                    c.run.phase_duration_s
                ),
            ));
        }
        // Phase 2 starts the leader at neutral: with (80), phase 1 ends there only after
        // whole periods (5 s at 0.2 Hz); otherwise phase 2's first step is a jump larger
        // than max_step, refused mid-run with drives enabled. Refused here instead.
        let periods = c.run.phase_duration_s * PAPER_FREQUENCY_HZ;
        if c.run.trajectory == TrajectorySpec::Paper && (periods - periods.round()).abs() > 1e-9 {
            return Err(bad(
                "run.phase_duration_s",
                format!(
                    "whole periods of trajectory (80) ({} s each) so that phase 1 ends at the \
                     neutral pose phase 2 starts from, found {}",
                    1.0 / PAPER_FREQUENCY_HZ,
                    c.run.phase_duration_s
                ),
            ));
        }
        if !(c.run.max_bus_load_percent.is_finite()
            && c.run.max_bus_load_percent > 0.0
            && c.run.max_bus_load_percent <= 100.0)
        {
            return Err(bad(
                "run.max_bus_load_percent",
                format!(
                    "a share of the bus in (0, 100] %, found {}",
                    c.run.max_bus_load_percent
                ),
            ));
        }
        if c.run.dampings.is_empty() {
            return Err(bad("run.dampings", "at least one λ policy".into()));
        }
        for (rig, s) in [("leader", &c.leader), ("follower", &c.follower)] {
            if !(s.max_step.is_finite() && s.max_step > 0.0) {
                return Err(bad(
                    &format!("{rig}.max_step"),
                    format!("a step > 0, found {}", s.max_step),
                ));
            }
            if let Err(e) = s.transport.bus_spec() {
                return Err(bad(&format!("{rig}.transport"), e));
            }
            if !(s.bitrate_bit_s.is_finite() && s.bitrate_bit_s >= 10e3) {
                return Err(bad(
                    &format!("{rig}.bitrate_bit_s"),
                    format!("≥ 10000 bit/s, found {}", s.bitrate_bit_s),
                ));
            }
        }
        let leader = c.load_profile("leader", c.leader.profile.as_deref())?;
        let follower = c.load_profile("follower", c.follower.profile.as_deref())?;
        c.leader.drive_profile = leader;
        c.follower.drive_profile = follower;
        // The controller takes it from its settings (build_model); loaded and checked here,
        // before anything starts.
        c.teleop.trajectory = c.load_trajectory()?;
        Ok(c)
    }

    /// `run.trajectory`: eq. 80, or a file checked against the leader rig named by
    /// `leader.sim` (its workspace box and leg speeds).
    fn load_trajectory(&self) -> Result<LeaderTrajectory, ConfigError> {
        let TrajectorySpec::File { path } = &self.run.trajectory else {
            return Ok(LeaderTrajectory::Paper);
        };
        let bad = |expected: String| ConfigError::Invalid {
            path: self.origin.clone(),
            key: "run.trajectory.path".into(),
            expected,
        };
        let file = self.resolve(path);
        let text = std::fs::read_to_string(&file).map_err(|e| {
            bad(format!(
                "a trajectory file: {}: cannot read: {e}",
                file.display()
            ))
        })?;
        let rig = self.leader_rig()?;
        let limits = self.trajectory_limits(&rig);
        match FileTrajectory::parse(&text, &file.display().to_string(), &limits) {
            Ok(t) if self.run.phase_duration_s < t.duration_s() => Err(ConfigError::Invalid {
                path: self.origin.clone(),
                key: "run.phase_duration_s".into(),
                expected: format!(
                    "at least the duration of the trajectory {}, {} s (phase 1 must reach its \
                     last sample, the neutral pose phase 2 starts from), found {}",
                    file.display(),
                    t.duration_s(),
                    self.run.phase_duration_s
                ),
            }),
            Ok(t) => Ok(LeaderTrajectory::File(Arc::new(t))),
            Err(e) => {
                let why = match e.kind {
                    TrajectoryErrorKind::TooFast { .. } => format!(
                        "; the limit is the slower of leader.max_step per period, {:.4} m/s, and the \
                         legs' no-load speed at {} V, {:.4} m/s: space the samples further apart",
                        self.leader.max_step / self.period_s(),
                        rig.supply_v,
                        leader_no_load_leg_speed_m_s(&rig)
                    ),
                    _ => String::new(),
                };
                Err(bad(format!("a valid trajectory file: {e}{why}")))
            }
        }
    }

    /// The leader rig `leader.sim` describes; the error is the one bring-up would give.
    fn leader_rig(&self) -> Result<LeaderRig, ConfigError> {
        let bad = |expected: String| ConfigError::Invalid {
            path: self.origin.clone(),
            key: "leader.sim".into(),
            expected,
        };
        let sim =
            SimRigConfig::load(&self.resolve(&self.leader.sim)).map_err(|e| bad(e.to_string()))?;
        match sim.plant {
            PlantDesc::Leader(r) => Ok(*r),
            PlantDesc::Follower(_) => {
                Err(bad("a leader (Stewart) rig, found a follower rig".into()))
            }
        }
    }

    /// What a leader trajectory must respect on `rig`: its box, and legs no faster than
    /// the drivers' step clamp per period or the motors' no-load speed allow.
    fn trajectory_limits(&self, rig: &LeaderRig) -> TrajectoryLimits {
        TrajectoryLimits {
            workspace: Workspace::new(&rig.workspace),
            geometry: Geometry::new(&rig.geometry),
            max_leg_speed_m_s: (self.leader.max_step / self.period_s())
                .min(leader_no_load_leg_speed_m_s(rig)),
        }
    }

    /// The SYNC period, s.
    pub fn period_s(&self) -> f64 {
        self.run.period_us as f64 * 1e-6
    }

    /// `profile = "tether-sim"` names a profile shipped with Tether (`profiles/`, built
    /// in); a value with a `/` or ending in `.toml` is a file relative to this one.
    fn load_profile(
        &self,
        rig: &str,
        p: Option<&Path>,
    ) -> Result<Option<DriveProfile>, ConfigError> {
        let Some(p) = p else { return Ok(None) };
        let bad = |expected: String| ConfigError::Invalid {
            path: self.origin.clone(),
            key: format!("{rig}.profile"),
            expected,
        };
        let text = p.to_string_lossy();
        let loaded = if text.contains('/') || text.ends_with(".toml") {
            DriveProfile::load(&self.resolve(p))
        } else {
            match DriveProfile::builtin(&text) {
                Some(r) => r,
                None => {
                    let names: Vec<_> = DriveProfile::builtin_names().collect();
                    return Err(bad(format!(
                        "a profile shipped with Tether ({}) or a path to a .toml file, \
                         found \"{text}\"",
                        names.join(", ")
                    )));
                }
            }
        };
        loaded
            .map(Some)
            .map_err(|e| bad(format!("a valid drive profile: {e}")))
    }

    /// A path named in the file, resolved against the file's folder.
    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            lexically_normal(&self.origin.parent().unwrap_or(Path::new(".")).join(p))
        }
    }

    /// The pacing as the drivers take it.
    pub fn pacing(&self) -> Pacing {
        match self.run.pacing {
            PacingName::LockStep => Pacing::LockStep { watchdog_ms: 5000 },
            PacingName::RealTime => Pacing::RealTime,
        }
    }

    /// The drive mode the placement needs.
    pub fn mode(&self) -> Mode {
        match self.run.placement {
            LoopPlacement::Drive => Mode::Position,
            LoopPlacement::Host { .. } => Mode::Velocity,
        }
    }
}

/// A rig bus configuration from a plant's own transmission (its initial state fixes the
/// load position at count 0) and limits: what `tether demo` uses for the simulated rigs.
#[allow(clippy::too_many_arguments)] // every argument is one named property of the rig
pub fn rig_bus_from_plant<P: Plant>(
    name: &str,
    plant: &P,
    kind: AxisKind,
    node_ids: [u8; 6],
    counts_per_revolution: u32,
    limits: [(f64, f64); 6],
    max_step: f64,
    mode: Mode,
    period_us: u32,
    pacing: Pacing,
) -> RigBusConfig {
    let axes = (0..6)
        .map(|i| {
            let per = plant.axis_per_motor_rad(i);
            AxisConfig {
                node_id: node_ids[i],
                kind,
                counts_per_revolution,
                load_per_motor_rad: per,
                load_at_zero_count: plant.axis_position(i) - plant.motor_angle_rad(i) * per,
                soft_limits: SoftLimits {
                    min: limits[i].0,
                    max: limits[i].1,
                },
                max_step,
                max_effort: None,
            }
        })
        .collect();
    let mut c = RigBusConfig::new(name, axes, mode, period_us);
    c.pacing = pacing;
    // Lock-step: wait for every drive's feedback, however slow the simulator is (a VM under
    // software emulation needs tens of ms per cycle); a quiet bus of 20 ms would cut the
    // cycle short and make the run depend on the machine's speed. A dead drive still ends
    // the cycle after 1 s, and the watchdog catches a dead simulator.
    c.cycle.lockstep_settle_us = 1_000_000;
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    fn root() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
    }

    fn demo_with(leader_profile: &str) -> String {
        std::fs::read_to_string(root().join("config/demo.toml"))
            .unwrap()
            .replacen(
                "profile = \"tether-sim\"",
                &format!("profile = \"{leader_profile}\""),
                1,
            )
    }

    #[test]
    fn the_trajectory_is_eq_80_unless_a_file_is_named_relative_to_the_config() {
        let c = RunConfig::load(&root().join("config/demo.toml")).unwrap();
        assert_eq!(c.run.trajectory, TrajectorySpec::Paper);
        assert_eq!(c.teleop.trajectory, LeaderTrajectory::Paper);
        let text = demo_with("tether-sim")
            .replace(
                "pacing = \"lock-step\"",
                "pacing = \"lock-step\"\ntrajectory = { kind = \"file\", path = \"trajectories/circle.csv\" }",
            )
            .replace("phase_duration_s = 5.0", "phase_duration_s = 10.0");
        let c = RunConfig::parse(&text, &root().join("config/mine.toml")).unwrap();
        let LeaderTrajectory::File(f) = &c.teleop.trajectory else {
            panic!("{:?}", c.run.trajectory)
        };
        assert!(
            f.name().ends_with("config/trajectories/circle.csv"),
            "{}",
            f.name()
        );
        assert_eq!(f.duration_s(), 10.0);
    }

    #[test]
    fn the_shipped_configs_name_the_simulated_drive_profile() {
        for f in [
            "demo.toml",
            "vcan.toml",
            "hil-realtime.toml",
            "udp-multicast.toml",
        ] {
            let c = RunConfig::load(&root().join("config").join(f)).unwrap();
            for s in [&c.leader, &c.follower] {
                let p = s.drive_profile.as_ref().expect("a profile");
                assert_eq!(p.name, "tether-sim", "{f}");
            }
        }
    }

    #[test]
    fn a_udp_multicast_transport_takes_python_cans_defaults_and_is_checked() {
        use tether_drivers::BusSpec;
        let c = RunConfig::load(&root().join("config/udp-multicast.toml")).unwrap();
        let spec = |t: &Transport| match t.bus_spec().unwrap() {
            Some(BusSpec::UdpMulticast(u)) => u,
            other => panic!("{other:?}"),
        };
        assert_eq!(
            spec(&c.leader.transport).group,
            "239.74.163.2:43113".parse().unwrap()
        );
        assert_eq!(spec(&c.follower.transport).group.port(), 43114);
        let vcan = std::fs::read_to_string(root().join("config/vcan.toml")).unwrap();
        let origin = root().join("config/mine.toml");
        let with = |t: &str| {
            vcan.replacen(
                "transport = { kind = \"socketcan\", interface = \"vcan0\" }",
                &format!("transport = {t}"),
                1,
            )
        };
        let c = RunConfig::parse(&with("{ kind = \"udp-multicast\" }"), &origin).unwrap();
        let u = spec(&c.leader.transport);
        assert_eq!(u, tether_drivers::UdpMulticastSpec::default());
        let c = RunConfig::parse(
            &with("{ kind = \"udp-multicast\", group = \"ff15::1\", port = 5, interface = \"eth0\", hop_limit = 2 }"),
            &origin,
        )
        .unwrap();
        let u = spec(&c.leader.transport);
        assert_eq!(u.group, "[ff15::1]:5".parse().unwrap());
        assert_eq!((u.interface.as_deref(), u.hop_limit), (Some("eth0"), 2));
        for (t, says) in [
            (
                "{ kind = \"udp-multicast\", group = \"10.1.2.3\" }",
                "not a multicast group",
            ),
            ("{ kind = \"udp-multicast\", port = 0 }", "port 0"),
            (
                "{ kind = \"udp-multicast\", interface = \"a b\" }",
                "not an interface name",
            ),
            (
                "{ kind = \"socketcan\", interface = \"udp-multicast\" }",
                "kind = \"udp-multicast\"",
            ),
        ] {
            let e = RunConfig::parse(&with(t), &origin).unwrap_err().to_string();
            assert!(
                e.contains("key `leader.transport`") && e.contains(says),
                "{t}: {e}"
            );
        }
        let e = RunConfig::parse(&with("{ kind = \"udp-multicast\", ttl = 1 }"), &origin)
            .unwrap_err()
            .to_string();
        assert!(e.contains("ttl"), "{e}");
    }

    #[test]
    fn a_profile_path_is_relative_to_the_config_file() {
        let origin = root().join("config/mine.toml");
        let c = RunConfig::parse(&demo_with("../profiles/maxon-epos4.toml"), &origin).unwrap();
        assert_eq!(c.leader.drive_profile.unwrap().name, "maxon-epos4");
        assert_eq!(c.follower.drive_profile.unwrap().name, "tether-sim");
    }

    #[test]
    fn a_bad_profile_names_the_key_and_the_file() {
        let origin = root().join("config/mine.toml");
        let e = RunConfig::parse(&demo_with("epos5"), &origin)
            .unwrap_err()
            .to_string();
        assert!(e.contains("mine.toml: key `leader.profile`"), "{e}");
        assert!(
            e.contains("tether-sim, maxon-epos4") && e.contains("\"epos5\""),
            "{e}"
        );
        let e = RunConfig::parse(&demo_with("../profiles/none.toml"), &origin)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("key `leader.profile`") && e.contains("none.toml"),
            "{e}"
        );
        // A profile file's own error names that file and its key.
        let dir = std::env::temp_dir().join(format!("tether-profile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let bad = std::fs::read_to_string(root().join("profiles/tether-sim.toml"))
            .unwrap()
            .replace("max_entries = 8", "max_entries = 0");
        std::fs::write(dir.join("bad.toml"), bad).unwrap();
        let e = RunConfig::parse(&demo_with("bad.toml"), &dir.join("run.toml"))
            .unwrap_err()
            .to_string();
        std::fs::remove_dir_all(&dir).ok();
        assert!(e.contains("key `leader.profile`"), "{e}");
        assert!(
            e.contains("bad.toml: key `pdo.max_entries`: 1..=64, found 0"),
            "{e}"
        );
    }
}

/// `p` with `a/..` pairs taken out, without asking the file system: `config/../out/demo`
/// reads `out/demo`, as a person would write it. A leading `..` stays.
pub fn lexically_normal(p: &Path) -> PathBuf {
    use std::path::Component;
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir
                if matches!(out.components().next_back(), Some(Component::Normal(_))) =>
            {
                out.pop();
            }
            other => out.push(other),
        }
    }
    if out.as_os_str().is_empty() {
        out.push(".");
    }
    out
}

#[cfg(test)]
mod lexically_normal_tests {
    use super::lexically_normal;
    use std::path::Path;

    #[test]
    fn parent_steps_cancel_the_folder_before_them() {
        let n = |s: &str| lexically_normal(Path::new(s)).display().to_string();
        assert_eq!(n("config/../out/demo"), "out/demo");
        assert_eq!(n("./config/./demo.toml"), "config/demo.toml");
        assert_eq!(n("../x/../y"), "../y");
        assert_eq!(n("/a/b/../c"), "/a/c");
        assert_eq!(n("config/.."), ".");
    }
}
