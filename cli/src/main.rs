//! `tether`: the composition root. It wires the teleoperation controller (tether-host) to
//! CAN transports (tether-drivers) and, for the embedded default, to the simulated
//! hardware (tether-firmware-sim) in the same process. The controller crate itself never
//! depends on the simulator.
//!
//! Exit codes: 0 success, 1 the run failed or a drive faulted, 2 bad input (arguments,
//! configuration, rig files), 130 interrupted.

mod busload;
mod config;
mod experiment;
mod observer;
mod rigs;

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::Context as _;
use clap::{Parser, Subcommand};

/// Teleoperate a PUMA 560 follower from a Stewart-platform leader over CANopen.
#[derive(Parser, Debug)]
#[command(name = "tether", version, about)]
struct Cli {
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
    },
    /// The same experiment against real or vcan buses (`tether-sim` or real drives on the
    /// other end).
    Run {
        /// Run configuration whose rigs use `transport = { kind = "socketcan", … }`.
        #[arg(long)]
        config: PathBuf,
        /// Output folder (overrides the configuration's `run.output_dir`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// No progress bars.
        #[arg(long)]
        quiet: bool,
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

/// A failure and the exit code it maps to.
enum Failure {
    BadInput(anyhow::Error),
    Run(anyhow::Error),
    Interrupted,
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
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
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
            eprintln!("tether: {e:#}");
            ExitCode::from(2)
        }
        Err(Failure::Run(e)) => {
            eprintln!("tether: {e:#}");
            ExitCode::from(1)
        }
        Err(Failure::Interrupted) => {
            eprintln!("tether: interrupted; drives disabled, outputs flushed");
            ExitCode::from(130)
        }
    }
}

async fn dispatch(command: Command) -> Result<(), Failure> {
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        tokio::spawn(async move {
            if tokio::signal::ctrl_c().await.is_ok() {
                stop.store(true, Ordering::Relaxed);
            }
        });
    }
    #[cfg(unix)]
    {
        let stop = stop.clone();
        if let Ok(mut term) =
            tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        {
            tokio::spawn(async move {
                term.recv().await;
                stop.store(true, Ordering::Relaxed);
            });
        }
    }
    let outcome = match command {
        Command::Demo { config, out, quiet } => {
            rigs::demo(&config, out, !quiet, stop.clone()).await
        }
        Command::Run { config, out, quiet } => rigs::run(&config, out, !quiet, stop.clone()).await,
        Command::BusLoad { config, json } => bus_load(&config, json).map_err(Failure::BadInput),
    };
    if stop.load(Ordering::Relaxed) {
        return Err(Failure::Interrupted);
    }
    outcome
}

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
    } else {
        for b in &budgets {
            println!("{}", busload::table(b));
        }
    }
    Ok(())
}
