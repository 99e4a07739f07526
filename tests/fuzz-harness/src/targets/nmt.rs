//! NMT command parsing and the slave state machine, alone and inside a slave node over
//! the drive's dictionary.
//!
//! Invariants: `decode_command` accepts exactly the 2-byte frames with a CiA 301 command
//! and a node byte 0..=127, and `encode_command` inverts it; `NmtSlave` and `SlaveNode`
//! follow the CiA 301 state table (a model here), reset commands reboot the node with a
//! boot-up frame, reset node restores every entry and reset communication every
//! 0x1000–0x1FFF entry to its default; heartbeat decoding ignores only the toggle bit.

use crate::{drive_node, drive_od, Bytes, NODE};
use tether_canopen::nmt::{self, NmtAction, NmtCommand, NmtError, NmtSlave, NmtState, Target};
use tether_canopen::slave::SlaveNode;
use tether_canopen::{CanMsg, Instant, NodeId};
use tether_hal::time::Duration;

fn command(raw: u8) -> Option<NmtCommand> {
    Some(match raw {
        0x01 => NmtCommand::Start,
        0x02 => NmtCommand::Stop,
        0x80 => NmtCommand::EnterPreOperational,
        0x81 => NmtCommand::ResetNode,
        0x82 => NmtCommand::ResetCommunication,
        _ => return None,
    })
}

/// The model: the state after `cmd` from `from` (None: a reset, the node reboots).
fn model(from: NmtState, cmd: NmtCommand) -> Option<NmtState> {
    if from == NmtState::BootUp {
        return Some(from);
    }
    match cmd {
        NmtCommand::Start => Some(NmtState::Operational),
        NmtCommand::Stop => Some(NmtState::Stopped),
        NmtCommand::EnterPreOperational => Some(NmtState::PreOperational),
        NmtCommand::ResetNode | NmtCommand::ResetCommunication => None,
    }
}

fn check_decode(d: &[u8]) {
    let m = CanMsg::new(0, d).expect("≤ 8 bytes");
    let r = nmt::decode_command(&m);
    match d {
        [c, n] => match (command(*c), *n) {
            (None, _) => assert_eq!(r, Err(NmtError::UnknownCommand(*c))),
            (Some(_), 128..) => assert_eq!(r, Err(NmtError::BadNode(*n))),
            (Some(cmd), n) => {
                let target = NodeId::new(n).map_or(Target::All, Target::Node);
                assert_eq!(r, Ok((cmd, target)));
                assert_eq!(nmt::encode_command(cmd, target), m, "encode inverts decode");
            }
        },
        _ => assert_eq!(r, Err(NmtError::BadLength(d.len()))),
    }
}

fn check_heartbeat(d: &[u8]) {
    let node = NodeId::new(NODE).expect("node");
    let m = CanMsg::new(0x700 + u16::from(NODE), d).expect("≤ 8 bytes");
    match (nmt::decode_heartbeat(&m), d) {
        (Ok(s), [b]) => {
            assert_eq!(s as u8, b & 0x7F);
            assert_eq!(nmt::encode_heartbeat(node, s).data(), &[s as u8]);
        }
        (Err(NmtError::UnknownState(s)), [b]) => assert_eq!(s, b & 0x7F),
        (Err(NmtError::BadLength(n)), d) => assert!(n == d.len() && n != 1),
        (r, d) => panic!("heartbeat {d:02X?} decoded as {r:?}"),
    }
}

/// Every readable entry of `node`'s dictionary in `first..=last` equals a fresh one's.
fn at_defaults<const N: usize>(node: &SlaveNode<N, 0>, first: u16, last: u16) {
    let fresh = drive_od();
    for d in node.od().descriptors() {
        if d.index < first || d.index > last {
            continue;
        }
        let (mut a, mut b) = ([0u8; 8], [0u8; 8]);
        let x = node
            .od()
            .sdo_read(d.index, d.sub, &mut a)
            .map(|n| a[..n].to_vec());
        let y = fresh
            .sdo_read(d.index, d.sub, &mut b)
            .map(|n| b[..n].to_vec());
        assert_eq!(
            x, y,
            "0x{:04X}:{} not at its default after reset",
            d.index, d.sub
        );
    }
}

