//! Wiring: rig descriptions → bus configurations, transports, simulators; `demo` and `run`.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use anyhow::{anyhow, Context as _};
use serde::Serialize;
use tether_drivers::cia402::{bring_up, RigBusConfig};
use tether_drivers::{AnyBus, BusSpec, CanBus, SharedClock};
use tether_firmware_sim::sim::config::{BuiltRig, PlantDesc, SimRigConfig};
use tether_hal::axis::AxisKind;
use tether_hal::Instant;
use tether_host::run::{OverrunPolicy, RunPlan};
use tether_host::telemetry::RecordStats;
use tether_host::teleop::build_model;
use tether_models::puma::{FollowerPlant, FollowerRig};
use tether_models::stewart::{LeaderPlant, LeaderRig};

use crate::bus_log::LoggedBus;
use crate::config::{rig_bus_from_plant, RunConfig, Transport};
use crate::experiment::{self, Execution, ExperimentReport, FileRecord};
use crate::outcome::{conclude, report_outcome, HostSummary, Speed};
use crate::workers::{lock_step_options, sim_outcome, BusLog, PanicAt, SimFigures};
use crate::Failure;
use tether_firmware_sim::sim::stepped::{HandoffPolicy, SteppedBus};

/// Both rigs' descriptions, loaded and checked.
#[derive(Clone)]
struct Rigs {
    leader_sim: SimRigConfig,
    follower_sim: SimRigConfig,
    leader: LeaderRig,
    follower: FollowerRig,
}

fn load_rigs(cfg: &RunConfig) -> anyhow::Result<Rigs> {
    let load = |key: &str, p: &Path| {
        SimRigConfig::load(&cfg.resolve(p))
            .map_err(|e| anyhow!("{}: key `{key}`: {e}", cfg.origin.display()))
    };
    let leader_sim = load("leader.sim", &cfg.leader.sim)?;
    let follower_sim = load("follower.sim", &cfg.follower.sim)?;
    for (key, section, sim) in [
        ("leader.sim", &cfg.leader, &leader_sim),
        ("follower.sim", &cfg.follower, &follower_sim),
    ] {
        if section.transport == Transport::InProcess {
            check_whole_physics_steps(cfg, key, sim)?;
        }
    }
    let leader = match &leader_sim.plant {
        PlantDesc::Leader(r) => r.clone(),
        PlantDesc::Follower(_) => {
            return Err(anyhow!(
                "{}: key `leader.sim`: a leader (Stewart) rig, found a follower rig",
                cfg.origin.display()
            ))
        }
    };
    let follower = match &follower_sim.plant {
        PlantDesc::Follower(r) => r.clone(),
        PlantDesc::Leader(_) => {
            return Err(anyhow!(
                "{}: key `follower.sim`: a follower (PUMA) rig, found a leader rig",
                cfg.origin.display()
            ))
        }
    };
    let rigs = Rigs {
        leader_sim,
        follower_sim,
        leader: *leader,
        follower: *follower,
    };
    check_margins(&rigs)?;
    Ok(rigs)
}

/// The simulated drives step their loops and physics in `physics_step_s` and refuse a
/// cycle period 0x1006 between two steps at bring-up; in-process the same mismatch is found
/// here first, with the file and the keys to change.
fn check_whole_physics_steps(cfg: &RunConfig, key: &str, sim: &SimRigConfig) -> anyhow::Result<()> {
    let Err(steps) = sim.file.whole_steps_in(cfg.period_s()) else {
        return Ok(());
    };
    Err(anyhow!(
        "{}: key `run.period_us`: a whole number of `{key}`'s physics steps ({} µs), found {} µs \
         ({steps:.3} steps): the drives run their loops in those steps",
        cfg.origin.display(),
        sim.file.physics_step_s * 1e6,
        cfg.run.period_us,
    ))
}

/// The leader's soft limits: `margin_m` inside each leg's stroke end stops (the sim
/// file's `host.soft_limit_margin_m`).
pub fn leader_limits(r: &LeaderRig, margin_m: f64) -> [(f64, f64); 6] {
    [(
        r.actuator.min_length_m + margin_m,
        r.actuator.max_length_m - margin_m,
    ); 6]
}

