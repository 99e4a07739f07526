//! Heartbeat and SYNC parsing, production and consumption.
//!
//! Input: `overflow: u8`, `period_ns: u32`, then steps (`op: u8`, 8 bytes).
//! Invariants: `SyncConsumer` accepts only its COB-ID with 0 or 1 bytes; the producer's
//! counter runs 1..=overflow; each `handle_timeout` at or after the deadline sends one
//! SYNC and moves the deadline past `now`; a heartbeat consumer reports a node lost once
//! per silence, only for watched nodes, and never before its timeout.

use crate::Bytes;
use tether_canopen::heartbeat::{HeartbeatConsumer, HeartbeatEvent, HeartbeatProducer};
use tether_canopen::nmt::{self, NmtState};
use tether_canopen::sync::{self, SyncConsumer, SyncError, SyncProducer};
use tether_canopen::{CanMsg, Instant, NodeId};
use tether_hal::time::Duration;

/// One fuzz input through the target (panics on a broken invariant).
pub fn run(data: &[u8]) {
    let mut b = Bytes::new(data);
    let overflow = b.u8();
    let period = Duration::from_nanos(u64::from(b.u32()));
    let mut producer = match SyncProducer::new(period, overflow) {
        Ok(p) => Some(p),
        Err(SyncError::ZeroPeriod) => {
            assert!(period.is_zero());
            None
        }
        Err(SyncError::BadOverflow(v)) => {
            assert!(v == overflow && (v == 1 || v > 240));
            None
        }
        Err(e) => panic!("{e:?}"),
    };
    let consumer = SyncConsumer::new(b.u16() & 0x7FF);
    let mut hb: HeartbeatConsumer<4> = HeartbeatConsumer::new();
    let mut hb_producer = HeartbeatProducer::new();
    // Last heartbeat heard per watched node, and its timeout.
    let mut heard: [Option<(NodeId, Duration, Option<Instant>)>; 4] = [None; 4];
    let mut now = Instant::ZERO;
    let mut last_counter = 0u8;
    while !b.is_empty() {
        let op = b.u8();
        let d: [u8; 8] = b.array();
        match op % 8 {
            0 => {
                // Any frame at the SYNC consumer and the heartbeat consumer.
                let id = u16::from_le_bytes([d[0], d[1]]) & 0x7FF;
                let n = usize::from(d[2] % 9).min(5);
                let m = CanMsg::new(id, &d[3..3 + n]).expect("≤ 5 bytes");
                match consumer.handle(&m) {
                    Ok(None) => assert_ne!(id, consumer.cob_id()),
                    Ok(Some(info)) => {
                        assert_eq!(id, consumer.cob_id());
                        assert_eq!(info.counter, m.data().first().copied());
                        assert!(n <= 1);
                    }
                    Err(SyncError::BadLength(k)) => assert!(k == n && n > 1),
                    Err(e) => panic!("{e:?}"),
                }
                let e = hb.handle(now, &m);
                heartbeat_event(&mut heard, now, &m, e);
            }
            1 => {
                let slot = usize::from(d[0] % 5);
                let raw = u32::from_le_bytes([d[1], d[2], d[3], d[4]]);
                if hb.configure_raw(slot, raw).is_ok() {
                    let node = NodeId::new((raw >> 16) as u8);
                    let ms = (raw & 0xFFFF) as u64;
                    heard[slot] = match node {
                        Some(n) if ms > 0 && (raw >> 16) & 0xFF == u32::from(n.raw()) => {
                            Some((n, Duration::from_millis(ms), None))
                        }
                        _ => None,
                    };
                }
            }
            2 => {
                // A heartbeat from a watched node, in some state.
                if let Some((n, _, _)) = heard[usize::from(d[0] % 4)] {
                    let state = [
                        NmtState::BootUp,
                        NmtState::Stopped,
                        NmtState::Operational,
                        NmtState::PreOperational,
                    ][usize::from(d[1] % 4)];
                    let m = nmt::encode_heartbeat(n, state);
                    let e = hb.handle(now, &m);
                    heartbeat_event(&mut heard, now, &m, e);
                }
            }
            3 => {
                now +=
                    Duration::from_nanos(u64::from(u32::from_le_bytes([d[0], d[1], d[2], d[3]])));
                hb.handle_timeout(now);
                while let Some(e) = hb.poll_event() {
                    let HeartbeatEvent::HeartbeatLost { node } = e else {
                        panic!("poll_event gave {e:?}");
                    };
                    let w = heard
                        .iter_mut()
                        .flatten()
                        .find(|w| w.0 == node)
                        .expect("watched");
                    let last =
                        w.2.take()
                            .expect("lost reported twice or before any heartbeat");
                    assert!(now >= last + w.1, "lost before the timeout");
                }
                if let Some(t) = hb.poll_timeout() {
                    assert!(t > now, "consumer deadline {t:?} not after {now:?}");
                }
                if let Some(p) = producer.as_mut() {
                    let due = p.poll_timeout();
                    let sent = p.handle_timeout(now);
                    assert_eq!(sent.is_some(), due.is_some_and(|t| t <= now));
                    if let Some(s) = sent {
                        sync_counter(&s, overflow, &mut last_counter);
                        let next = p.poll_timeout().expect("running");
                        assert!(next > now || next == Instant::from_nanos(u64::MAX));
                    }
                }
                if let Some(m) = hb_producer.handle_timeout(
                    now,
                    NodeId::new(1).expect("1"),
                    NmtState::Operational,
                ) {
                    assert_eq!(nmt::decode_heartbeat(&m), Ok(NmtState::Operational));
                    assert!(hb_producer
                        .poll_timeout()
                        .is_some_and(|t| t > now || t == Instant::from_nanos(u64::MAX)));
                }
            }
            4 => {
                if let Some(p) = producer.as_mut() {
                    let at = Instant::from_nanos(u64::from_le_bytes(d));
                    p.start(at.max(now));
                    last_counter = 0;
                }
            }
            5 => {
                if let Some(p) = producer.as_mut() {
                    let s = p.produce();
                    sync_counter(&s, overflow, &mut last_counter);
                }
            }
            6 => {
                // Jump far ahead (end of time included).
                now = Instant::from_nanos(now.as_nanos().saturating_add(u64::from_le_bytes(d)));
            }
            _ => hb_producer.set_period_ms(now, u16::from_le_bytes([d[0], d[1]])),
        }
    }
    let _ = sync::encode(None);
}

