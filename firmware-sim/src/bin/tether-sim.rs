//! `tether-sim`: the simulated hardware process. Six CiA 402 drive firmwares on a plant
//! model per rig, on a SocketCAN interface (vcan or real) or a UDP multicast group
//! (python-can's `udp_multicast`), in lock-step or real time.
//!
//! ```text
//! tether-sim --rig leader --bus vcan0
//! tether-sim --leader-bus vcan0 --follower-bus vcan1 --mode real-time
//! tether-sim --rig leader=vcan0 --rig follower=vcan1 --silent-node follower:3@2.5
//! tether-sim --rig-file my-leader-sim.toml --bus can0 --mode real-time
//! tether-sim --leader-bus udp-multicast:239.74.163.2:43113 --follower-bus udp-multicast:239.74.163.2:43114
//! ```
//!
//! Exit codes: 0 stopped by SIGINT/SIGTERM after a clean run, 1 runtime failure (the bus
//! failed, real time fell behind), 2 bad input (arguments, rig file, missing interface,
//! lock-step without a SYNC period).
//!
//! Logging: `RUST_LOG` or `-v`/`-vv`/`-vvv` on stderr (warnings only by default).
//! `TETHER_CHECK_ARGS=1` parses the arguments, prints `arguments accepted` and exits 0
//! without opening anything (how the docs' commands are checked as written).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{anyhow, bail, Context};
use clap::Parser;
use tether_drivers::{AnyBus, BusSpec, CanBus};
use tether_firmware_sim::sim::config::{
    BuiltRig, FaultPlan, RigKind, SimRigConfig, TimedNode, DEFAULT_DROP_SEED,
};
use tether_firmware_sim::sim::rig::SimRig;
use tether_firmware_sim::sim::runner::{
    self, Mode, RunOptions, RunnerEvent, RunnerStats, SimError, SimReport,
};
use tether_hal::time::Duration;
use tether_models::plant::Plant;
use tokio::sync::watch;

const AFTER_HELP: &str = "\
Examples:
  tether-sim --rig leader --bus vcan0
  tether-sim --leader-bus vcan0 --follower-bus vcan1 --mode real-time
  tether-sim --rig leader=vcan0 --silent-node 3@2.5 --drop-rate 0.01
  tether-sim --leader-bus udp-multicast:239.74.163.2:43113 --follower-bus udp-multicast:239.74.163.2:43114

A BUS is a SocketCAN interface (vcan0, can0) or python-can's udp_multicast group:
udp-multicast (239.74.163.2:43113), udp-multicast:GROUP:PORT, udp-multicast:[IPV6]:PORT,
each with an optional @IFACE. Two rigs need two buses (another port will do).

Fault flags take ID[@T] (T: seconds of simulated time, default 0); with two rigs, prefix
the rig (follower:3@2.5) or the fault applies to both.
Exit codes: 0 ok, 1 runtime failure, 2 bad input.";

/// The simulated hardware process: drive firmwares on plant models, on a CAN bus.
#[derive(Debug, Parser)]
#[command(name = "tether-sim", version, after_help = AFTER_HELP)]
struct Cli {
    /// Rig to simulate, `leader` or `follower`, optionally with its bus (`leader=vcan0`).
    /// Repeatable.
    #[arg(long = "rig", value_name = "NAME[=BUS]")]
    rigs: Vec<String>,
    /// Bus of the one rig given without `=BUS`: a SocketCAN interface or `udp-multicast[:GROUP:PORT]`.
    #[arg(long, value_name = "BUS")]
    bus: Option<String>,
    /// Run the leader on this bus.
    #[arg(long, value_name = "BUS")]
    leader_bus: Option<String>,
    /// Run the follower on this bus.
    #[arg(long, value_name = "BUS")]
    follower_bus: Option<String>,
    /// A sim rig description replacing the built-in one of the kind it names (its `rig`
    /// key). Repeatable; alone it also selects that rig.
    #[arg(long = "rig-file", value_name = "PATH")]
    rig_files: Vec<PathBuf>,
    /// What moves simulated time.
    #[arg(long, default_value = "lock-step", value_name = "lock-step|real-time")]
    mode: Mode,
    /// Lock-step: SYNC period to use while the drives' 0x1006 is 0, ms (a whole number of
    /// the rig's physics steps, as the drives require of 0x1006).
    #[arg(long = "period-ms", value_name = "MS")]
    period_ms: Option<f64>,
    /// Node stops answering (and driving) at time T.
    #[arg(long = "silent-node", value_name = "[RIG:]ID[@T]")]
    silent: Vec<String>,
    /// Node's encoder freezes at time T.
    #[arg(long = "encoder-stuck", value_name = "[RIG:]ID[@T]")]
    encoder_stuck: Vec<String>,
    /// Node's current sense reads full scale from time T (over-current trip).
    #[arg(long = "over-current", value_name = "[RIG:]ID[@T]")]
    over_current: Vec<String>,
    /// Drop frames at this rate (0–1), both directions, seeded.
    #[arg(long = "drop-rate", value_name = "P")]
    drop_rate: Option<f64>,
    /// Seed of the frame drops.
    #[arg(long = "drop-seed", value_name = "N")]
    drop_seed: Option<u64>,
    /// Real time: physics catches up with the wall clock this often, ms.
    #[arg(long = "slice-ms", default_value_t = 0.5, value_name = "MS")]
    slice_ms: f64,
    /// Real time: fail when the simulation lags the wall clock by more than this, ms.
    #[arg(long = "max-lag-ms", default_value_t = 250.0, value_name = "MS")]
    max_lag_ms: f64,
    /// More log output on stderr: -v info, -vv debug, -vvv trace (`RUST_LOG` overrides).
    #[arg(short, long, action = clap::ArgAction::Count)]
    verbose: u8,
}

