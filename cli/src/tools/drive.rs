//! `tether drive NODE status | enable | disable | fault-reset | jog`: one CiA 402 drive over
//! SDO, for the first hour with real hardware.
//!
//! Safety rules: `enable` and `jog` refuse to run without `--allow-motion`; both put the
//! drive in cyclic synchronous velocity with a zero target *before* enabling, so a stale
//! position target cannot make it jump; `jog` is bounded in speed and time, and Ctrl-C (or
//! any error) during a jog quick-stops and disables the drive. While a jog runs the tool
//! sends SYNC and the host's heartbeat, so a drive that consumes either keeps running.

use std::sync::atomic::AtomicBool;
use std::time::Duration;

use serde::Serialize;
use tether_canopen::cia402::State402;
use tether_canopen::nmt::{self, NmtState};
use tether_canopen::NodeId;
use tether_drivers::probe::{Probe, ProbeError};
use tether_drivers::CanBus;

use super::{nmt_name, state_name, stopped};

/// Cyclic synchronous velocity (0x6060).
const MODE_CSV: i8 = 9;

/// Why a drive command failed.
#[derive(Debug, thiserror::Error)]
pub enum DriveError {
    /// The transfer failed.
    #[error(transparent)]
    Probe(#[from] ProbeError),
    /// The drive did not reach the state in time.
    #[error("node {node}: still in '{now}' after {waited_ms} ms, expected '{wanted}'")]
    StateTimeout {
        /// Node id.
        node: u8,
        /// Where it stayed.
        now: &'static str,
        /// Where it should have gone.
        wanted: &'static str,
        /// How long we waited.
        waited_ms: u64,
    },
    /// The drive is in Fault; it must be reset first.
    #[error("node {node} is in Fault (error code 0x{code:04X}); run `tether drive {node} fault-reset` first")]
    Faulted {
        /// Node id.
        node: u8,
        /// 0x603F.
        code: u16,
    },
    /// A statusword no CiA 402 state matches.
    #[error("node {node}: statusword 0x{sw:04X} is no CiA 402 state")]
    BadStatus {
        /// Node id.
        node: u8,
        /// The word.
        sw: u16,
    },
    /// A value of the wrong size (an INTEGER32 object answered with other than 4 bytes).
    #[error("node {node}, object 0x{index:04X}:{sub}: {len} bytes, expected 4 (INTEGER32)")]
    BadLength {
        /// Node id.
        node: u8,
        /// Object index.
        index: u16,
        /// Sub-index.
        sub: u8,
        /// Bytes received.
        len: usize,
    },
    /// Interrupted (Ctrl-C, SIGTERM): the drive was stopped.
    #[error("interrupted: node {node} quick-stopped and disabled")]
    Interrupted {
        /// Node id.
        node: u8,
    },
}

/// What `status` shows.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DriveStatus {
    /// Node id.
    pub node: u8,
    /// 0x6041.
    pub statusword: u16,
    /// Its state.
    pub state: &'static str,
    /// 0x6061.
    pub mode_display: Option<i8>,
    /// 0x603F.
    pub error_code: Option<u16>,
    /// 0x6064, counts.
    pub position_counts: Option<i32>,
    /// 0x606C, counts/s.
    pub velocity_counts_s: Option<i32>,
    /// 0x6078, ‰ of rated current.
    pub current_per_mille: Option<i16>,
    /// From a heartbeat heard during the status reads.
    pub nmt: Option<&'static str>,
}

async fn read_u32<B: CanBus>(p: &mut Probe<B>, n: NodeId, i: u16, s: u8) -> Option<u32> {
    p.read(n, i, s).await.ok().and_then(|d| d.as_u32())
}

