//! The master against real slave nodes on one virtual bus (every frame is delivered to
//! every other participant, in order), lock-step on virtual time.

mod support;

use support::rig::{drive_od, Node, POS, SW, VEL};
use support::TestFrame;
use tether_canopen::cob::PdoNum;
use tether_canopen::emcy::EmcyCode;
use tether_canopen::heartbeat::HeartbeatEvent;
use tether_canopen::master::{Master, MasterEvent, WritePlan};
use tether_canopen::nmt::{NmtCommand, NmtState, Target};
use tether_canopen::od::ObjectDictionary;
use tether_canopen::pdo::{Direction, MapEntry};
use tether_canopen::sdo::{ObjectAddr, SdoClientEvent, SdoFailure};
use tether_canopen::slave::SlaveNode;
use tether_canopen::{AbortCode, CanMsg, Instant, NodeId};
use tether_hal::time::Duration;

fn id(raw: u8) -> NodeId {
    NodeId::new(raw).unwrap()
}

struct Bus {
    time: Instant,
    master: Master<4>,
    slaves: Vec<Node>,
    /// Slaves cut off the bus (they neither send nor receive).
    unplugged: Vec<usize>,
    events: Vec<(Instant, MasterEvent)>,
    wire: Vec<(Instant, CanMsg)>,
}

impl Bus {
    fn new(nodes: &[u8]) -> Self {
        let mut master = Master::new();
        let slaves = nodes
            .iter()
            .map(|&n| {
                master
                    .add_node(id(n), Some(Duration::from_millis(250)))
                    .unwrap();
                SlaveNode::new(ObjectDictionary::new(drive_od().descriptors(), id(n)).unwrap())
            })
            .collect();
        Bus {
            time: Instant::ZERO,
            master,
            slaves,
            unplugged: Vec::new(),
            events: Vec::new(),
            wire: Vec::new(),
        }
    }

    /// Deliver every queued frame to everybody else until the bus is quiet.
    fn settle(&mut self) {
        loop {
            let mut frames: Vec<(Option<usize>, CanMsg)> = Vec::new();
            while let Some(f) = self.master.poll_transmit::<TestFrame>() {
                frames.push((None, CanMsg::from_frame(&f).unwrap()));
            }
            for (k, s) in self.slaves.iter_mut().enumerate() {
                while let Some(m) = s.poll_transmit_msg() {
                    if !self.unplugged.contains(&k) {
                        frames.push((Some(k), m));
                    }
                }
                while s.poll_event().is_some() {}
            }
            while let Some(e) = self.master.poll_event() {
                self.events.push((self.time, e));
            }
            if frames.is_empty() {
                break;
            }
            for (from, m) in frames {
                self.wire.push((self.time, m));
                if from.is_some() {
                    self.master.handle_msg(self.time, &m);
                }
                for (k, s) in self.slaves.iter_mut().enumerate() {
                    if Some(k) != from && !self.unplugged.contains(&k) {
                        s.handle_frame(self.time, &m.to_frame::<TestFrame>().unwrap());
                    }
                }
            }
        }
    }

    fn advance_to(&mut self, t: Instant) {
        self.settle();
        loop {
            let next = self
                .slaves
                .iter()
                .filter_map(|s| s.poll_timeout())
                .chain(self.master.poll_timeout())
                .min();
            match next {
                Some(d) if d <= t => {
                    self.time = self.time.max(d);
                    self.master.handle_timeout(self.time);
                    for s in &mut self.slaves {
                        s.handle_timeout(self.time);
                    }
                    self.settle();
                }
                _ => break,
            }
        }
        self.time = t;
    }

    fn advance(&mut self, d: Duration) {
        let t = self.time + d;
        self.advance_to(t);
    }

    fn boot_all(&mut self) {
        for s in &mut self.slaves {
            s.boot(self.time);
        }
        self.settle();
    }

    /// Wait for the SDO or plan outcome of `node`.
    fn wait_sdo(&mut self, node: NodeId) -> MasterEvent {
        for _ in 0..1000 {
            self.settle();
            let hit = self.events.iter().position(|(_, e)| {
                matches!(e, MasterEvent::Sdo { node: n, .. } | MasterEvent::PlanDone { node: n } | MasterEvent::PlanFailed { node: n, .. } if *n == node)
            });
            if let Some(i) = hit {
                return self.events.remove(i).1;
            }
            self.advance(Duration::from_millis(1));
        }
        panic!("no SDO outcome for node {node}");
    }

