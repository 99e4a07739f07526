//! NMT (CiA 301 §7.2.8): commands from the master on COB-ID 0x000, the states they move a
//! node through, and the slave side state machine with its boot-up message.
//!
//! Wire format: `[command, node]`, node 0 addressing every node. Boot-up is the heartbeat
//! COB-ID (0x700 + node) with the single byte 0x00.

use core::fmt;

use crate::cob::{self, NodeId};
use crate::frame::CanMsg;

/// NMT command specifiers.
#[derive(Clone, Copy, PartialEq, Eq, Debug, Hash)]
#[repr(u8)]
pub enum NmtCommand {
    /// Start remote node → Operational.
    Start = 0x01,
    /// Stop remote node → Stopped.
    Stop = 0x02,
    /// Enter Pre-operational.
    EnterPreOperational = 0x80,
    /// Reset node: application and communication parameters to their defaults.
    ResetNode = 0x81,
    /// Reset communication: communication parameters (0x1000–0x1FFF) to their defaults.
    ResetCommunication = 0x82,
}

impl TryFrom<u8> for NmtCommand {
    type Error = NmtError;
    fn try_from(raw: u8) -> Result<Self, NmtError> {
        Ok(match raw {
            0x01 => NmtCommand::Start,
            0x02 => NmtCommand::Stop,
            0x80 => NmtCommand::EnterPreOperational,
            0x81 => NmtCommand::ResetNode,
            0x82 => NmtCommand::ResetCommunication,
            other => return Err(NmtError::UnknownCommand(other)),
        })
    }
}

/// NMT states as they appear in heartbeat messages.
#[derive(Clone, Copy, PartialEq, Eq, Debug, Hash)]
#[repr(u8)]
pub enum NmtState {
    /// Initialising; on the wire this is the boot-up message.
    BootUp = 0x00,
    /// Stopped: only NMT and heartbeat.
    Stopped = 0x04,
    /// Operational: every service including PDOs.
    Operational = 0x05,
    /// Pre-operational: SDO, SYNC, EMCY, heartbeat; no PDOs.
    PreOperational = 0x7F,
}

impl TryFrom<u8> for NmtState {
    type Error = NmtError;
    fn try_from(raw: u8) -> Result<Self, NmtError> {
        Ok(match raw {
            0x00 => NmtState::BootUp,
            0x04 => NmtState::Stopped,
            0x05 => NmtState::Operational,
            0x7F => NmtState::PreOperational,
            other => return Err(NmtError::UnknownState(other)),
        })
    }
}

impl NmtState {
    /// SDO, SYNC and EMCY run in Pre-operational and Operational.
    pub const fn allows_sdo(self) -> bool {
        matches!(self, NmtState::PreOperational | NmtState::Operational)
    }

    /// PDOs run in Operational only.
    pub const fn allows_pdo(self) -> bool {
        matches!(self, NmtState::Operational)
    }
}

/// Reasons an NMT or heartbeat frame was not understood.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum NmtError {
    /// An NMT command frame must carry 2 bytes, a heartbeat 1.
    BadLength(usize),
    /// Command byte not defined by CiA 301.
    UnknownCommand(u8),
    /// State byte not defined by CiA 301.
    UnknownState(u8),
    /// Node byte above 127.
    BadNode(u8),
}

impl fmt::Display for NmtError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NmtError::BadLength(n) => write!(f, "NMT frame has {n} data bytes"),
            NmtError::UnknownCommand(c) => write!(f, "unknown NMT command 0x{c:02X}"),
            NmtError::UnknownState(s) => write!(f, "unknown NMT state 0x{s:02X}"),
            NmtError::BadNode(n) => write!(f, "NMT node byte {n} is above 127"),
        }
    }
}

impl core::error::Error for NmtError {}

/// Who an NMT command is for.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Target {
    /// Node byte 0: every node.
    All,
    /// One node.
    Node(NodeId),
}

impl Target {
    /// True if `node` must obey a command sent to this target.
    pub fn includes(self, node: NodeId) -> bool {
        match self {
            Target::All => true,
            Target::Node(n) => n == node,
        }
    }

