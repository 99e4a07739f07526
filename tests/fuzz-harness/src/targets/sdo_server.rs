//! The SDO server of a slave node over the drive firmware's object dictionary, fed
//! arbitrary request sequences mixed with NMT commands, time and other frames.
//!
//! Invariants: every request the node may serve gets exactly one response (client aborts
//! none), of the request's kind or an abort with a CiA 301 code; a model of the transfer
//! state predicts which abort a segment gets (no transfer: InvalidCommand, wrong toggle:
//! ToggleNotAlternated); uploads return the dictionary's bytes and completed downloads
//! read back as written; a stalled transfer is aborted with Timeout, once.

use crate::{abort_code, check_sdo_response, drive_node, expedited_upload_data, Bytes, NODE};
use tether_canopen::nmt::NmtState;
use tether_canopen::sdo::ObjectAddr;
use tether_canopen::slave::Event;
use tether_canopen::{AbortCode, CanMsg, Instant};
use tether_hal::time::Duration;

const RX: u16 = 0x600 + NODE as u16;
const TX: u16 = 0x580 + NODE as u16;

#[derive(Debug)]
enum Shadow {
    Idle,
    Download {
        addr: ObjectAddr,
        buf: Vec<u8>,
        toggle: bool,
    },
    Upload {
        addr: ObjectAddr,
        data: Vec<u8>,
        pos: usize,
        toggle: bool,
    },
}

struct Run {
    node: tether_canopen::slave::SlaveNode<{ tether_firmware_sim::drive::objects::ENTRIES }, 0>,
    now: Instant,
    shadow: Shadow,
}

impl Run {
    /// Drain frames; return those on the server's response COB-ID.
    fn responses(&mut self) -> Vec<CanMsg> {
        std::iter::from_fn(|| self.node.poll_transmit_msg())
            .filter(|m| m.id() == TX)
            .collect()
    }

    fn events(&mut self) {
        while let Some(e) = self.node.poll_event() {
            match e {
                Event::ResetNode | Event::ResetCommunication => self.shadow = Shadow::Idle,
                Event::NmtStateChanged {
                    to: NmtState::Stopped,
                    ..
                } => self.shadow = Shadow::Idle,
                _ => {}
            }
        }
    }

    fn read_back(&self, addr: ObjectAddr) -> Option<Vec<u8>> {
        let mut out = [0u8; 64];
        let n = self
            .node
            .od()
            .sdo_read(addr.index, addr.sub, &mut out)
            .ok()?;
        Some(out[..n].to_vec())
    }