struct Planned {
    kind: RigKind,
    bus: BusSpec,
    config: SimRigConfig,
}

fn positive_ms(name: &str, ms: f64) -> anyhow::Result<Duration> {
    if !(ms.is_finite() && ms > 0.0) {
        bail!("--{name} must be a positive number of milliseconds, got {ms}");
    }
    Ok(Duration::from_nanos((ms * 1e6).round() as u64))
}

/// The drives refuse a cycle period 0x1006 between two physics steps (their loops run in
/// those steps); the fallback period is held to the same rule.
fn whole_physics_steps(period: Duration, config: &SimRigConfig) -> anyhow::Result<()> {
    let steps = match config.file.whole_steps_in(period.as_secs_f64()) {
        Ok(_) => return Ok(()),
        Err(steps) => steps,
    };
    bail!(
        "--period-ms {} must be a whole number of the {} rig's physics steps ({} ms, \
         physics_step_s in {}), found {steps:.3} steps",
        period.as_secs_f64() * 1e3,
        config.kind().name(),
        config.file.physics_step_s * 1e3,
        config.origin.display()
    )
}

/// `[RIG:]ID[@T]`.
fn parse_fault(s: &str) -> anyhow::Result<(Option<RigKind>, TimedNode)> {
    let (rig, rest) = match s.split_once(':') {
        Some((r, rest)) => (Some(r.parse::<RigKind>().map_err(|e| anyhow!(e))?), rest),
        None => (None, s),
    };
    let node = rest.parse::<TimedNode>().map_err(|e| anyhow!(e))?;
    Ok((rig, node))
}

