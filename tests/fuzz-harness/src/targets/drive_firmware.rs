//! The whole drive firmware (CiA 301 slave, CiA 402 state machine, cascade, protection)
//! over a stub board, fed arbitrary frames, SDO requests, NMT commands, sensor readings
//! and current-loop ticks.
//!
//! Invariants: no panic; every SDO request the node may serve gets exactly one response
//! of its kind or an abort with a CiA 301 code; the statusword always decodes to a
//! CiA 402 state; queues never drop frames when drained after every input.

use std::sync::OnceLock;

use crate::{check_sdo_response, node, Bytes, NODE};
use tether_canopen::cia402::State402;
use tether_canopen::{CanMsg, Instant};
use tether_firmware_sim::drive::{Board, DriveFirmware, DriveParams, SensorFault};
use tether_firmware_sim::sim::config::{RigKind, SimRigConfig};
use tether_hal::time::Duration;

/// A board whose sensors read what the input says.
struct Stub {
    count: u32,
    current_a: f32,
    supply_v: f32,
    fail: u8,
}

impl Board for Stub {
    fn set_duty(&mut self, duty: f32) -> f32 {
        assert!(duty.is_finite() || duty.is_nan(), "duty {duty}");
        duty.clamp(-1.0, 1.0)
    }
    fn enable_bridge(&mut self, _on: bool) {}
    fn encoder_count(&mut self) -> Result<u32, SensorFault> {
        if self.fail & 1 != 0 {
            Err(SensorFault::Encoder)
        } else {
            Ok(self.count)
        }
    }
    fn counts_per_revolution(&self) -> u32 {
        4096
    }
    fn current_a(&mut self) -> Result<f32, SensorFault> {
        if self.fail & 2 != 0 {
            Err(SensorFault::Current)
        } else {
            Ok(self.current_a)
        }
    }
    fn supply_v(&mut self) -> Result<f32, SensorFault> {
        if self.fail & 4 != 0 {
            Err(SensorFault::Supply)
        } else {
            Ok(self.supply_v)
        }
    }
}

fn params() -> DriveParams {
    static P: OnceLock<DriveParams> = OnceLock::new();
    *P.get_or_init(|| {
        let c = SimRigConfig::builtin(RigKind::Leader).expect("committed leader rig");
        c.file.axis_params().expect("one [drive] table")[0]
    })
}

const RX: u16 = 0x600 + NODE as u16;
const TX: u16 = 0x580 + NODE as u16;

/// One fuzz input through the target (panics on a broken invariant).
pub fn run(data: &[u8]) {
    let board = Stub {
        count: 0,
        current_a: 0.0,
        supply_v: 24.0,
        fail: 0,
    };
    let mut fw = DriveFirmware::new(node(), params(), board).expect("drive builds");
    let mut now = Instant::ZERO;
    fw.boot(now);
    while fw.poll_transmit::<CanMsg>().is_some() {}
    let mut b = Bytes::new(data);
    while !b.is_empty() {
        let op = b.u8();
        match op {
            0x00..=0x5F => {
                let d: [u8; 8] = b.array();
                let serves = fw.node().nmt_state().allows_sdo();
                fw.handle_frame(now, &CanMsg::new(RX, &d).expect("8 bytes"));
                let rs: Vec<CanMsg> = std::iter::from_fn(|| fw.poll_transmit::<CanMsg>())
                    .filter(|m| m.id() == TX)
                    .collect();
                let want = usize::from(serves && d[0] >> 5 != 4);
                assert_eq!(rs.len(), want, "request {d:02X?}: {rs:?}");
                if let Some(r) = rs.first() {
                    if let Err(e) = check_sdo_response(&d, r, TX) {
                        panic!("request {d:02X?} response {:02X?}: {e}", r.padded());
                    }
                }
            }
            0x60..=0x7F => {
                // Controlword / targets through the default RPDO ids, or any frame.
                let id = match op & 7 {
                    0 => 0x200,
                    1 => 0x300,
                    2 => 0x400,
                    3 => 0x500,
                    4 => 0x080,
                    5 => 0x000,
                    _ => b.u16() & 0x7FF,
                };
                let id = if id == 0 || id == 0x80 || op & 7 >= 6 {
                    id
                } else {
                    id + u16::from(NODE)
                };
                let n = usize::from(b.u8() % 9);
                let d: [u8; 8] = b.array();
                fw.handle_frame(now, &CanMsg::new(id, &d[..n]).expect("≤ 8"));
            }
            0x80..=0xBF => {
                // Current-loop ticks at 100 µs with the sensors moved.
                let ticks = b.u8() % 64;
                let step = b.u16() as i16;
                for _ in 0..ticks {
                    now += Duration::from_micros(100);
                    fw.board_mut().count = fw.board().count.wrapping_add(step as u32);
                    fw.tick(now);
                    if fw.poll_timeout().is_some_and(|t| t <= now) {
                        fw.handle_timeout(now);
                    }
                    while fw.poll_transmit::<CanMsg>().is_some() {}
                }
            }
            0xC0..=0xDF => {
                let s = b.array::<8>();
                let st = fw.board_mut();
                st.current_a = f32::from_le_bytes([s[0], s[1], s[2], s[3]]);
                st.supply_v = f32::from(u16::from_le_bytes([s[4], s[5]])) / 100.0;
                st.fail = s[6] & 7;
            }
            0xE0..=0xFF => {
                now += Duration::from_micros(u64::from(b.u32() % 3_000_000));
                fw.handle_timeout(now);
            }
        }
        while fw.poll_transmit::<CanMsg>().is_some() {}
        assert!(
            State402::from_statusword(fw.statusword()).is_some(),
            "statusword 0x{:04X}",
            fw.statusword()
        );
        assert_eq!(fw.node().dropped(), (0, 0), "queues dropped with draining");
    }
}