    const fn raw(self) -> u8 {
        match self {
            Target::All => 0,
            Target::Node(n) => n.raw(),
        }
    }
}

/// The NMT command frame `[command, node]` on COB-ID 0x000.
pub fn encode_command(command: NmtCommand, target: Target) -> CanMsg {
    let mut data = [0u8; 8];
    data[0] = command as u8;
    data[1] = target.raw();
    CanMsg::from_parts(cob::NMT, data, 2)
}

/// Decode an NMT command frame (the caller checked its id is 0x000).
pub fn decode_command(msg: &CanMsg) -> Result<(NmtCommand, Target), NmtError> {
    let d = msg.data();
    if d.len() != 2 {
        return Err(NmtError::BadLength(d.len()));
    }
    let command = NmtCommand::try_from(d[0])?;
    let target = match d[1] {
        0 => Target::All,
        n => Target::Node(NodeId::new(n).ok_or(NmtError::BadNode(n))?),
    };
    Ok((command, target))
}

/// The heartbeat (or, with [`NmtState::BootUp`], the boot-up) frame of `node`.
pub fn encode_heartbeat(node: NodeId, state: NmtState) -> CanMsg {
    let mut data = [0u8; 8];
    data[0] = state as u8;
    CanMsg::from_parts(cob::heartbeat(node), data, 1)
}

/// The state in a heartbeat frame. Bit 7 (the node-guarding toggle) is ignored.
pub fn decode_heartbeat(msg: &CanMsg) -> Result<NmtState, NmtError> {
    match msg.data() {
        [s] => NmtState::try_from(s & 0x7F),
        d => Err(NmtError::BadLength(d.len())),
    }
}

/// What an NMT command did to a slave.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum NmtAction {
    /// The state changed.
    StateChanged {
        /// Before.
        from: NmtState,
        /// After.
        to: NmtState,
    },
    /// Reset node requested: the node is initialising; the application resets its own
    /// state and the node's object dictionary, then calls [`NmtSlave::boot`].
    ResetNode,
    /// Reset communication requested: as [`NmtAction::ResetNode`] for the communication
    /// area (0x1000–0x1FFF) only.
    ResetCommunication,
}

/// The slave's NMT state machine.
///
/// Starts in [`NmtState::BootUp`] (initialising); [`NmtSlave::boot`] finishes
/// initialisation, enters Pre-operational and returns the boot-up frame to send.
#[derive(Clone, Copy, Debug)]
pub struct NmtSlave {
    node: NodeId,
    state: NmtState,
}

impl NmtSlave {
    /// A node in Initialisation.
    pub const fn new(node: NodeId) -> Self {
        NmtSlave {
            node,
            state: NmtState::BootUp,
        }
    }

    /// Current state.
    pub const fn state(&self) -> NmtState {
        self.state
    }

    /// This node's id.
    pub const fn node(&self) -> NodeId {
        self.node
    }

    /// Finish initialisation: enter Pre-operational and return the boot-up frame.
    pub fn boot(&mut self) -> CanMsg {
        self.state = NmtState::PreOperational;
        encode_heartbeat(self.node, NmtState::BootUp)
    }