fn plan(cli: &Cli) -> anyhow::Result<Vec<Planned>> {
    let mut files = Vec::new();
    for path in &cli.rig_files {
        let c = SimRigConfig::load(path)?;
        if files.iter().any(|f: &SimRigConfig| f.kind() == c.kind()) {
            bail!("two --rig-file descriptions of the {} rig", c.kind().name());
        }
        files.push(c);
    }
    let mut wanted: Vec<(RigKind, Option<String>)> = Vec::new();
    for r in &cli.rigs {
        let (name, bus) = match r.split_once('=') {
            Some((n, b)) => (n, Some(b.to_owned())),
            None => (r.as_str(), None),
        };
        let kind = name
            .parse::<RigKind>()
            .map_err(|e| anyhow!("--rig {r}: {e}"))?;
        wanted.push((kind, bus));
    }
    for (kind, bus) in [
        (RigKind::Leader, &cli.leader_bus),
        (RigKind::Follower, &cli.follower_bus),
    ] {
        if let Some(b) = bus {
            wanted.push((kind, Some(b.clone())));
        }
    }
    if wanted.is_empty() {
        wanted = files.iter().map(|f| (f.kind(), None)).collect();
    }
    if wanted.is_empty() {
        bail!("no rig to simulate: give --rig leader|follower (and --bus), --leader-bus / --follower-bus, or --rig-file");
    }
    let unbused = wanted.iter().filter(|(_, b)| b.is_none()).count();
    let mut out: Vec<Planned> = Vec::new();
    for (kind, bus) in wanted {
        if out.iter().any(|p| p.kind == kind) {
            bail!("the {} rig is given twice", kind.name());
        }
        let bus = match (bus, &cli.bus) {
            (Some(b), _) => b,
            (None, Some(b)) if unbused == 1 => b.clone(),
            (None, Some(_)) => {
                bail!("--bus names one bus but several rigs lack one: use --rig NAME=BUS")
            }
            (None, None) => bail!(
                "no bus for the {} rig: give --bus BUS or --rig {}=BUS",
                kind.name(),
                kind.name()
            ),
        };
        if bus.is_empty() {
            bail!("empty bus name for the {} rig", kind.name());
        }
        let bus = BusSpec::parse(&bus).with_context(|| format!("the {} rig", kind.name()))?;
        if let Some(other) = out.iter().find(|p| p.bus == bus) {
            bail!(
                "the {} and {} rigs are both on {bus}: give each rig its own bus (for \
                 udp-multicast another port will do, e.g. udp-multicast:239.74.163.2:43114)",
                other.kind.name(),
                kind.name()
            );
        }
        let config = match files.iter().position(|f| f.kind() == kind) {
            Some(i) => files.remove(i),
            None => SimRigConfig::builtin(kind)?,
        };
        out.push(Planned { kind, bus, config });
    }
    if let Some(f) = files.first() {
        bail!(
            "{}: describes the {} rig, which is not being run",
            f.origin.display(),
            f.kind().name()
        );
    }
    // Faults: per rig, or for every rig without a prefix.
    let lists = [
        (&cli.silent, 0usize),
        (&cli.encoder_stuck, 1),
        (&cli.over_current, 2),
    ];
    for p in &mut out {
        let mut extra = FaultPlan {
            drop_rate: cli.drop_rate.unwrap_or(0.0),
            drop_seed: cli.drop_seed.unwrap_or(DEFAULT_DROP_SEED),
            ..FaultPlan::default()
        };
        for (list, which) in lists {
            for s in list {
                let (rig, node) = parse_fault(s).with_context(|| format!("fault `{s}`"))?;
                if rig.is_some_and(|r| r != p.kind) {
                    continue;
                }
                match which {
                    0 => extra.silent.push(node),
                    1 => extra.encoder_stuck.push(node),
                    _ => extra.over_current.push(node),
                }
            }
        }
        p.config
            .add_faults(&extra)
            .with_context(|| format!("faults for the {} rig", p.kind.name()))?;
    }
    Ok(out)
}

fn summary(kind: RigKind, r: &SimReport, mode: Mode) -> String {
    let s = &r.rig;
    let n: &RunnerStats = &r.runner;
    let mut line = format!(
        "tether-sim: {} summary: {} steps ({:.3} s simulated), peak current {:.2} A, peak \
         voltage {:.1} V, peak motor speed {:.0} rad/s, voltage-clipped steps {}, hard-stop \
         steps {}; frames in {} / out {} (dropped {} / {}), {} SYNCs, {} bus errors",
        kind.name(),
        s.steps,
        r.sim_time.as_secs_f64(),
        s.peak_current_a,
        s.peak_voltage_v,
        s.peak_motor_speed_rad_s,
        s.voltage_clipped_steps,
        s.hard_stop_steps,
        n.frames_in,
        n.frames_out,
        n.dropped_in,
        n.dropped_out,
        n.syncs,
        n.bus_errors
    );
    if mode == Mode::RealTime {
        line += &format!(
            "; lag max {:.3} ms, mean {:.3} ms, {} of {} slices over the warning",
            n.lag.max.as_secs_f64() * 1e3,
            n.lag.mean().as_secs_f64() * 1e3,
            n.lag.over_warning,
            n.lag.samples
        );
    }
    line
}

async fn serve<P: Plant>(
    kind: RigKind,
    mut rig: SimRig<P>,
    bus: AnyBus,
    mut opts: RunOptions,
    mut stop: watch::Receiver<bool>,
) -> (SimReport, Result<(), SimError>) {
    let name = kind.name();
    opts.events = Some(Box::new(move |e| match e {
        RunnerEvent::Lagging { lag, sim_time } => eprintln!(
            "tether-sim: {name}: warning: the simulation lags the wall clock by {:.2} ms at \
             t = {:.3} s",
            lag.as_secs_f64() * 1e3,
            sim_time.as_secs_f64()
        ),
    }));
    let stop = async move {
        let _ = stop.wait_for(|s| *s).await;
    };
    let (stats, r) = runner::run_with_stats(&mut rig, &bus, &mut opts, stop).await;
    let report = SimReport {
        rig: rig.stats(),
        runner: stats,
        sim_time: rig.time(),
    };
    (report, r)
}