    fn request(&mut self, msg: CanMsg) {
        let serves = self.node.nmt_state().allows_sdo();
        let d = msg.padded();
        let ccs = d[0] >> 5;
        self.node.handle_msg(self.now, &msg);
        let rs = self.responses();
        self.events();
        if !serves {
            assert!(
                rs.is_empty(),
                "answered {d:02X?} outside Pre-op/Operational"
            );
            return;
        }
        if ccs == 4 {
            assert!(rs.is_empty(), "client abort answered: {rs:?}");
            self.shadow = Shadow::Idle;
            return;
        }
        assert_eq!(
            rs.len(),
            1,
            "request {d:02X?} got {} responses: {rs:?}",
            rs.len()
        );
        let r = rs[0];
        if let Err(e) = check_sdo_response(&d, &r, TX) {
            panic!("request {d:02X?} response {:02X?}: {e}", r.padded());
        }
        let p = r.padded();
        let toggle = d[0] & 0x10 != 0;
        let shadow = std::mem::replace(&mut self.shadow, Shadow::Idle);
        if p[0] >> 5 == 4 {
            let code = abort_code(&p).unwrap_or(AbortCode::General);
            // Segment requests: the model knows which abort they deserve.
            match (ccs, &shadow) {
                (0, Shadow::Download { toggle: t, .. }) | (3, Shadow::Upload { toggle: t, .. })
                    if *t != toggle =>
                {
                    assert_eq!(code, AbortCode::ToggleNotAlternated, "{d:02X?}")
                }
                (0, Shadow::Download { .. }) | (3, Shadow::Upload { .. }) => {}
                (0 | 3, _) => assert_eq!(code, AbortCode::InvalidCommand, "{d:02X?} {shadow:?}"),
                _ => {}
            }
            return;
        }
        let addr = ObjectAddr::new(u16::from_le_bytes([d[1], d[2]]), d[3]);
        match ccs {
            1 if d[0] & 0x02 != 0 => {
                let got = self.read_back(addr);
                if let Some(got) = got {
                    let n = if d[0] & 0x01 != 0 {
                        4 - usize::from((d[0] >> 2) & 3)
                    } else {
                        got.len().min(4)
                    };
                    assert_eq!(
                        got,
                        d[4..4 + n].to_vec(),
                        "expedited write to {addr} reads back"
                    );
                }
            }
            1 => {
                self.shadow = Shadow::Download {
                    addr,
                    buf: Vec::new(),
                    toggle: false,
                }
            }
            0 => {
                let Shadow::Download {
                    addr,
                    mut buf,
                    toggle: t,
                } = shadow
                else {
                    panic!("download segment {d:02X?} accepted with no download open ({shadow:?})");
                };
                assert_eq!(t, toggle, "segment with the wrong toggle accepted");
                let count = 7 - usize::from((d[0] >> 1) & 7);
                buf.extend_from_slice(&d[1..1 + count]);
                if d[0] & 0x01 != 0 {
                    if let Some(got) = self.read_back(addr) {
                        assert_eq!(got, buf, "segmented write to {addr} reads back");
                    }
                } else {
                    self.shadow = Shadow::Download {
                        addr,
                        buf,
                        toggle: !t,
                    };
                }
            }
            2 => {
                let want = self
                    .read_back(addr)
                    .expect("an upload that succeeded can be read");
                if p[0] & 0x02 != 0 {
                    assert_eq!(expedited_upload_data(&p), &want[..], "upload of {addr}");
                } else {
                    let size = u32::from_le_bytes([p[4], p[5], p[6], p[7]]) as usize;
                    assert_eq!(size, want.len(), "announced size of {addr}");
                    self.shadow = Shadow::Upload {
                        addr,
                        data: want,
                        pos: 0,
                        toggle: false,
                    };
                }
            }
            3 => {
                let Shadow::Upload {
                    addr,
                    data,
                    pos,
                    toggle: t,
                } = shadow
                else {
                    panic!("upload segment {d:02X?} answered with no upload open ({shadow:?})");
                };
                assert_eq!(t, toggle, "upload segment with the wrong toggle answered");
                let n = 7 - usize::from((p[0] >> 1) & 7);
                let end = pos + n;
                assert!(end <= data.len(), "segment runs past the object");
                assert_eq!(&p[1..1 + n], &data[pos..end], "segment bytes of {addr}");
                let last = p[0] & 0x01 != 0;
                assert_eq!(last, end == data.len(), "last flag at {end}/{}", data.len());
                if !last {
                    self.shadow = Shadow::Upload {
                        addr,
                        data,
                        pos: end,
                        toggle: !t,
                    };
                }
            }
            _ => {}
        }
    }

    fn wait(&mut self, us: u32) {
        self.now += Duration::from_micros(u64::from(us));
        self.node.handle_timeout(self.now);
        let rs = self.responses();
        self.events();
        assert!(rs.len() <= 1, "one timeout, {} aborts", rs.len());
        if let Some(r) = rs.first() {
            let p = r.padded();
            assert_eq!(p[0], 0x80, "timeout sends an abort");
            assert_eq!(abort_code(&p), Ok(AbortCode::Timeout));
            assert!(
                !matches!(self.shadow, Shadow::Idle),
                "timeout abort with no transfer open"
            );
            self.shadow = Shadow::Idle;
        }
    }
}

/// One fuzz input through the target (panics on a broken invariant).
pub fn run(data: &[u8]) {
    let mut run = Run {
        node: drive_node(),
        now: Instant::ZERO,
        shadow: Shadow::Idle,
    };
    let mut b = Bytes::new(data);
    while !b.is_empty() {
        let op = b.u8();
        match op {
            0x00..=0xBF => {
                let d: [u8; 8] = b.array();
                run.request(CanMsg::new(RX, &d).expect("8 bytes"));
            }
            0xC0..=0xCF => {
                let d: [u8; 8] = b.array();
                let n = usize::from(op & 0x07);
                run.request(CanMsg::new(RX, &d[..n]).expect("≤ 8 bytes"));
            }
            0xD0..=0xDF => {
                let d: [u8; 2] = b.array();
                run.node
                    .handle_msg(run.now, &CanMsg::new(0, &d).expect("2 bytes"));
                let _ = run.responses();
                run.events();
            }
            0xE0..=0xEF => {
                let us = b.u32() % 2_000_000;
                run.wait(us);
            }
            0xF0..=0xFF => {
                let id = b.u16() & 0x7FF;
                let n = usize::from(b.u8() & 0x0F).min(8);
                let d: [u8; 8] = b.array();
                let m = CanMsg::new(id, &d[..n]).expect("≤ 8 bytes");
                if id == RX {
                    run.request(m);
                } else {
                    // Any other frame may move NMT or PDOs but must not answer for the server.
                    let before = run.node.nmt_state();
                    run.node.handle_msg(run.now, &m);
                    let rs = run.responses();
                    run.events();
                    let _ = before;
                    assert!(rs.is_empty(), "frame {m:?} drew SDO responses {rs:?}");
                }
            }
        }
    }
}