/// The follower's soft limits: `margin_deg` inside each joint's hard stops (Table IV, in
/// the plant's frames; the sim file's `host.soft_limit_margin_deg`).
pub fn follower_limits(r: &FollowerRig, margin_deg: f64) -> [(f64, f64); 6] {
    core::array::from_fn(|i| {
        let j = &r.joints[i];
        (
            (j.min_deg + margin_deg).to_radians(),
            (j.max_deg - margin_deg).to_radians(),
        )
    })
}

/// A margin that leaves an axis no travel is refused, naming the sim file and the key.
fn check_margins(rigs: &Rigs) -> anyhow::Result<()> {
    let leader = leader_limits(&rigs.leader, rigs.leader_sim.file.host.leader_margin_m());
    let follower = follower_limits(
        &rigs.follower,
        rigs.follower_sim.file.host.follower_margin_deg(),
    );
    for (sim, key, limits) in [
        (&rigs.leader_sim, "host.soft_limit_margin_m", leader),
        (&rigs.follower_sim, "host.soft_limit_margin_deg", follower),
    ] {
        if let Some(axis) = limits.iter().position(|(lo, hi)| lo >= hi) {
            return Err(anyhow!(
                "{}: key `{key}`: a margin that leaves axis {} some travel between its soft \
                 limits, found none ({:.4} ≥ {:.4} in the axis' unit)",
                sim.origin.display(),
                axis + 1,
                limits[axis].0,
                limits[axis].1
            ));
        }
    }
    Ok(())
}

fn configs_for(cfg: &RunConfig, rigs: &Rigs) -> (RigBusConfig, RigBusConfig) {
    let lp = LeaderPlant::new(&rigs.leader);
    let fp = FollowerPlant::new(&rigs.follower);
    let mut leader = rig_bus_from_plant(
        "leader",
        &lp,
        AxisKind::Linear,
        rigs.leader_sim.file.node_ids,
        rigs.leader_sim.file.encoder_counts_per_rev,
        leader_limits(&rigs.leader, rigs.leader_sim.file.host.leader_margin_m()),
        cfg.leader.max_step,
        cfg.mode(),
        cfg.run.period_us,
        cfg.pacing(),
    );
    let mut follower = rig_bus_from_plant(
        "follower",
        &fp,
        AxisKind::Rotary,
        rigs.follower_sim.file.node_ids,
        rigs.follower_sim.file.encoder_counts_per_rev,
        follower_limits(
            &rigs.follower,
            rigs.follower_sim.file.host.follower_margin_deg(),
        ),
        cfg.follower.max_step,
        cfg.mode(),
        cfg.run.period_us,
        cfg.pacing(),
    );
    leader.profile = cfg.leader.drive_profile.clone();
    follower.profile = cfg.follower.drive_profile.clone();
    (leader, follower)
}

/// The two rig bus configurations a run configuration describes.
pub fn bus_configs(cfg: &RunConfig) -> anyhow::Result<(RigBusConfig, RigBusConfig)> {
    let rigs = load_rigs(cfg)?;
    let (l, f) = configs_for(cfg, &rigs);
    check_configs(&rigs, &l, &f)?;
    Ok((l, f))
}

/// The rule checks bring-up would make, made before anything starts; the error names the
/// sim file the offending value came from and the field.
fn check_configs(rigs: &Rigs, l: &RigBusConfig, f: &RigBusConfig) -> anyhow::Result<()> {
    for (sim, c) in [(&rigs.leader_sim, l), (&rigs.follower_sim, f)] {
        c.validate()
            .map_err(|e| anyhow!("{}: {e}", sim.origin.display()))?;
    }
    Ok(())
}

