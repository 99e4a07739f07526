//! Test support: a tiny `embedded_can::Frame`, an SDO client/server pair on virtual time
//! (quinn's `Pair::step` style) and a test object dictionary.
#![allow(dead_code)]

pub mod rig;

use std::collections::VecDeque;

use tether_canopen::od::{
    Access, DataType, DefaultValue, ObjectCode, ObjectDesc, ObjectDictionary, Value,
};
use tether_canopen::sdo::{ObjectAddr, SdoClient, SdoClientEvent, SdoServer};
use tether_canopen::{CanMsg, Instant, NodeId};
use tether_hal::can::{Frame, Id, StandardId};
use tether_hal::time::Duration;

/// The smallest frame type: id, data, remote flag.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TestFrame {
    pub id: Id,
    pub data: Vec<u8>,
    pub remote: bool,
}

impl Frame for TestFrame {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        (data.len() <= 8).then(|| TestFrame {
            id: id.into(),
            data: data.to_vec(),
            remote: false,
        })
    }
    fn new_remote(id: impl Into<Id>, dlc: usize) -> Option<Self> {
        (dlc <= 8).then(|| TestFrame {
            id: id.into(),
            data: vec![0; dlc],
            remote: true,
        })
    }
    fn is_extended(&self) -> bool {
        matches!(self.id, Id::Extended(_))
    }
    fn is_remote_frame(&self) -> bool {
        self.remote
    }
    fn id(&self) -> Id {
        self.id
    }
    fn dlc(&self) -> usize {
        self.data.len()
    }
    fn data(&self) -> &[u8] {
        if self.remote {
            &[]
        } else {
            &self.data
        }
    }
}

pub fn frame(id: u16, data: &[u8]) -> TestFrame {
    TestFrame::new(StandardId::new(id).unwrap(), data).unwrap()
}

pub fn node(raw: u8) -> NodeId {
    NodeId::new(raw).unwrap()
}

pub const SERVER: u8 = 5;

pub const STR0: u16 = 0x2000;
pub const STR7: u16 = 0x2001;
pub const STR8: u16 = 0x2002;
pub const STR13: u16 = 0x2003;
pub const DOMAIN: u16 = 0x2010;
pub const BIG: u16 = 0x2011;
pub const REC: u16 = 0x2100;
pub const WO: u16 = 0x2200;
pub const LIMITED: u16 = 0x2201;

const R: &str = "Test record";

pub static TEST_OD: [ObjectDesc; 20] = [
    ObjectDesc::value(
        0x1000,
        "Device type",
        Access::Const,
        Value::U32(0x0002_0192),
    ),
    ObjectDesc::value(0x1001, "Error register", Access::Ro, Value::U8(0)),
    ObjectDesc::var(
        0x1008,
        "Device name",
        DataType::VisibleString,
        Access::Const,
        DefaultValue::Bytes(b"tether drive"),
    ),
    ObjectDesc::value(0x1017, "Producer heartbeat time", Access::Rw, Value::U16(0)),
    ObjectDesc::var(
        STR0,
        "Empty",
        DataType::VisibleString,
        Access::Ro,
        DefaultValue::Bytes(b""),
    ),
    ObjectDesc::var(
        STR7,
        "Seven",
        DataType::VisibleString,
        Access::Ro,
        DefaultValue::Bytes(b"1234567"),
    ),
    ObjectDesc::var(
        STR8,
        "Eight",
        DataType::VisibleString,
        Access::Ro,
        DefaultValue::Bytes(b"12345678"),
    ),
    ObjectDesc::var(
        STR13,
        "Thirteen",
        DataType::VisibleString,
        Access::Ro,
        DefaultValue::Bytes(b"thirteen byte"),
    ),
    ObjectDesc::var(
        DOMAIN,
        "Scratch",
        DataType::Domain,
        Access::Rw,
        DefaultValue::Bytes(b""),
    )
    .with_capacity(64),
    ObjectDesc::var(
        BIG,
        "Bigger than an SDO buffer",
        DataType::Domain,
        Access::Rw,
        DefaultValue::Bytes(b""),
    )
    .with_capacity(100),
    ObjectDesc::highest_sub(REC, ObjectCode::Record, R, 7),
    ObjectDesc::member(
        REC,
        1,
        ObjectCode::Record,
        R,
        "u8",
        Access::Rw,
        Value::U8(0),
    ),
    ObjectDesc::member(
        REC,
        2,
        ObjectCode::Record,
        R,
        "u16",
        Access::Rw,
        Value::U16(0),
    ),
    ObjectDesc::member(
        REC,
        3,
        ObjectCode::Record,
        R,
        "u32",
        Access::Rw,
        Value::U32(0),
    ),
    ObjectDesc::member(
        REC,
        4,
        ObjectCode::Record,
        R,
        "i8",
        Access::Rw,
        Value::I8(0),
    ),
    ObjectDesc::member(
        REC,
        5,
        ObjectCode::Record,
        R,
        "i16",
        Access::Rw,
        Value::I16(0),
    ),
    ObjectDesc::member(
        REC,
        6,
        ObjectCode::Record,
        R,
        "i32",
        Access::Rw,
        Value::I32(0),
    ),
    ObjectDesc::member(
        REC,
        7,
        ObjectCode::Record,
        R,
        "f32",
        Access::Rw,
        Value::F32(0.0),
    ),
    ObjectDesc::value(WO, "Write only", Access::Wo, Value::U16(0)),
    ObjectDesc::value(LIMITED, "Limited", Access::Rw, Value::I16(0))
        .limits(Value::I16(-100), Value::I16(100)),
];