/// SIGINT and SIGTERM, their handlers installed when this returns: before "ready" is
/// printed, so a caller may signal the moment it reads it and still get a clean stop.
fn shutdown_signals() -> anyhow::Result<impl std::future::Future<Output = ()>> {
    use tokio::signal::unix::{signal, SignalKind};
    let mut int = signal(SignalKind::interrupt()).context("installing the SIGINT handler")?;
    let mut term = signal(SignalKind::terminate()).context("installing the SIGTERM handler")?;
    Ok(async move {
        tokio::select! {
            _ = int.recv() => {}
            _ = term.recv() => {}
        }
    })
}

/// Exit code 1 for runtime failures, 2 for bad input.
async fn run(cli: Cli) -> Result<(), (u8, anyhow::Error)> {
    let bad = |e: anyhow::Error| (2u8, e);
    let planned = plan(&cli).map_err(bad)?;
    let fallback = cli
        .period_ms
        .map(|ms| positive_ms("period-ms", ms))
        .transpose()
        .map_err(bad)?;
    // Only lock-step uses the fallback period; real time takes time from the clock.
    if let Some(period) = fallback.filter(|_| cli.mode == Mode::LockStep) {
        for p in &planned {
            whole_physics_steps(period, &p.config).map_err(bad)?;
        }
    }
    let slice = positive_ms("slice-ms", cli.slice_ms).map_err(bad)?;
    let max_lag = positive_ms("max-lag-ms", cli.max_lag_ms).map_err(bad)?;

    let shutdown = shutdown_signals().map_err(|e| (1, e))?;
    let (stop_tx, stop_rx) = watch::channel(false);
    let mut tasks = Vec::new();
    for p in planned {
        let bus = AnyBus::open(&p.bus).map_err(|e| {
            let code = if AnyBus::is_setup_error(&e) { 2 } else { 1 };
            (
                code,
                anyhow!(e).context(format!("the {} rig", p.kind.name())),
            )
        })?;
        let faults = &p.config.file.faults;
        let mut opts = RunOptions::new(cli.mode);
        opts.fallback_period = fallback;
        opts.drop_rate = faults.drop_rate;
        opts.drop_seed = faults.drop_seed;
        opts.slice = slice;
        opts.max_lag = Some(max_lag);
        let built = p.config.build().map_err(|e| bad(e.into()))?;
        println!(
            "tether-sim: {} on {} ready (6 drives, {})",
            p.kind.name(),
            bus.name(),
            cli.mode.name()
        );
        let stop = stop_rx.clone();
        let kind = p.kind;
        let handle = match built {
            BuiltRig::Leader(rig) => tokio::spawn(serve(kind, rig, bus, opts, stop)),
            BuiltRig::Follower(rig) => tokio::spawn(serve(kind, rig, bus, opts, stop)),
        };
        tasks.push((kind, handle));
    }

    // Stop everything on a signal, or when one rig ends by itself (a failure).
    let signal_stop = stop_tx.clone();
    let signals = tokio::spawn(async move {
        shutdown.await;
        let _ = signal_stop.send(true);
    });
    let mut worst: Option<(u8, anyhow::Error)> = None;
    for (kind, handle) in tasks {
        let (report, r) = match handle.await {
            Ok(x) => x,
            Err(e) => {
                let _ = stop_tx.send(true);
                worst.get_or_insert((1, anyhow!("the {} rig's task died: {e}", kind.name())));
                continue;
            }
        };
        println!("{}", summary(kind, &report, cli.mode));
        if let Err(e) = r {
            let _ = stop_tx.send(true);
            let code = if matches!(e, SimError::NoPeriod { .. }) {
                2
            } else {
                1
            };
            let e = anyhow!(e).context(format!("the {} rig stopped", kind.name()));
            match &worst {
                Some((c, _)) if *c >= code => {}
                _ => worst = Some((code, e)),
            }
        }
    }
    signals.abort();
    match worst {
        Some(w) => Err(w),
        None => Ok(()),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if std::env::var_os("TETHER_CHECK_ARGS").is_some_and(|v| v == "1") {
        println!("arguments accepted");
        return ExitCode::SUCCESS;
    }
    tether_drivers::logging::init("tether-sim", cli.verbose);
    let workers = 1
        + usize::from(cli.rigs.len() + cli.rig_files.len() > 1)
        + usize::from(cli.leader_bus.is_some() && cli.follower_bus.is_some());
    let rt = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(workers.min(2))
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("tether-sim: error: cannot start the tokio runtime: {e}");
            return ExitCode::from(1);
        }
    };
    match rt.block_on(run(cli)) {
        Ok(()) => ExitCode::SUCCESS,
        Err((code, e)) => {
            eprintln!("tether-sim: error: {e:#}");
            ExitCode::from(code)
        }
    }
}