/// Both buses' budgets, checked against `run.max_bus_load_percent`: a configuration whose
/// steady traffic does not fit a bus is refused, naming the file and the key; what only
/// the worst case exceeds comes back as warnings.
pub fn checked_budgets(
    cfg: &RunConfig,
    (l, f): (&RigBusConfig, &RigBusConfig),
) -> anyhow::Result<(Vec<crate::busload::BusBudget>, Vec<String>)> {
    let mut budgets = Vec::new();
    let mut warnings = Vec::new();
    for (c, bitrate) in [
        (l, cfg.leader.bitrate_bit_s),
        (f, cfg.follower.bitrate_bit_s),
    ] {
        let b = crate::busload::budget(c, bitrate).map_err(anyhow::Error::msg)?;
        match crate::busload::verdict(&b, cfg.run.max_bus_load_percent) {
            Ok(w) => warnings.extend(w),
            Err(why) => {
                return Err(anyhow!(
                    "{}: key `run.period_us`: {why}",
                    cfg.origin.display()
                ))
            }
        }
        budgets.push(b);
    }
    Ok((budgets, warnings))
}

/// What a run writes into its output folder: the files of an earlier run there are
/// removed first, so that a folder holds one run only (an interrupted run would otherwise
/// leave its partial files beside an earlier run's complete ones).
const RUN_FILES: &[(&str, &str)] = &[
    ("metrics.json", ""),
    ("summary.json", ""),
    ("timing.json", ""),
    ("fig7-", ".png"),
    ("fig7-", ".svg"),
    ("telemetry-", ".csv"),
    ("bus-", ".log"),
];

fn is_run_file(name: &str) -> bool {
    RUN_FILES.iter().any(|(start, end)| {
        if end.is_empty() {
            name == *start
        } else {
            name.len() > start.len() + end.len() && name.starts_with(start) && name.ends_with(end)
        }
    })
}

