//! The master's SDO clients and write plans fed arbitrary response frames, timeouts, and
//! now and then the real answers of a slave over the drive's dictionary.
//!
//! Invariants: every frame the master sends for SDO is an 8-byte request on 0x600 + node
//! (aborts with CiA 301 codes); each started transfer or plan ends in exactly one event,
//! and at the latest one timeout after the last request; after it the node takes a new
//! transfer; reads deliver at most the SDO buffer, and a read answered only by the real
//! server delivers the dictionary's bytes; frames the master does not own come back.

use crate::{drive_node, Bytes, NODE};
use tether_canopen::master::{Master, MasterError, MasterEvent, WritePlan};
use tether_canopen::sdo::{ObjectAddr, SdoClientEvent, SdoFailure, SDO_BUFFER_LEN};
use tether_canopen::{AbortCode, CanMsg, Instant, NodeId};
use tether_hal::time::Duration;

const TIMEOUT: Duration = Duration::from_millis(100);

#[derive(Debug)]
enum Open {
    None,
    Read { addr: ObjectAddr, pure: bool },
    Write,
    Plan,
}

struct Run {
    master: Master<4>,
    server: tether_canopen::slave::SlaveNode<{ tether_firmware_sim::drive::objects::ENTRIES }, 0>,
    now: Instant,
    open: Open,
    /// Frames sent to node 3's server, not yet delivered.
    to_server: Vec<CanMsg>,
    /// Frames (and EMCYs) the master handed back so far.
    handed_back: usize,
}

impl Run {
    fn node() -> NodeId {
        NodeId::new(NODE).expect("node")
    }

    fn collect(&mut self) {
        while let Some(m) = self.master.poll_transmit_msg() {
            let d = m.padded();
            if m.id() == 0x600 + u16::from(NODE) || m.id() == 0x605 {
                assert_eq!(m.len(), 8, "SDO request {m:?}");
                let ccs = d[0] >> 5;
                assert!(ccs <= 4, "client sent ccs {ccs}: {m:?}");
                if ccs == 4 {
                    let raw = u32::from_le_bytes([d[4], d[5], d[6], d[7]]);
                    assert!(AbortCode::try_from(raw).is_ok(), "client abort 0x{raw:08X}");
                }
                if m.id() == 0x603 {
                    self.to_server.push(m);
                }
            } else {
                panic!("master sent {m:?} unasked");
            }
        }
        while let Some(e) = self.master.poll_event() {
            match e {
                MasterEvent::Frame(_) | MasterEvent::Emcy { .. } => self.handed_back += 1,
                MasterEvent::Sdo { node, event } => {
                    assert_eq!(node, Self::node());
                    let open = std::mem::replace(&mut self.open, Open::None);
                    match (&open, event) {
                        (Open::Read { addr, pure }, SdoClientEvent::ReadDone { addr: a, data }) => {
                            assert_eq!(*addr, a);
                            assert!(data.as_slice().len() <= SDO_BUFFER_LEN);
                            if *pure {
                                let mut want = [0u8; 64];
                                let n = self.server.od().sdo_read(a.index, a.sub, &mut want);
                                assert_eq!(Ok(data.as_slice()), n.map(|n| &want[..n]), "{a}");
                            }
                        }
                        (Open::Write, SdoClientEvent::WriteDone { .. }) => {}
                        (Open::Read { .. } | Open::Write, SdoClientEvent::Failed { error, .. }) => {
                            if let SdoFailure::ServerAbort(_) | SdoFailure::Timeout = error {
                            } else if let SdoFailure::Protocol(c) = error {
                                assert!(AbortCode::ALL.contains(&c));
                            }
                        }
                        (o, e) => panic!("event {e:?} for open transfer {o:?}"),
                    }
                }
                MasterEvent::PlanDone { .. } | MasterEvent::PlanFailed { .. } => {
                    let open = std::mem::replace(&mut self.open, Open::None);
                    assert!(matches!(open, Open::Plan), "plan event with {open:?} open");
                }
                MasterEvent::Heartbeat(e) => panic!("heartbeat event {e:?} with none watched"),
            }
        }
    }

    fn started(&mut self, r: Result<(), MasterError>, open: Open) {
        match r {
            Ok(()) => {
                self.to_server.clear(); // requests of earlier transfers are lost
                assert!(
                    matches!(self.open, Open::None),
                    "started over {:?}",
                    self.open
                );
                self.open = open;
            }
            Err(MasterError::Busy(_)) => {
                assert!(!matches!(self.open, Open::None), "busy when idle")
            }
            Err(MasterError::Sdo(_)) => {}
            Err(e) => panic!("{e:?}"),
        }
        self.collect();
    }