    /// Apply an NMT command frame. `Ok(None)` when the command is for another node or
    /// changes nothing; while initialising, commands are ignored.
    pub fn handle(&mut self, msg: &CanMsg) -> Result<Option<NmtAction>, NmtError> {
        let (command, target) = decode_command(msg)?;
        if !target.includes(self.node) || self.state == NmtState::BootUp {
            return Ok(None);
        }
        let to = match command {
            NmtCommand::Start => NmtState::Operational,
            NmtCommand::Stop => NmtState::Stopped,
            NmtCommand::EnterPreOperational => NmtState::PreOperational,
            NmtCommand::ResetNode => {
                self.state = NmtState::BootUp;
                return Ok(Some(NmtAction::ResetNode));
            }
            NmtCommand::ResetCommunication => {
                self.state = NmtState::BootUp;
                return Ok(Some(NmtAction::ResetCommunication));
            }
        };
        let from = self.state;
        if from == to {
            return Ok(None);
        }
        self.state = to;
        Ok(Some(NmtAction::StateChanged { from, to }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn n(raw: u8) -> NodeId {
        NodeId::new(raw).unwrap()
    }

    #[test]
    fn wire_codes_round_trip() {
        for c in [
            NmtCommand::Start,
            NmtCommand::Stop,
            NmtCommand::EnterPreOperational,
            NmtCommand::ResetNode,
            NmtCommand::ResetCommunication,
        ] {
            assert_eq!(NmtCommand::try_from(c as u8), Ok(c));
        }
        for s in [
            NmtState::BootUp,
            NmtState::Stopped,
            NmtState::Operational,
            NmtState::PreOperational,
        ] {
            assert_eq!(NmtState::try_from(s as u8), Ok(s));
        }
        assert_eq!(NmtCommand::try_from(0x03), Err(NmtError::UnknownCommand(3)));
        assert_eq!(NmtState::try_from(0x01), Err(NmtError::UnknownState(1)));
    }

    #[test]
    fn command_frames_are_two_bytes_on_id_zero() {
        let m = encode_command(NmtCommand::Start, Target::Node(n(3)));
        assert_eq!(m.id(), 0);
        assert_eq!(m.data(), &[0x01, 0x03]);
        assert_eq!(
            decode_command(&m),
            Ok((NmtCommand::Start, Target::Node(n(3))))
        );
        let all = encode_command(NmtCommand::ResetNode, Target::All);
        assert_eq!(all.data(), &[0x81, 0x00]);
        let short = CanMsg::new(0, &[1]).unwrap();
        assert_eq!(decode_command(&short), Err(NmtError::BadLength(1)));
        let bad = CanMsg::new(0, &[1, 200]).unwrap();
        assert_eq!(decode_command(&bad), Err(NmtError::BadNode(200)));
    }

    #[test]
    fn boot_up_then_state_changes() {
        let mut s = NmtSlave::new(n(7));
        assert_eq!(s.state(), NmtState::BootUp);
        // Commands before boot are ignored.
        let start = encode_command(NmtCommand::Start, Target::All);
        assert_eq!(s.handle(&start), Ok(None));
        let boot = s.boot();
        assert_eq!(boot.id(), 0x707);
        assert_eq!(boot.data(), &[0x00]);
        assert_eq!(s.state(), NmtState::PreOperational);
        assert_eq!(
            s.handle(&start),
            Ok(Some(NmtAction::StateChanged {
                from: NmtState::PreOperational,
                to: NmtState::Operational
            }))
        );
        assert_eq!(s.handle(&start), Ok(None), "no change, no action");
        let other = encode_command(NmtCommand::Stop, Target::Node(n(8)));
        assert_eq!(s.handle(&other), Ok(None));
        assert_eq!(s.state(), NmtState::Operational);
        let stop = encode_command(NmtCommand::Stop, Target::Node(n(7)));
        s.handle(&stop).unwrap();
        assert_eq!(s.state(), NmtState::Stopped);
        let reset = encode_command(NmtCommand::ResetCommunication, Target::Node(n(7)));
        assert_eq!(s.handle(&reset), Ok(Some(NmtAction::ResetCommunication)));
        assert_eq!(s.state(), NmtState::BootUp);
    }

    #[test]
    fn heartbeat_decodes_state_and_rejects_junk() {
        let hb = encode_heartbeat(n(2), NmtState::Operational);
        assert_eq!(hb.id(), 0x702);
        assert_eq!(decode_heartbeat(&hb), Ok(NmtState::Operational));
        let toggled = CanMsg::new(0x702, &[0x85]).unwrap();
        assert_eq!(decode_heartbeat(&toggled), Ok(NmtState::Operational));
        let long = CanMsg::new(0x702, &[5, 0]).unwrap();
        assert_eq!(decode_heartbeat(&long), Err(NmtError::BadLength(2)));
    }
}
