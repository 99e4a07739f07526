//! `tether`: the composition root. It wires the teleoperation controller (tether-host) to
//! CAN transports (tether-drivers) and, for the embedded default, to the simulated
//! hardware (tether-firmware-sim) in the same process. The controller crate itself never
//! depends on the simulator.
//!
//! Exit codes: 0 success, 1 the run failed or a drive faulted (a fault stop), 2 bad input
//! (arguments, configuration, rig files; nothing was started), 130 interrupted by SIGINT
//! and 143 by SIGTERM (drives quick-stopped and disabled, outputs flushed). `demo` and `run`
//! write `summary.json` on every exit path but bad input.
//!
//! Logging: `RUST_LOG` (tracing's filter syntax, e.g. `RUST_LOG=tether_drivers=debug`), or
//! `-v` (info), `-vv` (debug), `-vvv` (trace); warnings only by default. Logs go to stderr.
//!
//! `TETHER_CHECK_ARGS=1`: parse the arguments, print `arguments accepted` and exit 0 (or 2
//! with the usage error), touching nothing: how the docs' commands are checked as written.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::Context as _;
use clap::{Parser, Subcommand};
use tether_cli::{busload, config, gen, outcome, rigs, signals, tools, workers, Failure};

/// Teleoperate a PUMA 560 follower from a Stewart-platform leader over CANopen.
#[derive(Parser, Debug)]
#[command(name = "tether", version, about)]
struct Cli {
    /// More log output on stderr: -v info, -vv debug, -vvv trace (`RUST_LOG` overrides).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// The main job on the embedded default: both rigs simulated in-process on the virtual
    /// bus, lock-step, both phases of the paper; Fig. 7, telemetry, bus logs, metrics.json.
    Demo {
        /// Run configuration.
        #[arg(long, default_value = "config/demo.toml")]
        config: PathBuf,
        /// Output folder (overrides the configuration's `run.output_dir`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// No progress bars (logs, CI).
        #[arg(long)]
        quiet: bool,
        /// What a cycle that starts a SYNC period late or more does: `skip` (count it, go
        /// on at the next period) or `stop` (a fault stop). Lock-step never overruns.
        #[arg(long, default_value = "skip")]
        overrun: tether_host::run::OverrunPolicy,
        /// The follower's physics on a thread of its own, from each SYNC's answer until its
        /// next frame (blocking hand-offs): `auto` (with two or more CPUs, while it pays),
        /// `on` or `off`. The outputs are the same bit for bit either way.
        #[arg(long, value_enum, default_value = "auto")]
        physics_thread: rigs::PhysicsThread,
        /// Test hook: panic a simulator, `leader-sim@SECONDS` or `follower-sim@SECONDS` of
        /// simulated time, to check that every output survives.
        #[arg(long, hide = true)]
        inject_panic: Option<workers::PanicAt>,
    },
    /// The same experiment against real, vcan or UDP multicast buses (`tether-sim` or real
    /// drives on the other end).
    Run {
        /// Run configuration whose rigs use `transport = { kind = "socketcan", … }` or
        /// `{ kind = "udp-multicast", group = "239.74.163.2", port = 43113 }`.
        #[arg(long)]
        config: PathBuf,
        /// Output folder (overrides the configuration's `run.output_dir`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// No progress bars.
        #[arg(long)]
        quiet: bool,
        /// What a cycle that starts a SYNC period late or more does: `skip` or `stop`.
        #[arg(long, default_value = "skip")]
        overrun: tether_host::run::OverrunPolicy,
    },
    /// Nodes on a bus: identity, NMT state, CiA 402 state (reads only).
    Scan {
        /// The bus: a SocketCAN interface (can0, vcan0) or a UDP multicast group
        /// (`udp-multicast`, `udp-multicast:239.74.163.2:43113`, python-can's udp_multicast).
        #[arg(long, value_parser = tools::parse_bus, long_help = tools::BUS_HELP)]
        bus: String,
        /// Node ids to ask, e.g. `1-6,10`.
        #[arg(long, default_value = "1-127", value_parser = tools::parse_node_list)]
        nodes: std::vec::Vec<tether_canopen::NodeId>,
        /// How long to listen for heartbeats after the reads, ms.
        #[arg(long, default_value_t = 300)]
        listen_ms: u64,
        /// SDO answer timeout per node, ms (absent nodes cost this once per batch of 16).
        #[arg(long, default_value_t = 50)]
        sdo_timeout_ms: u64,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// One CiA 402 drive: status, enable, disable, fault-reset, jog.
    Drive {
        /// The bus: a SocketCAN interface (can0, vcan0) or a UDP multicast group
        /// (`udp-multicast`, `udp-multicast:239.74.163.2:43113`, python-can's udp_multicast).
        #[arg(long, value_parser = tools::parse_bus, long_help = tools::BUS_HELP)]
        bus: String,
        /// Node id of the drive.
        #[arg(value_parser = tools::parse_node)]
        node: tether_canopen::NodeId,
        /// What to do.
        #[command(subcommand)]
        action: tools::cli::DriveAction,
        /// SDO answer timeout, ms.
        #[arg(long, default_value_t = 200, global = true)]
        sdo_timeout_ms: u64,
        /// How long a state change may take, ms.
        #[arg(long, default_value_t = 2000, global = true)]
        state_timeout_ms: u64,
    },
    /// Read or write one object over SDO.
    Sdo {
        /// The bus: a SocketCAN interface (can0, vcan0) or a UDP multicast group
        /// (`udp-multicast`, `udp-multicast:239.74.163.2:43113`, python-can's udp_multicast).
        #[arg(long, value_parser = tools::parse_bus, long_help = tools::BUS_HELP)]
        bus: String,
        /// Node id.
        #[arg(value_parser = tools::parse_node)]
        node: tether_canopen::NodeId,
        /// Read or write.
        #[command(subcommand)]
        op: tools::cli::SdoOp,
        /// SDO answer timeout, ms.
        #[arg(long, default_value_t = 500, global = true)]
        sdo_timeout_ms: u64,
    },
    /// Generate a bus description from the code: the DBC of each rig bus (`dbc`), or the
    /// drive's EDS (`eds`).
    Gen {
        #[command(subcommand)]
        what: Gen,
    },
    /// Bits per cycle and bus load per bus for a configuration.
    BusLoad {
        /// Run configuration.
        #[arg(long, default_value = "config/demo.toml")]
        config: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}

/// What `tether gen` writes.
#[derive(Subcommand, Debug)]
enum Gen {
    /// One DBC per rig bus, from the PDO layout and unit scaling the host uses.
    Dbc {
        /// Run configuration whose rigs to describe.
        #[arg(long, default_value = "config/demo.toml")]
        config: PathBuf,
        /// Write DIR/leader.dbc and DIR/follower.dbc (default: print both).
        #[arg(long, short = 'o')]
        out_dir: Option<PathBuf>,
    },
    /// The drive's EDS (CiA 306), from its object dictionary and power-on values.
    Eds {
        /// Write FILE (default: standard output).
        #[arg(long, short = 'o')]
        output: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    if std::env::var_os("TETHER_CHECK_ARGS").is_some_and(|v| v == "1") {
        println!("arguments accepted");
        return ExitCode::SUCCESS;
    }
    tether_drivers::logging::init("tether", cli.verbose);
    // The demo steps its simulators on this thread (no tasks to schedule): a
    // current-thread runtime is all it needs. Against real buses the control loop keeps a
    // worker of its own.
    let mut builder = if matches!(cli.command, Command::Demo { .. }) {
        tokio::runtime::Builder::new_current_thread()
    } else {
        let mut b = tokio::runtime::Builder::new_multi_thread();
        b.worker_threads(2);
        b
    };
    let runtime = match builder.enable_all().build() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("tether: cannot start the async runtime: {e}");
            return ExitCode::from(1);
        }
    };
    let result = runtime.block_on(dispatch(cli.command));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::BadInput(e)) => {
            eprintln!("tether: {}", outcome::describe(&e));
            ExitCode::from(2)
        }
        Err(Failure::Run(e)) => {
            eprintln!("tether: {}", outcome::describe(&e));
            ExitCode::from(1)
        }
        Err(Failure::Interrupted) => {
            eprintln!("tether: interrupted; drives disabled, outputs flushed");
            ExitCode::from(signals::interrupted_exit_code())
        }
    }
}

