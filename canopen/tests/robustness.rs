//! Property tests: a slave node fed arbitrary frames and timeouts never panics, keeps its
//! queues bounded, and answers every SDO request while it may.

mod support;

use proptest::prelude::*;
use support::rig::{drive_od, NODE};
use tether_canopen::nmt::{self, NmtCommand, NmtState, Target};
use tether_canopen::od::ObjectDictionary;
use tether_canopen::slave::SlaveNode;
use tether_canopen::{CanMsg, Instant};

#[derive(Clone, Debug)]
enum Input {
    Frame(u16, Vec<u8>),
    Sdo([u8; 8]),
    Nmt(u8),
    Wait(u32),
}

fn input() -> impl Strategy<Value = Input> {
    prop_oneof![
        4 => (0u16..0x800, proptest::collection::vec(any::<u8>(), 0..=8))
            .prop_map(|(id, d)| Input::Frame(id, d)),
        4 => any::<[u8; 8]>().prop_map(Input::Sdo),
        1 => prop_oneof![Just(0x01u8), Just(0x02), Just(0x80), Just(0x81), Just(0x82)]
            .prop_map(Input::Nmt),
        2 => (0u32..2_000_000).prop_map(Input::Wait),
    ]
}

/// Every entry holds the same bits in both dictionaries.
fn same_values<const N: usize, const B: usize>(
    a: &ObjectDictionary<N, B>,
    b: &ObjectDictionary<N, B>,
) -> bool {
    a.descriptors().iter().all(|d| {
        a.raw(d.index, d.sub) == b.raw(d.index, d.sub)
            && a.bytes(d.index, d.sub) == b.bytes(d.index, d.sub)
    })
}

proptest! {
    #[test]
    fn slave_survives_anything(inputs in proptest::collection::vec(input(), 1..80)) {
        let mut node = SlaveNode::new(drive_od());
        let mut now = Instant::ZERO;
        node.boot(now);
        for i in inputs {
            match i {
                Input::Frame(id, d) => {
                    // A frame the node says did not concern it changed nothing.
                    while node.poll_transmit_msg().is_some() {}
                    while node.poll_event().is_some() {}
                    let deadline = node.poll_timeout();
                    let od = node.od().clone();
                    if !node.handle_msg(now, &CanMsg::new(id, &d).unwrap()) {
                        prop_assert!(node.poll_transmit_msg().is_none(), "{id:03X}: output");
                        prop_assert!(!node.has_events(), "{id:03X}: events");
                        prop_assert_eq!(node.poll_timeout(), deadline, "{:03X}: deadline", id);
                        prop_assert!(same_values(&od, node.od()), "{id:03X}: dictionary");
                    }
                }
                Input::Sdo(d) => {
                    let state = node.nmt_state();
                    while node.poll_transmit_msg().is_some() {}
                    node.handle_msg(now, &CanMsg::new(0x600 + NODE as u16, &d).unwrap());
                    let answers = std::iter::from_fn(|| node.poll_transmit_msg())
                        .filter(|m| m.id() == 0x580 + NODE as u16)
                        .count();
                    let expected = usize::from(state.allows_sdo() && d[0] >> 5 != 4);
                    prop_assert_eq!(answers, expected, "state {:?} request {:02X?}", state, d);
                }
                Input::Nmt(c) => {
                    let cmd = NmtCommand::try_from(c).unwrap();
                    node.handle_msg(now, &nmt::encode_command(cmd, Target::All));
                    prop_assert_ne!(node.nmt_state(), NmtState::BootUp);
                }
                Input::Wait(us) => {
                    now += tether_hal::time::Duration::from_micros(us.into());
                    node.handle_timeout(now);
                }
            }
            while node.poll_transmit_msg().is_some() {}
            while node.poll_event().is_some() {}
            if let Some(t) = node.poll_timeout() {
                // A deadline in the past is served by the next handle_timeout.
                if t <= now {
                    node.handle_timeout(now);
                    prop_assert!(node.poll_timeout().is_none_or(|t2| t2 > now));
                }
            }
        }
    }
}
