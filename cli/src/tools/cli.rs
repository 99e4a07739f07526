//! The command-line faces of the tools: open the bus, check the bounds, run, print, and map
//! each failure to its exit code (bad input 2, the drive or bus failed 1).

use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::anyhow;
use tether_canopen::NodeId;

use super::drive::{self, DriveError, Jog};
use super::sdo::{self as sdo_tool, WriteError};
use super::{open_probe, scan as scan_tool};
use clap::Subcommand;

use crate::Failure;

/// Longest jog the tool allows, s.
const MAX_JOG_S: f64 = 30.0;

/// SDO and state-walk timeouts.
#[derive(Clone, Copy, Debug)]
pub struct Timeouts {
    /// SDO answer, ms.
    pub sdo_ms: u64,
    /// State walk, ms.
    pub state_ms: u64,
}

fn run_err(e: impl std::fmt::Display) -> Failure {
    Failure::Run(anyhow!("{e}"))
}

/// `tether scan`.
pub async fn scan(
    bus: &str,
    nodes: &[NodeId],
    listen_ms: u64,
    sdo_timeout_ms: u64,
    json: bool,
) -> Result<(), Failure> {
    let mut p = open_probe(bus, Duration::from_millis(sdo_timeout_ms.max(1)))?;
    let reports = scan_tool::scan(&mut p, nodes, Duration::from_millis(listen_ms))
        .await
        .map_err(run_err)?;
    if json {
        let s = serde_json::to_string_pretty(&reports).map_err(run_err)?;
        println!("{s}");
    } else {
        print!("{}", scan_tool::table(bus, &reports));
    }
    Ok(())
}

fn refuse_motion(what: &str) -> Failure {
    Failure::BadInput(anyhow!(
        "refusing to {what} without --allow-motion (the drive would be energised)"
    ))
}

/// `tether drive`.
pub async fn drive(
    bus: &str,
    node: NodeId,
    action: DriveAction,
    t: Timeouts,
    stop: &AtomicBool,
) -> Result<(), Failure> {
    let state_timeout = Duration::from_millis(t.state_ms);
    // Check the bounds before the bus is opened: nothing is half-started.
    let jog = match &action {
        DriveAction::Enable {
            allow_motion: false,
        } => return Err(refuse_motion("enable")),
        DriveAction::Jog {
            allow_motion: false,
            ..
        } => return Err(refuse_motion("jog")),
        DriveAction::Jog {
            rpm,
            counts_per_rev,
            seconds,
            max_rpm,
            host_node,
            ..
        } => Some(jog_request(
            *rpm,
            *counts_per_rev,
            *seconds,
            *max_rpm,
            *host_node,
            state_timeout,
        )?),
        _ => None,
    };
    let mut p = open_probe(bus, Duration::from_millis(t.sdo_ms.max(1)))?;
    let map = |e: DriveError| match e {
        DriveError::Interrupted { .. } => Failure::Interrupted,
        e => run_err(e),
    };
    match action {
        DriveAction::Status { json } => {
            let s = drive::status(&mut p, node).await.map_err(map)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&s).map_err(run_err)?);
            } else {
                print!("{}", drive::show(&s));
            }
        }
        DriveAction::Enable { .. } => {
            drive::enable(&mut p, node, state_timeout)
                .await
                .map_err(map)?;
            println!(
                "node {}: Operation enabled, velocity mode, target 0 (holding); `tether drive {} disable` to switch off",
                node.raw(),
                node.raw()
            );
        }
        DriveAction::Disable => {
            drive::disable(&mut p, node, state_timeout)
                .await
                .map_err(map)?;
            println!("node {}: Switch on disabled", node.raw());
        }
        DriveAction::FaultReset => {
            drive::fault_reset(&mut p, node, state_timeout)
                .await
                .map_err(map)?;
            println!("node {}: fault cleared (Switch on disabled)", node.raw());
        }
        DriveAction::Jog { .. } => {
            let Some(jog) = jog else { return Ok(()) };
            let mut last_print = Duration::ZERO;
            let r = drive::jog(&mut p, node, jog, stop, |t, pos, vel| {
                if t >= last_print + Duration::from_millis(250) {
                    last_print = t;
                    eprintln!(
                        "  t {:5.2} s  position {pos:>10} counts  velocity {vel:>8} counts/s",
                        t.as_secs_f64()
                    );
                }
            })
            .await
            .map_err(map)?;
            println!(
                "node {}: jogged {} counts (from {} to {}), peak {} counts/s; disabled",
                node.raw(),
                i64::from(r.end_counts) - i64::from(r.start_counts),
                r.start_counts,
                r.end_counts,
                r.peak_velocity_counts_s
            );
        }
    }
    Ok(())
}