async fn dispatch(command: Command) -> Result<(), Failure> {
    let stop = Arc::new(AtomicBool::new(false));
    signals::install(&stop);
    let outcome = match command {
        // These two decide themselves whether a signal interrupted them (a run that
        // completed as the signal came is a success, and says so).
        Command::Demo {
            config,
            out,
            quiet,
            overrun,
            inject_panic,
            physics_thread,
        } => {
            let o = rigs::Options {
                progress: !quiet,
                overrun,
                inject_panic,
                physics_thread,
            };
            return rigs::demo(&config, out, o, stop.clone()).await;
        }
        Command::Run {
            config,
            out,
            quiet,
            overrun,
        } => {
            let o = rigs::Options {
                progress: !quiet,
                overrun,
                inject_panic: None,
                physics_thread: rigs::PhysicsThread::Off,
            };
            return rigs::run(&config, out, o, stop.clone()).await;
        }
        Command::Gen { what } => match what {
            Gen::Dbc { config, out_dir } => {
                gen::write_dbc(&config, out_dir.as_deref()).map_err(Failure::BadInput)
            }
            Gen::Eds { output } => gen::write_eds(output.as_deref()).map_err(Failure::Run),
        },
        Command::BusLoad { config, json } => bus_load(&config, json).map_err(Failure::BadInput),
        Command::Scan {
            bus,
            nodes,
            listen_ms,
            sdo_timeout_ms,
            json,
        } => tools::cli::scan(&bus, &nodes, listen_ms, sdo_timeout_ms, json).await,
        Command::Drive {
            bus,
            node,
            action,
            sdo_timeout_ms,
            state_timeout_ms,
        } => {
            let t = tools::cli::Timeouts {
                sdo_ms: sdo_timeout_ms,
                state_ms: state_timeout_ms,
            };
            tools::cli::drive(&bus, node, action, t, &stop).await
        }
        Command::Sdo {
            bus,
            node,
            op,
            sdo_timeout_ms,
        } => tools::cli::sdo(&bus, node, op, sdo_timeout_ms).await,
    };
    if stop.load(Ordering::Relaxed) {
        return Err(Failure::Interrupted);
    }
    outcome
}

/// `tether bus-load`: the budget of each bus, and what `demo` and `run` would say of it (a
/// configuration they refuse is shown, not refused: this is the tool to see why).
fn bus_load(path: &std::path::Path, json: bool) -> anyhow::Result<()> {
    let cfg = config::RunConfig::load(path)?;
    let (leader, follower) = rigs::bus_configs(&cfg)?;
    let budgets = [
        busload::budget(&leader, cfg.leader.bitrate_bit_s).map_err(anyhow::Error::msg)?,
        busload::budget(&follower, cfg.follower.bitrate_bit_s).map_err(anyhow::Error::msg)?,
    ];
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&budgets).context("serialising")?
        );
        return Ok(());
    }
    for b in &budgets {
        println!("{}", busload::table(b));
        match busload::verdict(b, cfg.run.max_bus_load_percent) {
            Ok(None) => println!("  fits: `tether demo` and `tether run` accept it\n"),
            Ok(Some(w)) => println!("  accepted, with a warning: {w}\n"),
            Err(why) => println!("  refused by `tether demo` and `tether run`: {why}\n"),
        }
    }
    Ok(())
}
