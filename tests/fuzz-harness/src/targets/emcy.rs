//! EMCY parsing and production.
//!
//! Input: a frame (`len: u8`, 8 bytes), then producer steps (`op: u8`, 8 bytes).
//! Invariants: `EmcyMessage::decode` accepts exactly 8-byte frames and `encode` inverts
//! it byte for byte; known codes round-trip through `EmcyCode`; `class_bits` always sets
//! the generic bit except for "no error"; the producer never sends two messages closer
//! than its inhibit time, sends them in order, and loses none it did not count.

use crate::Bytes;
use tether_canopen::emcy::{self, EmcyCode, EmcyError, EmcyMessage, EmcyProducer, ErrorRegister};
use tether_canopen::{CanMsg, Instant, NodeId};
use tether_hal::time::Duration;

/// One fuzz input through the target (panics on a broken invariant).
pub fn run(data: &[u8]) {
    let mut b = Bytes::new(data);
    let node = NodeId::new((b.u8() % 127) + 1).expect("1..=127");
    let len = usize::from(b.u8() % 9);
    let d: [u8; 8] = b.array();
    let m = CanMsg::new(emcy_id(node), &d[..len]).expect("≤ 8 bytes");
    match EmcyMessage::decode(&m) {
        Ok(msg) => {
            assert_eq!(len, 8);
            assert_eq!(msg.encode(node), m, "encode inverts decode");
            assert_eq!(msg.code, u16::from_le_bytes([d[0], d[1]]));
            assert_eq!(msg.register, ErrorRegister(d[2]));
            match (EmcyCode::try_from(msg.code), msg.known_code()) {
                (Ok(c), Some(k)) => {
                    assert_eq!(c, k);
                    assert_eq!(c as u16, msg.code);
                    assert_eq!(c.register_bits(), emcy::class_bits(msg.code));
                }
                (Err(EmcyError::UnknownCode(c)), None) => assert_eq!(c, msg.code),
                other => panic!("code 0x{:04X}: {other:?}", msg.code),
            }
            let bits = emcy::class_bits(msg.code);
            assert_eq!(
                bits.contains(ErrorRegister::GENERIC),
                msg.code >> 12 != 0,
                "generic bit of 0x{:04X}",
                msg.code
            );
            assert!(bits.union(msg.register).contains(msg.register));
        }
        Err(e) => {
            assert_eq!(e, EmcyError::BadLength(len));
            assert_ne!(len, 8);
        }
    }

    // The producer: pushes and polls at increasing times.
    let mut p = EmcyProducer::new();
    let inhibit_units = b.u16();
    p.set_inhibit_100us(inhibit_units);
    let inhibit = Duration::from_micros(100 * u64::from(inhibit_units));
    let mut now = Instant::ZERO;
    let mut last_sent: Option<Instant> = None;
    let mut pushed: std::collections::VecDeque<EmcyMessage> = Default::default();
    let mut dropped_seen = 0;
    while !b.is_empty() {
        let op = b.u8();
        let d: [u8; 8] = b.array();
        if op & 1 == 0 {
            let mut manufacturer = [0u8; 5];
            manufacturer.copy_from_slice(&d[3..]);
            let msg = EmcyMessage {
                code: u16::from_le_bytes([d[0], d[1]]),
                register: ErrorRegister(d[2]),
                manufacturer,
            };
            p.push(msg);
            if p.dropped() == dropped_seen {
                pushed.push_back(msg);
            } else {
                dropped_seen = p.dropped();
            }
        } else {
            now += Duration::from_micros(u64::from(
                u32::from_le_bytes([d[0], d[1], d[2], d[3]]) % 10_000_000,
            ));
            if op & 2 != 0 {
                p.clear();
                pushed.clear();
                last_sent = None;
                continue;
            }
            if let Some(t) = p.poll_timeout() {
                assert!(!pushed.is_empty(), "timeout with nothing waiting");
                if let Some(l) = last_sent {
                    assert!(t >= l + inhibit || inhibit.is_zero());
                }
            }
            while let Some(f) = p.poll_transmit(now, node) {
                if let Some(l) = last_sent {
                    assert!(now >= l + inhibit, "sent {now:?} within inhibit of {l:?}");
                }
                last_sent = Some(now);
                let want = pushed.pop_front().expect("sent a message never pushed");
                assert_eq!(EmcyMessage::decode(&f), Ok(want), "in order");
                assert_eq!(f.id(), emcy_id(node));
            }
        }
    }
}

fn emcy_id(n: NodeId) -> u16 {
    tether_canopen::cob::emcy(n)
}
