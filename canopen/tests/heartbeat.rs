//! Heartbeat production (0x1017) and consumption (0x1016) on a slave node.

mod support;

use support::rig::Rig;
use support::*;
use tether_canopen::emcy::{EmcyCode, EmcyMessage, ErrorRegister};
use tether_canopen::heartbeat::HeartbeatEvent;
use tether_canopen::nmt::{self, NmtCommand, NmtState};
use tether_canopen::sdo::{SdoClientEvent, SdoFailure};
use tether_canopen::slave::Event;
use tether_canopen::{AbortCode, Instant};
use tether_hal::time::Duration;

fn ms(v: u64) -> Instant {
    Instant::from_micros(v * 1000)
}

#[test]
fn producer_follows_0x1017_and_reports_the_current_state() {
    let mut r = Rig::new();
    r.advance_to(ms(1000));
    assert!(r.sent_with_id(0x703).is_empty(), "0x1017 = 0: no heartbeat");
    r.write(0x1017, 0, &100u16.to_le_bytes());
    let t0 = r.time;
    r.advance_to(t0 + Duration::from_millis(350));
    let hb: Vec<(Instant, Vec<u8>)> = r
        .sent
        .iter()
        .filter(|(_, m)| m.id() == 0x703)
        .map(|(t, m)| (*t, m.data().to_vec()))
        .collect();
    assert_eq!(hb.len(), 3);
    for (k, (t, d)) in hb.iter().enumerate() {
        assert_eq!(*t, t0 + Duration::from_millis(100 * (k as u64 + 1)));
        assert_eq!(d, &[0x7F]);
    }
    r.nmt(NmtCommand::Start);
    r.clear();
    r.advance(Duration::from_millis(100));
    assert_eq!(r.sent_with_id(0x703)[0].data(), &[0x05]);
    r.write(0x1017, 0, &0u16.to_le_bytes());
    r.clear();
    r.advance(Duration::from_millis(1000));
    assert!(r.sent_with_id(0x703).is_empty());
}

#[test]
fn consumer_reports_loss_with_event_and_emcy_then_recovery() {
    let mut r = Rig::new();
    // Watch the master (node 1) with 50 ms.
    r.write_u32(0x1016, 1, (1 << 16) | 50);
    r.clear();
    r.advance_to(ms(500));
    assert!(r.events.is_empty(), "not armed before the first heartbeat");
    let master_hb = nmt::encode_heartbeat(node(1), NmtState::Operational);
    r.send(master_hb);
    assert_eq!(
        r.events,
        [Event::Heartbeat(HeartbeatEvent::StateChanged {
            node: node(1),
            state: NmtState::Operational
        })]
    );
    // Regular heartbeats keep it alive.
    for _ in 0..10 {
        r.advance(Duration::from_millis(40));
        r.send(master_hb);
    }
    assert_eq!(r.events.len(), 1);
    r.clear();
    let last = r.time;
    r.advance(Duration::from_millis(49));
    assert!(r.events.is_empty());
    r.advance(Duration::from_millis(1));
    assert_eq!(
        r.events,
        [Event::Heartbeat(HeartbeatEvent::HeartbeatLost {
            node: node(1)
        })]
    );
    assert_eq!(r.time, last + Duration::from_millis(50));
    let emcy = r.sent_with_id(0x083);
    assert_eq!(emcy.len(), 1);
    let msg = EmcyMessage::decode(&emcy[0]).unwrap();
    assert_eq!(msg.known_code(), Some(EmcyCode::HeartbeatError));
    assert!(msg.register.contains(ErrorRegister::COMMUNICATION));
    assert!(msg.register.contains(ErrorRegister::GENERIC));
    assert_eq!(msg.manufacturer[0], 1, "which node was lost");
    assert_eq!(r.node.od().read_u8(0x1001, 0), Ok(msg.register.0));
    // Reported once.
    r.clear();
    r.advance(Duration::from_millis(500));
    assert!(r.events.is_empty());
    r.send(master_hb);
    assert!(matches!(
        r.events[..],
        [Event::Heartbeat(HeartbeatEvent::StateChanged { .. })]
    ));
    r.node.clear_errors(r.time);
    r.drain();
    let reset = r.sent_with_id(0x083);
    assert_eq!(reset.last().unwrap().data(), &[0, 0, 0, 0, 0, 0, 0, 0]);
}

#[test]
fn boot_up_of_a_watched_node_is_reported() {
    let mut r = Rig::new();
    r.write_u32(0x1016, 2, (9 << 16) | 100);
    r.clear();
    r.send(nmt::encode_heartbeat(node(9), NmtState::BootUp));
    assert_eq!(
        r.events,
        [Event::Heartbeat(HeartbeatEvent::BootUp { node: node(9) })]
    );
}

#[test]
fn duplicate_consumer_entries_are_refused() {
    let mut r = Rig::new();
    assert!(matches!(
        r.write_u32(0x1016, 1, (1 << 16) | 50),
        SdoClientEvent::WriteDone { .. }
    ));
    let e = r.write_u32(0x1016, 2, (1 << 16) | 80);
    assert_eq!(
        e,
        SdoClientEvent::Failed {
            addr: tether_canopen::sdo::ObjectAddr::new(0x1016, 2),
            error: SdoFailure::ServerAbort(AbortCode::ParameterIncompatible as u32)
        }
    );
    // Node 0 or time 0 disables an entry and never conflicts.
    assert!(matches!(
        r.write_u32(0x1016, 2, 1 << 16),
        SdoClientEvent::WriteDone { .. }
    ));
    let e = r.write_u32(0x1016, 5, 0);
    assert!(
        matches!(e, SdoClientEvent::Failed { error: SdoFailure::ServerAbort(c), .. } if c == AbortCode::NoSuchSubIndex as u32)
    );
}

#[test]
fn loss_is_detected_in_stopped_too() {
    let mut r = Rig::new();
    r.write_u32(0x1016, 1, (1 << 16) | 20);
    r.send(nmt::encode_heartbeat(node(1), NmtState::Operational));
    r.nmt(NmtCommand::Start);
    r.nmt(NmtCommand::Stop);
    r.clear();
    r.advance(Duration::from_millis(25));
    assert!(r
        .events
        .contains(&Event::Heartbeat(HeartbeatEvent::HeartbeatLost {
            node: node(1)
        })));
    assert!(r.sent_with_id(0x083).is_empty(), "no EMCY while stopped");
}