    fn frames(&self, cob: u16) -> usize {
        self.events
            .iter()
            .filter(|(_, e)| matches!(e, MasterEvent::Frame(m) if m.id() == cob))
            .count()
    }
}

#[test]
fn boot_configure_map_and_run_cyclic_pdos() {
    let mut bus = Bus::new(&[1, 2]);
    bus.boot_all();
    assert_eq!(
        bus.wire
            .iter()
            .filter(|(_, m)| m.id() & 0x780 == 0x700)
            .count(),
        2
    );
    // Heartbeats at 100 ms through SDO.
    for n in [1, 2] {
        bus.master
            .sdo_write(
                bus.time,
                id(n),
                ObjectAddr::new(0x1017, 0),
                &100u16.to_le_bytes(),
            )
            .unwrap();
        assert!(matches!(
            bus.wait_sdo(id(n)),
            MasterEvent::Sdo {
                event: SdoClientEvent::WriteDone { .. },
                ..
            }
        ));
    }
    bus.advance(Duration::from_millis(150));
    assert_eq!(bus.master.node_state(id(1)), Some(NmtState::PreOperational));
    assert_eq!(bus.master.node_state(id(2)), Some(NmtState::PreOperational));

    // A mapping that is too long fails at the count write, with the CiA abort.
    let mut too_long = WritePlan::new();
    let e3 = [SW, POS, VEL].map(MapEntry::from_raw);
    too_long
        .map_pdo(Direction::Tx, PdoNum::P1, 0x181, 1, &e3, true)
        .unwrap();
    bus.master.run_plan(bus.time, id(1), too_long).unwrap();
    match bus.wait_sdo(id(1)) {
        MasterEvent::PlanFailed { addr, error, .. } => {
            assert_eq!(addr, ObjectAddr::new(0x1A00, 0));
            assert_eq!(
                error,
                SdoFailure::ServerAbort(AbortCode::MappingTooLong as u32)
            );
        }
        e => panic!("{e:?}"),
    }
    // The valid one: statusword + velocity.
    let mut plan = WritePlan::new();
    let e2 = [SW, VEL].map(MapEntry::from_raw);
    plan.map_pdo(Direction::Tx, PdoNum::P1, 0x181, 1, &e2, true)
        .unwrap();
    bus.master.run_plan(bus.time, id(1), plan).unwrap();
    assert_eq!(bus.wait_sdo(id(1)), MasterEvent::PlanDone { node: id(1) });
    let cfg = bus.slaves[0].pdo_config(Direction::Tx, PdoNum::P1).unwrap();
    assert_eq!(cfg.mapped(), &e2);

    // Operational, SYNC every 1 ms for 10 ms: one TPDO1 per node per SYNC.
    bus.master.nmt(NmtCommand::Start, Target::All);
    bus.settle();
    bus.slaves[0].od_mut().write_i32(0x606C, 0, 321).unwrap();
    bus.events.clear();
    bus.master
        .start_sync(
            bus.time + Duration::from_millis(1),
            Duration::from_millis(1),
            0,
        )
        .unwrap();
    bus.advance(Duration::from_micros(10_500));
    assert_eq!(bus.frames(0x181), 10);
    assert_eq!(bus.frames(0x182), 10);
    let f = bus
        .events
        .iter()
        .find_map(|(_, e)| match e {
            MasterEvent::Frame(m) if m.id() == 0x181 => Some(*m),
            _ => None,
        })
        .unwrap();
    assert_eq!(f.data()[2..6], 321i32.to_le_bytes());

    // RPDO from the master lands at the next SYNC.
    let mut d = [0u8; 6];
    d[..2].copy_from_slice(&0x0Fu16.to_le_bytes());
    d[2..].copy_from_slice(&9999i32.to_le_bytes());
    bus.master.send(CanMsg::new(0x202, &d).unwrap());
    bus.settle();
    assert_eq!(bus.slaves[1].od().read_i32(0x607A, 0), Ok(0));
    bus.advance(Duration::from_millis(1));
    assert_eq!(bus.slaves[1].od().read_i32(0x607A, 0), Ok(9999));
}