    fn feed(&mut self, m: CanMsg) {
        use tether_canopen::cob::{classify, Function};
        let mine = m.id() == 0x580 + u16::from(NODE);
        if let (true, Open::Read { pure, .. }) = (mine, &mut self.open) {
            *pure = false;
        }
        let waiting = !matches!(self.open, Open::None);
        let before = self.handed_back;
        self.master.handle_msg(self.now, &m);
        self.collect();
        let back = self.handed_back - before;
        // Node 3's client claims its server's responses while a transfer is open (node 5
        // never has one); heartbeats go to the (empty) consumer; the rest comes back.
        let want = match classify(m.id()) {
            Function::Heartbeat(_) => 0,
            _ if mine && waiting => 0,
            _ => 1,
        };
        assert_eq!(back, want, "{m:?} handed back {back} times");
    }

    fn serve(&mut self) {
        for _ in 0..32 {
            let reqs = std::mem::take(&mut self.to_server);
            if reqs.is_empty() {
                return;
            }
            for r in reqs {
                self.server.handle_msg(self.now, &r);
            }
            let answers: Vec<CanMsg> =
                std::iter::from_fn(|| self.server.poll_transmit_msg()).collect();
            while self.server.poll_event().is_some() {}
            for a in answers {
                self.master.handle_msg(self.now, &a);
                self.collect();
            }
        }
    }

    fn wait(&mut self, d: Duration) {
        self.now += d;
        self.master.handle_timeout(self.now);
        self.collect();
    }
}

/// One fuzz input through the target (panics on a broken invariant).
pub fn run(data: &[u8]) {
    let mut master = Master::new();
    master.add_node(Run::node(), None).expect("slot");
    master
        .add_node(NodeId::new(5).expect("5"), None)
        .expect("slot");
    master.set_sdo_timeout(TIMEOUT);
    let mut run = Run {
        master,
        server: drive_node(),
        now: Instant::ZERO,
        open: Open::None,
        to_server: Vec::new(),
        handed_back: 0,
    };
    let mut b = Bytes::new(data);
    while !b.is_empty() {
        let op = b.u8();
        match op {
            0x00..=0x3F => {
                let addr = ObjectAddr::new(b.u16(), b.u8());
                let r = run.master.sdo_read(run.now, Run::node(), addr);
                run.started(r, Open::Read { addr, pure: true });
            }
            0x40..=0x5F => {
                let addr = ObjectAddr::new(b.u16(), b.u8());
                let n = usize::from(b.u8() % 72);
                let bytes = b.take(n).to_vec();
                let r = run.master.sdo_write(run.now, Run::node(), addr, &bytes);
                if bytes.len() > SDO_BUFFER_LEN {
                    assert!(r.is_err(), "{} bytes accepted", bytes.len());
                }
                run.started(r, Open::Write);
            }
            0x60..=0x6F => {
                let mut plan = WritePlan::new();
                for _ in 0..(b.u8() % 30) {
                    let addr = ObjectAddr::new(b.u16(), b.u8());
                    let len = b.u8();
                    let v = b.u32();
                    let _ = plan.push(addr, v, len);
                }
                let r = run.master.run_plan(run.now, Run::node(), plan);
                run.started(r, Open::Plan);
            }
            0x70..=0xAF => {
                let n = usize::from(b.u8() % 9);
                let d: [u8; 8] = b.array();
                run.feed(CanMsg::new(0x580 + u16::from(NODE), &d[..n]).expect("≤ 8"));
            }
            0xB0..=0xBF => {
                let id = b.u16() & 0x7FF;
                let n = usize::from(b.u8() % 9);
                let d: [u8; 8] = b.array();
                run.feed(CanMsg::new(id, &d[..n]).expect("≤ 8"));
            }
            0xC0..=0xDF => run.serve(),
            0xE0..=0xFF => run.wait(Duration::from_millis(u64::from(b.u8()))),
        }
    }
    // Whatever was open (a plan too: its first timeout fails it) ends within one timeout.
    run.wait(TIMEOUT);
    assert!(
        matches!(run.open, Open::None),
        "{:?} still open after a timeout",
        run.open
    );
}