/// Remove an earlier run's files from `dir` (only those, never anything else a user keeps
/// there); how many were removed.
fn clear_previous_run(dir: &Path) -> anyhow::Result<usize> {
    let mut removed = 0;
    let entries =
        std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))?;
    for e in entries {
        let e = e.with_context(|| format!("cannot list {}", dir.display()))?;
        let is_file = e.file_type().map(|t| t.is_file()).unwrap_or(false);
        let name = e.file_name();
        if is_file && name.to_str().is_some_and(is_run_file) {
            std::fs::remove_file(e.path()).with_context(|| {
                format!("cannot remove an earlier run's {}", e.path().display())
            })?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// The output folder, created and holding no earlier run's files: the first thing a run
/// leaves on disk, so it is made only once every input checked out.
fn out_dir(cfg: &RunConfig, out: Option<PathBuf>) -> anyhow::Result<PathBuf> {
    let dir = match out {
        Some(d) => crate::config::lexically_normal(&d),
        None => cfg.resolve(&cfg.run.output_dir),
    };
    std::fs::create_dir_all(&dir)
        .with_context(|| format!("cannot create the output folder {}", dir.display()))?;
    let removed = clear_previous_run(&dir)?;
    if removed > 0 {
        tracing::info!(folder = %dir.display(), removed, "removed an earlier run's files");
    }
    Ok(dir)
}

/// The run's timing: the enable time-out is the longer of the two rig files'
/// `host.enable_timeout_s`, in whole SYNC periods (both rigs are enabled together).
fn plan(cfg: &RunConfig, rigs: &Rigs) -> RunPlan {
    let period_s = cfg.run.period_us as f64 * 1e-6;
    let timeout_s = rigs
        .leader_sim
        .file
        .host
        .enable_timeout_s
        .max(rigs.follower_sim.file.host.enable_timeout_s);
    RunPlan {
        period_s,
        phase_duration_s: cfg.run.phase_duration_s,
        // Less a hair, so that 1 s / 2 ms is 500 periods, not 501 by a rounding error.
        enable_timeout_cycles: (timeout_s / period_s - 1e-9).ceil().max(1.0) as usize,
        placement: cfg.run.placement,
    }
}

#[derive(Serialize)]
struct BusFigures {
    rig: String,
    frames: u64,
    nominal_bits: u64,
    log: RecordStats,
}

/// `metrics.json` of `demo` and `run` alike: the deterministic figures of a completed run.
#[derive(Serialize)]
struct RunMetrics {
    config: PathBuf,
    pacing: &'static str,
    experiment: ExperimentReport,
    simulators: Vec<(String, SimFigures)>,
    buses: Vec<BusFigures>,
    bus_budget: Vec<crate::busload::BusBudget>,
}

/// What `demo` and `run` take beyond the configuration.
#[derive(Clone, Copy, Debug)]
pub struct Options {
    /// Progress bars.
    pub progress: bool,
    /// What a cycle that starts a SYNC period late does.
    pub overrun: OverrunPolicy,
    /// Panic a simulator (a test of the exit paths; `demo` only).
    pub inject_panic: Option<PanicAt>,
    /// Whether the follower's physics gets a thread of its own (`demo` only).
    pub physics_thread: PhysicsThread,
}

/// `tether demo --physics-thread`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PhysicsThread {
    /// With two or more CPUs, and then only while it pays: the host's waits for it are
    /// measured, and when other processes hold the cores the physics runs on the host's
    /// thread again for a while.
    Auto,
    /// Every SYNC period.
    On,
    /// Never: everything on one thread.
    Off,
}

impl PhysicsThread {
    /// The stepper's policy, or none (one thread).
    fn policy(self) -> Option<HandoffPolicy> {
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        match self {
            PhysicsThread::Auto if cpus >= 2 => Some(HandoffPolicy::Adaptive),
            PhysicsThread::Auto | PhysicsThread::Off => None,
            PhysicsThread::On => Some(HandoffPolicy::Always),
        }
    }
}

impl Options {
    fn settings(&self) -> experiment::Settings {
        experiment::Settings {
            show_progress: self.progress,
            overrun: self.overrun,
        }
    }
}

/// What the host part of a run left: the execution and each rig's figures, or why the
/// rigs never came up.
pub type HostPart = anyhow::Result<(Execution, Vec<HostSummary>)>;

/// Bring both rigs up and run the experiment; their figures whatever the outcome.
#[allow(clippy::too_many_arguments)] // one call per command; pairs are leader, follower
async fn host_part<A: CanBus, B: CanBus>(
    (lbus, fbus): (A, B),
    (lcfg, fcfg): (RigBusConfig, RigBusConfig),
    (lclock, fclock): (SharedClock, SharedClock),
    cfg: &RunConfig,
    rigs: &Rigs,
    out: &Path,
    settings: experiment::Settings,
    stop: Arc<AtomicBool>,
) -> HostPart {
    let (l, f) = tokio::join!(bring_up(lbus, lcfg, lclock), bring_up(fbus, fcfg, fclock));
    let mut leader = l.context("leader bring-up")?;
    let mut follower = f.context("follower bring-up")?;
    // A drive whose feedback stays away as long as a sample may be old is lost: the run
    // stops in that many SYNC periods instead of the heartbeat timeout.
    leader.set_lost_after_missing_cycles(leader.config().cycle.stale_after_cycles);
    follower.set_lost_after_missing_cycles(follower.config().cycle.stale_after_cycles);
    let model = build_model(&rigs.leader, &rigs.follower, &cfg.teleop);
    let exec = experiment::execute(
        &mut leader,
        &mut follower,
        &model,
        &cfg.run.dampings,
        &plan(cfg, rigs),
        out,
        stop,
        settings,
    )
    .await;
    let hosts = vec![
        HostSummary::of("leader", &leader),
        HostSummary::of("follower", &follower),
    ];
    Ok((exec, hosts))
}

/// The buses' budgets; a run that does not fit is bad input. Worst-case warnings go to
/// stderr.
fn budgets_or_refuse(
    cfg: &RunConfig,
    configs: (&RigBusConfig, &RigBusConfig),
) -> Result<Vec<crate::busload::BusBudget>, Failure> {
    let (budgets, warnings) = checked_budgets(cfg, configs).map_err(Failure::BadInput)?;
    for w in warnings {
        eprintln!("tether: note: {w}");
    }
    Ok(budgets)
}

/// `tether demo`.
pub async fn demo(
    path: &Path,
    out: Option<PathBuf>,
    o: Options,
    stop: Arc<AtomicBool>,
) -> Result<(), Failure> {
    // Every input is checked before anything starts: a bad one leaves no folder behind
    // and puts no frame on a bus.
    let cfg = RunConfig::load(path).map_err(|e| Failure::BadInput(e.into()))?;
    for (rig, s) in [("leader", &cfg.leader), ("follower", &cfg.follower)] {
        if s.transport != Transport::InProcess {
            return Err(Failure::BadInput(anyhow!(
                "{}: key `{rig}.transport`: `demo` runs the in-process simulator ({{ kind = \"in-process\" }}); use `tether run` for SocketCAN",
                path.display()
            )));
        }
    }
    let rigs = load_rigs(&cfg).map_err(Failure::BadInput)?;
    let (leader_cfg, follower_cfg) = configs_for(&cfg, &rigs);
    check_configs(&rigs, &leader_cfg, &follower_cfg).map_err(Failure::BadInput)?;
    let budget = budgets_or_refuse(&cfg, (&leader_cfg, &follower_cfg))?;
    let (BuiltRig::Leader(leader_rig), BuiltRig::Follower(follower_rig)) = (
        rigs.leader_sim
            .build()
            .map_err(|e| Failure::BadInput(anyhow!("{e}")))?,
        rigs.follower_sim
            .build()
            .map_err(|e| Failure::BadInput(anyhow!("{e}")))?,
    ) else {
        return Err(Failure::BadInput(anyhow!(
            "the leader and follower simulator files describe the wrong rigs"
        )));
    };
    let out = out_dir(&cfg, out).map_err(Failure::BadInput)?;

    // Each rig's simulator behind an in-memory bus the host steps: one thread, no
    // hand-offs, the frames a function of the frame sequence alone.
    let llog = BusLog::create(&out.join("bus-leader.log"), "vcan0").map_err(Failure::Run)?;
    let flog = BusLog::create(&out.join("bus-follower.log"), "vcan1").map_err(Failure::Run)?;
    let lbus = SteppedBus::new(
        "leader/host",
        leader_rig,
        lock_step_options(&rigs.leader_sim.file.faults),
        Some(llog.tap()),
    );
    let fbus = SteppedBus::new(
        "follower/host",
        follower_rig,
        lock_step_options(&rigs.follower_sim.file.faults),
        Some(flog.tap()),
    );
    let fbus = match o.physics_thread.policy() {
        Some(policy) => fbus
            .with_physics_thread("follower-physics", policy)
            .map_err(|e| Failure::Run(anyhow!("cannot start the physics thread: {e}")))?,
        None => fbus,
    };
    let panic_at = |leader: bool| {
        o.inject_panic
            .filter(|p| p.leader == leader)
            .map(|p| Instant::from_secs_f64(p.at_s))
    };
    if let Some(t) = panic_at(true) {
        lbus.panic_at(t);
    }
    if let Some(t) = panic_at(false) {
        fbus.panic_at(t);
    }
    let (lclock, fclock) = (lbus.clock(), fbus.clock());
    let started = std::time::Instant::now();
    let host = host_part(
        (&lbus, &fbus),
        (leader_cfg, follower_cfg),
        (Arc::new(lclock.clone()), Arc::new(fclock)),
        &cfg,
        &rigs,
        &out,
        o.settings(),
        stop,
    )
    .await;
    let wall_s = started.elapsed().as_secs_f64();
    let simulated_s = tether_drivers::Clock::now(&lclock).as_secs_f64();

    // Wind down on every path: each simulator takes every frame the host sent and sends
    // what its physics queued, so the traffic, and with it metrics.json, ends the same way
    // every run; then the logs are closed.
    let mut errors = Vec::new();
    let mut sims = Vec::new();
    let mut sim_figures = Vec::new();
    for (s, fig) in [
        sim_outcome("leader", lbus.finish()),
        sim_outcome("follower", fbus.finish()),
    ] {
        errors.extend(s.error.clone());
        sim_figures.extend(fig.map(|f| (s.rig.clone(), f)));
        sims.push(s);
    }
    let mut logs = Vec::new();
    for (file, log) in [("bus-leader.log", &llog), ("bus-follower.log", &flog)] {
        match log.finish() {
            Ok(lines) => logs.push(FileRecord {
                file: file.into(),
                lines,
            }),
            Err(e) => errors.push(format!("{file}: {e}")),
        }
    }
    // The simulators' failures are root causes (a dead simulator stalls the host): first.
    let (mut summary, report) = conclude(host, errors);
    summary.simulators = sims;
    summary.bus_logs = logs;
    let (on_thread, here) = fbus.physics_split();
    summary.speed = Some(Speed {
        simulated_s,
        wall_s,
        real_time_factor: simulated_s / wall_s.max(1e-9),
        follower_physics_periods_on_thread: on_thread,
        follower_physics_periods_here: here,
    });
    if let Some(report) = report {
        let bus_fig = |name: &str, s: tether_drivers::BusStats, log: RecordStats| BusFigures {
            rig: name.into(),
            frames: s.tx_frames,
            nominal_bits: s.tx_bits.nominal,
            log,
        };
        let log_of = |k: usize| summary.bus_logs.get(k).map(|f| f.lines).unwrap_or_default();
        let metrics = RunMetrics {
            config: path.to_path_buf(),
            pacing: "lock-step",
            simulators: sim_figures,
            buses: vec![
                bus_fig("leader", lbus.wire_stats(), log_of(0)),
                bus_fig("follower", fbus.wire_stats(), log_of(1)),
            ],
            bus_budget: budget,
            experiment: report,
        };
        experiment::write_metrics(&out.join("metrics.json"), &metrics).map_err(Failure::Run)?;
        experiment::write_metrics(&out.join("timing.json"), &metrics.experiment.timing)
            .map_err(Failure::Run)?;
        print_summary(&metrics.experiment, &metrics.simulators, &out);
        let threads = match (on_thread, here) {
            (0, _) => "one thread".to_string(),
            (t, 0) => format!("the follower's physics on a thread of its own ({t} periods)"),
            (t, h) => format!(
                "the follower's physics on a thread of its own for {t} periods, here for {h}"
            ),
        };
        println!(
            "simulated {simulated_s:.1} s in {wall_s:.2} s wall: {:.1}x real time, {threads} (summary.json `speed`)",
            simulated_s / wall_s.max(1e-9)
        );
    }
    report_outcome(&summary, &out)
}

fn print_summary(report: &ExperimentReport, sims: &[(String, SimFigures)], out: &Path) {
    println!("{}", experiment::table(report));
    for (name, s) in sims {
        println!(
            "{name:>8} plant: peak motor speed {:.0} rpm, peak current {:.2} A, peak voltage {:.1} V, {} hard-stop steps",
            s.peak_motor_speed_rpm, s.peak_current_a, s.peak_voltage_v, s.hard_stop_steps
        );
        if s.limits.reached.is_empty() {
            println!("{name:>8} limits: none reached");
        }
        for r in &s.limits.reached {
            println!("{name:>8} limits: {r}");
        }
    }
    println!(
        "outputs in {}: metrics.json, timing.json, summary.json, fig7-*.png/svg, telemetry-*.csv, bus-*.log",
        out.display()
    );
}

mod timing_report;
/// `tether run`: the experiment over SocketCAN or UDP multicast. It writes what `demo`
/// writes, in the same layout; its bus logs hold the host's view of each bus (what it sent
/// and received).
pub async fn run(
    path: &Path,
    out: Option<PathBuf>,
    o: Options,
    stop: Arc<AtomicBool>,
) -> Result<(), Failure> {
    let cfg = RunConfig::load(path).map_err(|e| Failure::BadInput(e.into()))?;
    let spec = |rig: &str, t: &Transport| -> Result<BusSpec, Failure> {
        match t.bus_spec() {
            Ok(Some(spec)) => Ok(spec),
            Ok(None) => Err(Failure::BadInput(anyhow!(
                "{}: key `{rig}.transport`: `run` talks to buses across processes ({{ kind = \"socketcan\", interface = \"vcan0\" }} or {{ kind = \"udp-multicast\", group = \"239.74.163.2\", port = 43113 }}); use `tether demo` for the in-process simulator",
                path.display()
            ))),
            Err(e) => Err(Failure::BadInput(anyhow!(
                "{}: key `{rig}.transport`: {e}",
                path.display()
            ))),
        }
    };
    let (ls, fs) = (
        spec("leader", &cfg.leader.transport)?,
        spec("follower", &cfg.follower.transport)?,
    );
    let rigs = load_rigs(&cfg).map_err(Failure::BadInput)?;
    let (leader_cfg, follower_cfg) = configs_for(&cfg, &rigs);
    check_configs(&rigs, &leader_cfg, &follower_cfg).map_err(Failure::BadInput)?;
    let budget = budgets_or_refuse(&cfg, (&leader_cfg, &follower_cfg))?;
    // Nothing has started yet: a bus that cannot be opened is bad input, its message the fix.
    let lsock = AnyBus::open(&ls).map_err(|e| Failure::BadInput(anyhow!("{e}")))?;
    let fsock = AnyBus::open(&fs).map_err(|e| Failure::BadInput(anyhow!("{e}")))?;
    if ls == fs {
        return Err(Failure::BadInput(anyhow!(
            "{}: both rigs' transports name {ls}: give each rig its own bus (for udp-multicast another port will do)",
            path.display()
        )));
    }
    let out = out_dir(&cfg, out).map_err(Failure::BadInput)?;
    let clock: SharedClock = Arc::new(tether_drivers::MonotonicClock);
    let logged = |bus, file: &str, iface: &str| {
        LoggedBus::new(bus, &out.join(file), iface, clock.clone())
            .map_err(|e| Failure::Run(anyhow!("{e}")))
    };
    let (li, fi) = (lsock.name().to_owned(), fsock.name().to_owned());
    let lbus = logged(lsock, "bus-leader.log", &li)?;
    let fbus = logged(fsock, "bus-follower.log", &fi)?;
    let host = host_part(
        (&lbus, &fbus),
        (leader_cfg, follower_cfg),
        (clock.clone(), clock.clone()),
        &cfg,
        &rigs,
        &out,
        o.settings(),
        stop,
    )
    .await;
    let mut errors = Vec::new();
    let mut logs = Vec::new();
    for (file, bus) in [("bus-leader.log", &lbus), ("bus-follower.log", &fbus)] {
        match bus.finish() {
            Ok(lines) => logs.push(FileRecord {
                file: file.into(),
                lines,
            }),
            Err(e) => errors.push(format!("{file}: {e}")),
        }
    }
    let (mut summary, report) = conclude(host, errors);
    summary.bus_logs = logs;
    if let Some(report) = report {
        let bus_fig = |name: &str, bus: &LoggedBus<AnyBus>, log: RecordStats| {
            // The host's socket sees every frame on the bus: its own sends and the rest.
            let s = bus.stats();
            BusFigures {
                rig: name.into(),
                frames: s.tx_frames + s.rx_frames,
                nominal_bits: s.tx_bits.nominal + s.rx_bits.nominal,
                log,
            }
        };
        let log_of = |k: usize| summary.bus_logs.get(k).map(|f| f.lines).unwrap_or_default();
        let metrics = RunMetrics {
            config: path.to_path_buf(),
            pacing: match cfg.run.pacing {
                crate::config::PacingName::LockStep => "lock-step",
                crate::config::PacingName::RealTime => "real-time",
            },
            simulators: Vec::new(),
            buses: vec![
                bus_fig("leader", &lbus, log_of(0)),
                bus_fig("follower", &fbus, log_of(1)),
            ],
            bus_budget: budget,
            experiment: report,
        };
        experiment::write_metrics(&out.join("metrics.json"), &metrics).map_err(Failure::Run)?;
        experiment::write_metrics(&out.join("timing.json"), &metrics.experiment.timing)
            .map_err(Failure::Run)?;
        print_summary(&metrics.experiment, &[], &out);
        timing_report::print(&metrics.experiment.timing);
    }
    report_outcome(&summary, &out)
}