fn sync_counter(s: &CanMsg, overflow: u8, last: &mut u8) {
    assert_eq!(s.id(), 0x080);
    if overflow == 0 {
        assert!(s.is_empty());
        return;
    }
    let c = s.data()[0];
    assert!(
        (1..=overflow).contains(&c),
        "counter {c} outside 1..={overflow}"
    );
    let want = if *last >= overflow { 1 } else { *last + 1 };
    assert_eq!(c, want, "counter after {last}");
    *last = c;
}

fn heartbeat_event(
    heard: &mut [Option<(NodeId, Duration, Option<Instant>)>; 4],
    now: Instant,
    m: &CanMsg,
    e: Option<HeartbeatEvent>,
) {
    let from = match tether_canopen::cob::classify(m.id()) {
        tether_canopen::cob::Function::Heartbeat(n) => Some(n),
        _ => None,
    };
    let watched = heard.iter_mut().flatten().find(|w| Some(w.0) == from);
    let valid = nmt::decode_heartbeat(m).is_ok();
    match (watched, valid) {
        (Some(w), true) => w.2 = Some(now),
        _ => assert_eq!(e, None, "event {e:?} for {m:?}"),
    }
    if let Some(e) = e {
        match e {
            HeartbeatEvent::BootUp { node } | HeartbeatEvent::StateChanged { node, .. } => {
                assert_eq!(Some(node), from)
            }
            HeartbeatEvent::HeartbeatLost { .. } => panic!("handle reported a loss"),
        }
    }
}