/// An INTEGER32 actual value the jog needs (0x6064, 0x606C): a failed read is an error,
/// not 0 (a timed-out read taken as 0 counts made a jog report a move of minus its start),
/// and so is an answer of another size (zero-extending 1–3 bytes would lose the sign).
async fn read_i32<B: CanBus>(
    p: &mut Probe<B>,
    n: NodeId,
    index: u16,
    sub: u8,
) -> Result<i32, DriveError> {
    let d = p.read(n, index, sub).await?;
    let bytes: [u8; 4] = d.as_slice().try_into().map_err(|_| DriveError::BadLength {
        node: n.raw(),
        index,
        sub,
        len: d.as_slice().len(),
    })?;
    Ok(i32::from_le_bytes(bytes))
}

async fn state_of<B: CanBus>(p: &mut Probe<B>, n: NodeId) -> Result<(u16, State402), DriveError> {
    let sw = p.read(n, 0x6041, 0).await?.as_u32().unwrap_or(0) as u16;
    let st = State402::from_statusword(sw).ok_or(DriveError::BadStatus { node: n.raw(), sw })?;
    Ok((sw, st))
}

/// Read the drive's state and actual values.
pub async fn status<B: CanBus>(p: &mut Probe<B>, n: NodeId) -> Result<DriveStatus, DriveError> {
    let (sw, st) = state_of(p, n).await?;
    let s = DriveStatus {
        node: n.raw(),
        statusword: sw,
        state: state_name(st),
        mode_display: read_u32(p, n, 0x6061, 0).await.map(|v| v as u8 as i8),
        error_code: read_u32(p, n, 0x603F, 0).await.map(|v| v as u16),
        position_counts: read_u32(p, n, 0x6064, 0).await.map(|v| v as i32),
        velocity_counts_s: read_u32(p, n, 0x606C, 0).await.map(|v| v as i32),
        current_per_mille: read_u32(p, n, 0x6078, 0).await.map(|v| v as u16 as i16),
        nmt: None,
    };
    p.listen(Duration::from_millis(120)).await?;
    let nmt = p.heard().get(&n.raw()).map(|h| nmt_name(h.state));
    Ok(DriveStatus { nmt, ..s })
}

/// The controlword that moves `from` one step towards `to` (Operation enabled or Switch on
/// disabled); `None` when there is nothing to do or no way (Fault).
fn next_controlword(from: State402, to: State402) -> Option<u16> {
    use State402::*;
    match (to, from) {
        (OperationEnabled, SwitchOnDisabled) => Some(0x0006), // 2: shutdown
        (OperationEnabled, ReadyToSwitchOn) => Some(0x0007),  // 3: switch on
        (OperationEnabled, SwitchedOn) => Some(0x000F),       // 4: enable operation
        (OperationEnabled, QuickStopActive) => Some(0x0000),  // 12, then up again
        (SwitchOnDisabled, OperationEnabled) => Some(0x0007), // 5: disable operation first
        (SwitchOnDisabled, ReadyToSwitchOn | SwitchedOn | QuickStopActive) => Some(0x0000), // 7, 10, 12
        _ => None,
    }
}

/// Walk the state machine to `to` with SDO controlword writes, within `timeout`.
async fn walk<B: CanBus>(
    p: &mut Probe<B>,
    n: NodeId,
    to: State402,
    timeout: Duration,
) -> Result<(), DriveError> {
    let start = tokio::time::Instant::now();
    loop {
        let (_, st) = state_of(p, n).await?;
        if st == to {
            return Ok(());
        }
        if matches!(st, State402::Fault | State402::FaultReactionActive) {
            let code = read_u32(p, n, 0x603F, 0).await.unwrap_or(0) as u16;
            return Err(DriveError::Faulted {
                node: n.raw(),
                code,
            });
        }
        if start.elapsed() > timeout {
            return Err(DriveError::StateTimeout {
                node: n.raw(),
                now: state_name(st),
                wanted: state_name(to),
                waited_ms: start.elapsed().as_millis() as u64,
            });
        }
        if let Some(cw) = next_controlword(st, to) {
            p.write(n, 0x6040, 0, &cw.to_le_bytes()).await?;
        }
        p.listen(Duration::from_millis(5)).await?;
    }
}