/// Bound a jog request: speed within ±`max_rpm`, time within (0, 30] s.
fn jog_request(
    rpm: f64,
    counts_per_rev: u32,
    seconds: f64,
    max_rpm: f64,
    host_node: NodeId,
    state_timeout: Duration,
) -> Result<Jog, Failure> {
    let bad = |m: String| Failure::BadInput(anyhow!(m));
    if !rpm.is_finite() || rpm.abs() > max_rpm.abs() {
        return Err(bad(format!(
            "--rpm {rpm}: jog speed is bounded by --max-rpm {max_rpm}"
        )));
    }
    if !(seconds > 0.0 && seconds <= MAX_JOG_S) {
        return Err(bad(format!(
            "--seconds {seconds}: a jog lasts more than 0 and at most {MAX_JOG_S} s"
        )));
    }
    if counts_per_rev == 0 {
        return Err(bad("--counts-per-rev must be positive".into()));
    }
    let counts_s = rpm / 60.0 * f64::from(counts_per_rev);
    if counts_s.abs() > f64::from(i32::MAX) {
        return Err(bad(format!(
            "--rpm {rpm}: {counts_s} counts/s overflow 0x60FF"
        )));
    }
    Ok(Jog {
        velocity_counts_s: counts_s.round() as i32,
        duration: Duration::from_secs_f64(seconds),
        host_node,
        state_timeout,
    })
}

/// `tether sdo`.
pub async fn sdo(bus: &str, node: NodeId, op: SdoOp, sdo_timeout_ms: u64) -> Result<(), Failure> {
    let mut p = open_probe(bus, Duration::from_millis(sdo_timeout_ms.max(1)))?;
    let line = match op {
        SdoOp::Read { address, ty } => sdo_tool::read(&mut p, node, address, ty)
            .await
            .map_err(run_err)?,
        SdoOp::Write { address, value, ty } => {
            match sdo_tool::write(&mut p, node, address, ty, &value).await {
                Ok(l) => l,
                Err(WriteError::BadValue(m)) => return Err(Failure::BadInput(anyhow!(m))),
                Err(e) => return Err(run_err(e)),
            }
        }
    };
    println!("{line}");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jogs_outside_their_bounds_are_refused() {
        let host = NodeId::new(0x7F).unwrap();
        let t = Duration::from_secs(1);
        let ok = jog_request(120.0, 4096, 2.0, 300.0, host, t).ok().unwrap();
        assert_eq!(ok.velocity_counts_s, 8192);
        assert!(jog_request(-301.0, 4096, 2.0, 300.0, host, t).is_err());
        assert!(jog_request(100.0, 4096, 31.0, 300.0, host, t).is_err());
        assert!(jog_request(100.0, 4096, 0.0, 300.0, host, t).is_err());
        assert!(jog_request(f64::NAN, 4096, 1.0, 300.0, host, t).is_err());
        assert!(jog_request(100.0, 0, 1.0, 300.0, host, t).is_err());
    }
}

/// What `tether drive` does.
#[derive(Subcommand, Debug)]
pub enum DriveAction {
    /// State, mode, error code and actual values.
    Status {
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Zero-speed velocity mode, then Operation enabled (needs --allow-motion).
    Enable {
        /// Say that the drive may be energised.
        #[arg(long)]
        allow_motion: bool,
    },
    /// Down to Switch on disabled.
    Disable,
    /// Clear a fault (controlword bit 7 edge).
    FaultReset,
    /// Run at a bounded motor speed for a bounded time, then stop and disable (needs
    /// --allow-motion; Ctrl-C stops it).
    Jog {
        /// Motor speed, rpm (sign = direction).
        #[arg(long, allow_hyphen_values = true)]
        rpm: f64,
        /// Encoder counts per motor revolution (the drive's position unit).
        #[arg(long)]
        counts_per_rev: u32,
        /// How long, s (at most 30).
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
        /// Refuse speeds above this, rpm.
        #[arg(long, default_value_t = 300.0)]
        max_rpm: f64,
        /// Node id whose heartbeat the tool sends (the host's, as the drives expect it).
        #[arg(long, default_value = "0x7F", value_parser = super::parse_node)]
        host_node: tether_canopen::NodeId,
        /// Say that the drive may move.
        #[arg(long)]
        allow_motion: bool,
    },
}

/// What `tether sdo` does.
#[derive(Subcommand, Debug)]
pub enum SdoOp {
    /// Upload INDEX[:SUB].
    Read {
        /// Object, e.g. 0x6041 or 1018:2.
        #[arg(value_parser = super::object::parse_address)]
        address: (u16, u8),
        /// Wire type (default: from Tether's drive dictionary, else hex bytes).
        #[arg(long = "type", value_enum)]
        ty: Option<super::object::WireType>,
    },
    /// Download VALUE to INDEX[:SUB].
    Write {
        /// Object.
        #[arg(value_parser = super::object::parse_address)]
        address: (u16, u8),
        /// Value (decimal, 0x hex, a number for f32, text for str, hex digits for hex).
        #[arg(allow_hyphen_values = true)]
        value: String,
        /// Wire type (default: from Tether's drive dictionary; required otherwise).
        #[arg(long = "type", value_enum)]
        ty: Option<super::object::WireType>,
    },
}
