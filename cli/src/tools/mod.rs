//! Bring-up tools for real hardware (and `tether-sim`): `tether scan`, `tether drive`,
//! `tether sdo`. They talk to drives one SDO at a time through [`Probe`], need no rig
//! configuration, and never move a drive unless the command line says so explicitly
//! (`--allow-motion`); motion stops on Ctrl-C.

pub mod cli;
pub mod drive;
pub mod object;
pub mod scan;
pub mod sdo;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::anyhow;
use tether_canopen::cia402::State402;
use tether_canopen::nmt::NmtState;
use tether_canopen::NodeId;
use tether_drivers::probe::Probe;
use tether_drivers::{AnyBus, BusSpec, MonotonicClock, SharedClock};

use crate::Failure;

/// Help text of every `--bus`.
pub const BUS_HELP: &str =
    "The bus: a SocketCAN interface (can0, vcan0), or python-can's udp_multicast \
    group: `udp-multicast` (239.74.163.2:43113), `udp-multicast:GROUP:PORT`, \
    `udp-multicast:[IPV6]:PORT`, each with an optional `@IFACE`";

/// A `--bus` value checked as the command line is parsed (kept as written, for the tables).
pub fn parse_bus(s: &str) -> Result<String, String> {
    BusSpec::parse(s)
        .map(|_| s.to_owned())
        .map_err(|e| e.to_string())
}

/// Open the bus a tool was given: a SocketCAN interface or a UDP multicast group. A bus
/// that cannot be opened is bad input: the message names the fix.
pub fn open_probe(bus: &str, sdo_timeout: Duration) -> Result<Probe<AnyBus>, Failure> {
    let clock: SharedClock = Arc::new(MonotonicClock);
    let spec = BusSpec::parse(bus).map_err(|e| Failure::BadInput(anyhow!("{e}")))?;
    let bus = AnyBus::open(&spec).map_err(|e| Failure::BadInput(anyhow!("{e}")))?;
    Ok(Probe::new(bus, clock, sdo_timeout))
}

/// A node id from the command line, 1..=127.
pub fn parse_node(s: &str) -> Result<NodeId, String> {
    let n: u8 = parse_int(s)
        .and_then(|v| u8::try_from(v).ok())
        .ok_or_else(|| format!("'{s}' is not a node id (1..=127, decimal or 0x hex)"))?;
    NodeId::new(n).ok_or_else(|| format!("node id {n} is outside 1..=127"))
}

/// An integer in decimal or `0x` hex (negative decimal allowed).
pub fn parse_int(s: &str) -> Option<i64> {
    let s = s.trim();
    match s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
        Some(h) => i64::from_str_radix(h, 16).ok(),
        None => s.parse().ok(),
    }
}

/// Node ids from a list like `1-6,10,0x20`.
pub fn parse_node_list(s: &str) -> Result<Vec<NodeId>, String> {
    let mut out = Vec::new();
    for part in s.split(',').filter(|p| !p.trim().is_empty()) {
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (parse_node(a)?, parse_node(b)?);
                if a.raw() > b.raw() {
                    return Err(format!("range '{part}' runs backwards"));
                }
                out.extend((a.raw()..=b.raw()).filter_map(NodeId::new));
            }
            None => out.push(parse_node(part)?),
        }
    }
    out.sort();
    out.dedup();
    if out.is_empty() {
        return Err(format!("'{s}' names no node"));
    }
    Ok(out)
}

/// A CiA 402 state's name as the standard writes it.
pub fn state_name(s: State402) -> &'static str {
    match s {
        State402::NotReadyToSwitchOn => "Not ready to switch on",
        State402::SwitchOnDisabled => "Switch on disabled",
        State402::ReadyToSwitchOn => "Ready to switch on",
        State402::SwitchedOn => "Switched on",
        State402::OperationEnabled => "Operation enabled",
        State402::QuickStopActive => "Quick stop active",
        State402::FaultReactionActive => "Fault reaction active",
        State402::Fault => "Fault",
    }
}

/// An NMT state's name.
pub fn nmt_name(s: NmtState) -> &'static str {
    match s {
        NmtState::BootUp => "boot-up",
        NmtState::Stopped => "stopped",
        NmtState::Operational => "operational",
        NmtState::PreOperational => "pre-operational",
    }
}

/// True once Ctrl-C or SIGTERM arrived.
pub fn stopped(stop: &AtomicBool) -> bool {
    stop.load(Ordering::Relaxed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_lists_parse_ranges_hex_and_refuse_nonsense() {
        let ids: Vec<u8> = parse_node_list("3-5,1,0x10,4")
            .unwrap()
            .iter()
            .map(|n| n.raw())
            .collect();
        assert_eq!(ids, vec![1, 3, 4, 5, 16]);
        assert!(parse_node_list("0")
            .unwrap_err()
            .contains("outside 1..=127"));
        assert!(parse_node_list("128")
            .unwrap_err()
            .contains("outside 1..=127"));
        assert!(parse_node_list("300")
            .unwrap_err()
            .contains("not a node id"));
        assert!(parse_node_list("9-2").unwrap_err().contains("backwards"));
        assert!(parse_node_list("x").is_err());
    }
}

#[cfg(test)]
mod against_the_simulator;