/// Zero-speed CSV, then Operation enabled.
pub async fn enable<B: CanBus>(
    p: &mut Probe<B>,
    n: NodeId,
    timeout: Duration,
) -> Result<(), DriveError> {
    // Zero speed first: a drive already live holds still before anything else changes.
    p.write(n, 0x60FF, 0, &0i32.to_le_bytes()).await?;
    p.write(n, 0x6060, 0, &[MODE_CSV as u8]).await?;
    walk(p, n, State402::OperationEnabled, timeout).await
}

/// Down to Switch on disabled (through Switched on, so the drive stops before the bridge
/// goes off).
pub async fn disable<B: CanBus>(
    p: &mut Probe<B>,
    n: NodeId,
    timeout: Duration,
) -> Result<(), DriveError> {
    walk(p, n, State402::SwitchOnDisabled, timeout).await
}

/// Fault reset (a rising edge of controlword bit 7), then wait for Switch on disabled.
pub async fn fault_reset<B: CanBus>(
    p: &mut Probe<B>,
    n: NodeId,
    timeout: Duration,
) -> Result<(), DriveError> {
    p.write(n, 0x6040, 0, &0x0000u16.to_le_bytes()).await?;
    p.write(n, 0x6040, 0, &0x0080u16.to_le_bytes()).await?;
    let start = tokio::time::Instant::now();
    loop {
        let (_, st) = state_of(p, n).await?;
        if !matches!(st, State402::Fault | State402::FaultReactionActive) {
            p.write(n, 0x6040, 0, &0x0000u16.to_le_bytes()).await?;
            return Ok(());
        }
        if start.elapsed() > timeout {
            let code = read_u32(p, n, 0x603F, 0).await.unwrap_or(0) as u16;
            return Err(DriveError::Faulted {
                node: n.raw(),
                code,
            });
        }
        p.listen(Duration::from_millis(10)).await?;
    }
}

/// A jog request, already bounded by the command line.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jog {
    /// Target velocity, counts/s.
    pub velocity_counts_s: i32,
    /// How long.
    pub duration: Duration,
    /// The host's node id for its heartbeat.
    pub host_node: NodeId,
    /// State walk timeout.
    pub state_timeout: Duration,
}

/// What a jog did.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct JogReport {
    /// 0x6064 before and after, counts.
    pub start_counts: i32,
    /// After.
    pub end_counts: i32,
    /// Largest |0x606C| seen, counts/s.
    pub peak_velocity_counts_s: i32,
}

/// Jog: enable at zero speed, run at the velocity for the duration (SYNC every 10 ms, the
/// host heartbeat every 50 ms), back to zero, disable. Interrupted or failed: quick stop
/// and disable voltage.
pub async fn jog<B: CanBus>(
    p: &mut Probe<B>,
    n: NodeId,
    jog: Jog,
    stop: &AtomicBool,
    mut progress: impl FnMut(Duration, i32, i32),
) -> Result<JogReport, DriveError> {
    enable(p, n, jog.state_timeout).await?;
    let result = jog_enabled(p, n, jog, stop, &mut progress).await;
    match result {
        Ok(r) => {
            disable(p, n, jog.state_timeout).await?;
            Ok(r)
        }
        Err(e) => {
            // Quick stop (controlword bit 2 low), then disable voltage: best effort, the
            // first error is the one to report.
            let _ = p.write(n, 0x6040, 0, &0x0002u16.to_le_bytes()).await;
            p.listen(Duration::from_millis(200)).await.ok();
            let _ = p.write(n, 0x6040, 0, &0x0000u16.to_le_bytes()).await;
            Err(e)
        }
    }
}