/// One fuzz input through the target (panics on a broken invariant).
pub fn run(data: &[u8]) {
    let me = NodeId::new(NODE).expect("node");
    let mut alone = NmtSlave::new(me);
    let mut node = drive_node();
    let mut now = Instant::ZERO;
    let mut b = Bytes::new(data);
    if b.u8() & 1 == 0 {
        // Sometimes test the pre-boot state too.
        let _ = alone.boot();
    }
    while !b.is_empty() {
        let op = b.u8();
        match op {
            0x00..=0x7F => {
                let len = usize::from(op % 4);
                let d = b.array::<3>();
                let d = &d[..len.min(3)];
                check_decode(d);
                check_heartbeat(d);
                let m = CanMsg::new(0, d).expect("≤ 3 bytes");
                // The standalone state machine against the model.
                let before = alone.state();
                let r = alone.handle(&m);
                match nmt::decode_command(&m) {
                    Err(e) => assert_eq!(r, Err(e)),
                    Ok((_, t)) if !t.includes(me) => {
                        assert_eq!(r, Ok(None));
                        assert_eq!(alone.state(), before);
                    }
                    Ok((cmd, _)) => match model(before, cmd) {
                        Some(to) => {
                            assert_eq!(alone.state(), to, "{before:?} + {cmd:?}");
                            let want = (to != before)
                                .then_some(NmtAction::StateChanged { from: before, to });
                            assert_eq!(r, Ok(want));
                        }
                        None => {
                            let want = if cmd == NmtCommand::ResetNode {
                                NmtAction::ResetNode
                            } else {
                                NmtAction::ResetCommunication
                            };
                            assert_eq!(r, Ok(Some(want)));
                            assert_eq!(alone.state(), NmtState::BootUp);
                            let boot = alone.boot();
                            assert_eq!(boot, nmt::encode_heartbeat(me, NmtState::BootUp));
                        }
                    },
                }
                // The node: the same table, resets reboot at once.
                let before = node.nmt_state();
                while node.poll_transmit_msg().is_some() {}
                node.handle_msg(now, &m);
                let out: Vec<CanMsg> = std::iter::from_fn(|| node.poll_transmit_msg()).collect();
                let boot = nmt::encode_heartbeat(me, NmtState::BootUp);
                match nmt::decode_command(&m) {
                    Ok((cmd, t)) if t.includes(me) => match model(before, cmd) {
                        Some(to) => {
                            assert_eq!(node.nmt_state(), to, "node: {before:?} + {cmd:?}");
                            assert!(!out.contains(&boot), "boot-up without a reset");
                        }
                        None => {
                            assert_eq!(node.nmt_state(), NmtState::PreOperational);
                            assert_eq!(out.first(), Some(&boot), "reset sends boot-up first");
                            let (first, last) = if cmd == NmtCommand::ResetNode {
                                (0x0000, 0xFFFF)
                            } else {
                                (0x1000, 0x1FFF)
                            };
                            at_defaults(&node, first, last);
                        }
                    },
                    _ => assert_eq!(node.nmt_state(), before, "ignored frame changed state"),
                }
            }
            0x80..=0xBF => {
                // An SDO request (changes the dictionary so resets have work to do).
                let d: [u8; 8] = b.array();
                let m = CanMsg::new(0x600 + u16::from(NODE), &d).expect("8 bytes");
                let before = node.nmt_state();
                node.handle_msg(now, &m);
                assert_eq!(node.nmt_state(), before, "SDO changed the NMT state");
            }
            0xC0..=0xDF => {
                now += Duration::from_micros(u64::from(b.u32() % 1_000_000));
                let before = node.nmt_state();
                node.handle_timeout(now);
                assert_eq!(node.nmt_state(), before, "a timeout changed the NMT state");
            }
            0xE0..=0xFF => {
                let id = b.u16() & 0x7FF;
                let n = usize::from(b.u8() % 9);
                let d: [u8; 8] = b.array();
                let m = CanMsg::new(id, &d[..n]).expect("≤ 8 bytes");
                let before = node.nmt_state();
                node.handle_msg(now, &m);
                if id != 0 {
                    assert_eq!(
                        node.nmt_state(),
                        before,
                        "non-NMT frame {m:?} changed state"
                    );
                }
            }
        }
        while node.poll_transmit_msg().is_some() {}
        while node.poll_event().is_some() {}
    }
}