#[test]
fn sdo_timeout_holds_while_pdo_traffic_flows_and_no_pdo_is_swallowed() {
    let mut bus = Bus::new(&[1, 2]);
    bus.boot_all();
    bus.master.nmt(NmtCommand::Start, Target::All);
    bus.master.set_sdo_timeout(Duration::from_millis(20));
    bus.master
        .start_sync(Instant::from_micros(1000), Duration::from_millis(1), 0)
        .unwrap();
    bus.settle();
    bus.unplugged.push(1); // node 2 disappears
    let t0 = bus.time;
    bus.master
        .sdo_read(t0, id(2), ObjectAddr::new(0x1000, 0))
        .unwrap();
    let e = bus.wait_sdo(id(2));
    assert_eq!(
        e,
        MasterEvent::Sdo {
            node: id(2),
            event: SdoClientEvent::Failed {
                addr: ObjectAddr::new(0x1000, 0),
                error: SdoFailure::Timeout
            }
        }
    );
    let failed_at = bus.time;
    assert!(
        failed_at >= t0 + Duration::from_millis(20) && failed_at < t0 + Duration::from_millis(21)
    );
    // Node 1 kept sending a TPDO on each of the ~20 SYNCs, all delivered as frames.
    let syncs = bus.wire.iter().filter(|(_, m)| m.id() == 0x080).count();
    assert!(syncs >= 19, "{syncs}");
    assert_eq!(bus.frames(0x181), syncs);
    // The other node still answers at once.
    bus.master
        .sdo_read(bus.time, id(1), ObjectAddr::new(0x1000, 0))
        .unwrap();
    match bus.wait_sdo(id(1)) {
        MasterEvent::Sdo {
            event: SdoClientEvent::ReadDone { data, .. },
            ..
        } => {
            assert_eq!(data.as_u32(), Some(0x0002_0192))
        }
        e => panic!("{e:?}"),
    }
}

#[test]
fn heartbeat_loss_and_emcy_reach_the_master() {
    let mut bus = Bus::new(&[1, 2]);
    bus.boot_all();
    for n in [1, 2] {
        bus.master
            .sdo_write(
                bus.time,
                id(n),
                ObjectAddr::new(0x1017, 0),
                &100u16.to_le_bytes(),
            )
            .unwrap();
        bus.wait_sdo(id(n));
    }
    bus.advance(Duration::from_millis(300));
    bus.events.clear();
    bus.unplugged.push(0);
    let cut = bus.time;
    bus.advance(Duration::from_millis(400));
    let lost: Vec<_> = bus
        .events
        .iter()
        .filter_map(|(t, e)| match e {
            MasterEvent::Heartbeat(HeartbeatEvent::HeartbeatLost { node }) => Some((*t, *node)),
            _ => None,
        })
        .collect();
    assert_eq!(lost.len(), 1);
    assert_eq!(lost[0].1, id(1));
    assert!(lost[0].0 > cut && lost[0].0 <= cut + Duration::from_millis(250));
    assert_eq!(bus.master.node_state(id(2)), Some(NmtState::PreOperational));

    bus.slaves[1].signal_error(bus.time, EmcyCode::FollowingError, [1, 2, 3, 4, 5]);
    bus.settle();
    let emcy = bus.events.iter().find_map(|(_, e)| match e {
        MasterEvent::Emcy { node, msg } => Some((*node, *msg)),
        _ => None,
    });
    let (node, msg) = emcy.expect("EMCY delivered");
    assert_eq!(node, id(2));
    assert_eq!(msg.known_code(), Some(EmcyCode::FollowingError));
    assert_eq!(msg.manufacturer, [1, 2, 3, 4, 5]);
}

#[test]
fn master_refuses_unknown_and_busy_nodes() {
    let mut m: Master<2> = Master::new();
    m.add_node(id(1), None).unwrap();
    m.add_node(id(2), None).unwrap();
    assert!(m.add_node(id(3), None).is_err());
    let a = ObjectAddr::new(0x1000, 0);
    assert!(m.sdo_read(Instant::ZERO, id(3), a).is_err());
    m.sdo_read(Instant::ZERO, id(1), a).unwrap();
    assert_eq!(
        m.sdo_read(Instant::ZERO, id(1), a),
        Err(tether_canopen::master::MasterError::Busy(id(1)))
    );
    let mut plan = WritePlan::new();
    plan.u8(0x2000, 0, 1).unwrap();
    assert!(m.run_plan(Instant::ZERO, id(1), plan).is_err());
    m.run_plan(Instant::ZERO, id(2), plan).unwrap();
    assert_eq!(m.poll_transmit_msg().map(|f| f.id()), Some(0x601));
    assert_eq!(m.poll_transmit_msg().map(|f| f.id()), Some(0x602));
}