async fn jog_enabled<B: CanBus>(
    p: &mut Probe<B>,
    n: NodeId,
    jog: Jog,
    stop: &AtomicBool,
    progress: &mut impl FnMut(Duration, i32, i32),
) -> Result<JogReport, DriveError> {
    let start_counts = read_i32(p, n, 0x6064, 0).await?;
    p.write(n, 0x60FF, 0, &jog.velocity_counts_s.to_le_bytes())
        .await?;
    let t0 = tokio::time::Instant::now();
    let mut last_hb = t0;
    let mut peak = 0i32;
    let heartbeat = nmt::encode_heartbeat(jog.host_node, NmtState::Operational);
    while t0.elapsed() < jog.duration {
        if stopped(stop) {
            return Err(DriveError::Interrupted { node: n.raw() });
        }
        p.send(tether_canopen::sync::encode(None)).await?;
        if last_hb.elapsed() >= Duration::from_millis(50) {
            p.send(heartbeat).await?;
            last_hb = tokio::time::Instant::now();
        }
        let (_, st) = state_of(p, n).await?;
        if st != State402::OperationEnabled {
            let code = read_u32(p, n, 0x603F, 0).await.unwrap_or(0) as u16;
            return Err(DriveError::Faulted {
                node: n.raw(),
                code,
            });
        }
        let v = read_i32(p, n, 0x606C, 0).await?;
        peak = peak.max(v.saturating_abs());
        progress(t0.elapsed(), read_i32(p, n, 0x6064, 0).await?, v);
        p.listen(Duration::from_millis(10)).await?;
    }
    p.write(n, 0x60FF, 0, &0i32.to_le_bytes()).await?;
    // Let it come to rest before the bridge goes off.
    let rest = tokio::time::Instant::now();
    while rest.elapsed() < Duration::from_millis(500) {
        let v = read_i32(p, n, 0x606C, 0).await?;
        if v.saturating_abs() <= jog.velocity_counts_s.saturating_abs() / 50 {
            break;
        }
        p.send(tether_canopen::sync::encode(None)).await?;
        p.listen(Duration::from_millis(10)).await?;
    }
    let end_counts = read_i32(p, n, 0x6064, 0).await?;
    Ok(JogReport {
        start_counts,
        end_counts,
        peak_velocity_counts_s: peak,
    })
}

/// `status` as lines.
pub fn show(s: &DriveStatus) -> String {
    let opt = |v: Option<String>| v.unwrap_or_else(|| "-".into());
    format!(
        "node {}: {} (statusword 0x{:04X}), NMT {}\n  mode display {}, error code {}\n  position {} counts, velocity {} counts/s, current {} ‰ of rated\n",
        s.node,
        s.state,
        s.statusword,
        s.nmt.unwrap_or("(no heartbeat heard)"),
        opt(s.mode_display.map(|m| m.to_string())),
        opt(s.error_code.map(|c| format!("0x{c:04X}"))),
        opt(s.position_counts.map(|v| v.to_string())),
        opt(s.velocity_counts_s.map(|v| v.to_string())),
        opt(s.current_per_mille.map(|v| v.to_string())),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_walk_never_skips_a_state_and_stops_at_fault() {
        use State402::*;
        // Follow the controlwords through the CiA 402 graph as a drive would.
        let apply = |s: State402, cw: u16| match (s, cw) {
            (SwitchOnDisabled, 0x06) => ReadyToSwitchOn,
            (ReadyToSwitchOn, 0x07) => SwitchedOn,
            (SwitchedOn, 0x0F) => OperationEnabled,
            (OperationEnabled, 0x07) => SwitchedOn,
            (ReadyToSwitchOn | SwitchedOn | QuickStopActive, 0x00) => SwitchOnDisabled,
            (s, cw) => panic!("controlword 0x{cw:02X} is no transition from {s:?}"),
        };
        for to in [OperationEnabled, SwitchOnDisabled] {
            for from in [
                SwitchOnDisabled,
                ReadyToSwitchOn,
                SwitchedOn,
                OperationEnabled,
                QuickStopActive,
            ] {
                let mut s = from;
                let mut steps = 0;
                while let Some(cw) = next_controlword(s, to) {
                    s = apply(s, cw);
                    steps += 1;
                    assert!(steps <= 4, "{from:?} → {to:?} loops");
                }
                assert_eq!(s, to, "from {from:?}");
            }
        }
        assert_eq!(next_controlword(Fault, OperationEnabled), None);
    }
}