pub type TestOd = ObjectDictionary<20, 256>;

pub fn test_od() -> TestOd {
    ObjectDictionary::new(&TEST_OD, node(SERVER)).unwrap()
}

/// Where a frame in flight goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum To {
    Server,
    Client,
}

/// An SDO client and server on one virtual bus with a fixed latency. Every frame is
/// converted to [`TestFrame`] and back, as a transport would.
pub struct Pair {
    pub time: Instant,
    pub latency: Duration,
    pub client: SdoClient,
    pub server: SdoServer,
    pub od: TestOd,
    pub in_flight: VecDeque<(Instant, To, TestFrame)>,
    /// Every frame delivered, in order, for assertions.
    pub log: Vec<(To, CanMsg)>,
    /// Drop every frame to the server whose index (counting from 0) is in this set.
    pub drop_to_server: Vec<usize>,
    sent_to_server: usize,
}

impl Pair {
    pub fn new() -> Self {
        Pair {
            time: Instant::ZERO,
            latency: Duration::from_micros(200),
            client: SdoClient::new(node(SERVER)),
            server: SdoServer::new(node(SERVER)),
            od: test_od(),
            in_flight: VecDeque::new(),
            log: Vec::new(),
            drop_to_server: Vec::new(),
            sent_to_server: 0,
        }
    }

    fn flush(&mut self) {
        while let Some(m) = self.client.poll_transmit() {
            let i = self.sent_to_server;
            self.sent_to_server += 1;
            if !self.drop_to_server.contains(&i) {
                self.in_flight.push_back((
                    self.time + self.latency,
                    To::Server,
                    m.to_frame().unwrap(),
                ));
            }
        }
        while let Some(m) = self.server.poll_transmit() {
            self.in_flight
                .push_back((self.time + self.latency, To::Client, m.to_frame().unwrap()));
        }
    }

    /// Deliver what is due, else jump to the next delivery or deadline. False when idle.
    pub fn step(&mut self) -> bool {
        self.flush();
        if let Some(&(at, _, _)) = self.in_flight.front() {
            let deadline = [self.client.poll_timeout(), self.server.poll_timeout()]
                .into_iter()
                .flatten()
                .min();
            if deadline.is_none_or(|d| at <= d) {
                let (at, to, f) = self.in_flight.pop_front().unwrap();
                self.time = self.time.max(at);
                let m = CanMsg::from_frame(&f).unwrap();
                self.log.push((to, m));
                match to {
                    To::Server => {
                        assert!(self.server.handle(self.time, &m, &mut self.od));
                    }
                    To::Client => {
                        self.client.handle(self.time, &m);
                    }
                }
                return true;
            }
        }
        let next = [self.client.poll_timeout(), self.server.poll_timeout()]
            .into_iter()
            .flatten()
            .min();
        match next {
            Some(t) => {
                self.time = self.time.max(t);
                self.client.handle_timeout(self.time);
                self.server.handle_timeout(self.time);
                true
            }
            None => false,
        }
    }

    /// Step until the client reports an outcome (panics after many steps).
    pub fn run(&mut self) -> SdoClientEvent {
        for _ in 0..10_000 {
            if let Some(e) = self.client.poll_event() {
                // Let the last frames land so the server is idle too.
                while self.step() {}
                return e;
            }
            if !self.step() {
                if let Some(e) = self.client.poll_event() {
                    return e;
                }
                panic!("pair went idle without an outcome");
            }
        }
        panic!("no outcome after 10000 steps");
    }

    pub fn read(&mut self, index: u16, sub: u8) -> SdoClientEvent {
        self.client
            .read(self.time, ObjectAddr::new(index, sub))
            .unwrap();
        self.run()
    }

    pub fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> SdoClientEvent {
        self.client
            .write(self.time, ObjectAddr::new(index, sub), data)
            .unwrap();
        self.run()
    }

    /// Frames that went to the server (requests) since the log started.
    pub fn requests(&self) -> Vec<CanMsg> {
        self.log
            .iter()
            .filter(|(to, _)| *to == To::Server)
            .map(|(_, m)| *m)
            .collect()
    }

    /// Frames that went to the client (responses).
    pub fn responses(&self) -> Vec<CanMsg> {
        self.log
            .iter()
            .filter(|(to, _)| *to == To::Client)
            .map(|(_, m)| *m)
            .collect()
    }
}

/// Send a raw 8-byte request straight to a server, return its single response.
pub fn raw_request(
    server: &mut SdoServer,
    od: &mut TestOd,
    now: Instant,
    data: [u8; 8],
) -> Option<CanMsg> {
    let m = CanMsg::new(0x600 + SERVER as u16, &data).unwrap();
    assert!(server.handle(now, &m, od));
    let r = server.poll_transmit();
    assert!(server.poll_transmit().is_none(), "one response per request");
    r
}

/// The abort code in an abort response.
pub fn abort_code(m: &CanMsg) -> Option<u32> {
    let d = m.data();
    (d.len() == 8 && d[0] == 0x80).then(|| u32::from_le_bytes([d[4], d[5], d[6], d[7]]))
}
