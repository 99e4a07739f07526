//! SDO expedited transfers: every scalar type both ways, the exact CiA 301 command bytes,
//! and a client timeout that holds while unrelated traffic keeps arriving.

mod support;

use support::*;
use tether_canopen::od::{DataType, Value};
use tether_canopen::sdo::{ObjectAddr, SdoClient, SdoClientEvent, SdoFailure};
use tether_canopen::{AbortCode, CanMsg, Instant};
use tether_hal::time::Duration;

fn read_value(p: &mut Pair, index: u16, sub: u8, ty: DataType) -> Value {
    match p.read(index, sub) {
        SdoClientEvent::ReadDone { addr, data } => {
            assert_eq!(addr, ObjectAddr::new(index, sub));
            data.value(ty).expect("length matches the type")
        }
        other => panic!("read failed: {other:?}"),
    }
}

#[test]
fn upload_every_scalar_type() {
    let mut p = Pair::new();
    let cases = [
        (1, Value::U8(0xA5)),
        (2, Value::U16(0xBEEF)),
        (3, Value::U32(0xDEAD_BEEF)),
        (4, Value::I8(-7)),
        (5, Value::I16(-12_345)),
        (6, Value::I32(-1_234_567)),
        (7, Value::F32(3.25)),
    ];
    for (sub, v) in cases {
        p.od.set(REC, sub, v).unwrap();
        assert_eq!(read_value(&mut p, REC, sub, v.data_type()), v);
    }
}

#[test]
fn upload_wire_format_is_cia_301() {
    let mut p = Pair::new();
    p.od.set(REC, 2, Value::U16(0x1234)).unwrap();
    p.read(REC, 2);
    let req = p.requests();
    let resp = p.responses();
    assert_eq!(req.len(), 1);
    assert_eq!(req[0].id(), 0x605);
    assert_eq!(req[0].data(), &[0x40, 0x00, 0x21, 0x02, 0, 0, 0, 0]);
    assert_eq!(resp[0].id(), 0x585);
    // scs=2, n=2 unused, e=1, s=1 → 0x4B.
    assert_eq!(resp[0].data(), &[0x4B, 0x00, 0x21, 0x02, 0x34, 0x12, 0, 0]);
    // u8 → 0x4F, u32 → 0x43.
    assert_eq!(p.read(0x1001, 0), p.read(0x1001, 0));
    assert_eq!(p.responses().last().unwrap().data()[0], 0x4F);
    p.read(0x1000, 0);
    let last = *p.responses().last().unwrap();
    assert_eq!(
        last.data(),
        &[0x43, 0x00, 0x10, 0x00, 0x92, 0x01, 0x02, 0x00]
    );
}

#[test]
fn download_every_scalar_type_with_exact_command_bytes() {
    let mut p = Pair::new();
    let cases = [
        (1, Value::U8(0x11), 0x2F),
        (2, Value::U16(0x2222), 0x2B),
        (3, Value::U32(0x3333_3333), 0x23),
        (4, Value::I8(-4), 0x2F),
        (5, Value::I16(-5), 0x2B),
        (6, Value::I32(-6), 0x23),
        (7, Value::F32(-0.5), 0x23),
    ];
    for (sub, v, cmd) in cases {
        let size = v.data_type().size().unwrap();
        let bytes = v.to_raw().to_le_bytes();
        let e = p.write(REC, sub, &bytes[..size]);
        assert_eq!(
            e,
            SdoClientEvent::WriteDone {
                addr: ObjectAddr::new(REC, sub)
            }
        );
        assert_eq!(p.od.get(REC, sub), Ok(v));
        let req = *p.requests().last().unwrap();
        assert_eq!(req.data()[0], cmd);
        let resp = *p.responses().last().unwrap();
        assert_eq!(resp.data(), &[0x60, 0x00, 0x21, sub, 0, 0, 0, 0]);
    }
}

#[test]
fn expedited_download_without_size_uses_the_object_size() {
    let mut server = tether_canopen::sdo::SdoServer::new(node(SERVER));
    let mut od = test_od();
    // e = 1, s = 0: "size not indicated"; 4 data bytes of which the u16 takes 2.
    let r = raw_request(
        &mut server,
        &mut od,
        Instant::ZERO,
        [0x22, 0x00, 0x21, 0x02, 0x34, 0x12, 0xFF, 0xFF],
    )
    .unwrap();
    assert_eq!(r.data()[0], 0x60);
    assert_eq!(od.read_u16(REC, 2), Ok(0x1234));
}

#[test]
fn write_then_read_back_through_the_bus() {
    let mut p = Pair::new();
    p.write(0x1017, 0, &250u16.to_le_bytes());
    assert_eq!(
        read_value(&mut p, 0x1017, 0, DataType::Unsigned16),
        Value::U16(250)
    );
}

#[test]
fn client_timeout_holds_under_unrelated_traffic_and_consumes_nothing_else() {
    let mut c = SdoClient::new(node(SERVER));
    c.set_timeout(Duration::from_millis(100));
    let t0 = Instant::from_micros(1_000);
    c.read(t0, ObjectAddr::new(0x1000, 0)).unwrap();
    let req = c.poll_transmit().unwrap();
    assert_eq!(req.id(), 0x605);
    assert_eq!(c.poll_timeout(), Some(t0 + Duration::from_millis(100)));
    // 99 ms of traffic: PDOs, heartbeats, SYNC, EMCY, and another node's SDO response.
    let others = [
        CanMsg::new(0x185, &[1, 2, 3, 4]).unwrap(),
        CanMsg::new(0x705, &[0x05]).unwrap(),
        CanMsg::new(0x080, &[]).unwrap(),
        CanMsg::new(0x085, &[0; 8]).unwrap(),
        CanMsg::new(0x586, &[0x43, 0, 0x10, 0, 1, 2, 3, 4]).unwrap(),
        CanMsg::new(0x605, &[0x40, 0, 0x10, 0, 0, 0, 0, 0]).unwrap(),
    ];
    for k in 0..99u64 {
        let now = t0 + Duration::from_millis(k);
        for m in &others {
            assert!(!c.handle(now, m), "must not consume {m:?}");
        }
        c.handle_timeout(now);
        assert!(c.poll_event().is_none());
        assert_eq!(c.poll_timeout(), Some(t0 + Duration::from_millis(100)));
    }
    c.handle_timeout(t0 + Duration::from_millis(100));
    assert_eq!(
        c.poll_event(),
        Some(SdoClientEvent::Failed {
            addr: ObjectAddr::new(0x1000, 0),
            error: SdoFailure::Timeout
        })
    );
    let abort = c.poll_transmit().unwrap();
    assert_eq!(abort_code(&abort), Some(AbortCode::Timeout as u32));
    assert!(c.is_idle());
    // A late response after the timeout is not ours to take any more.
    let late = CanMsg::new(0x585, &[0x43, 0, 0x10, 0, 1, 2, 3, 4]).unwrap();
    assert!(!c.handle(t0 + Duration::from_millis(101), &late));
    assert!(c.poll_event().is_none());
}

#[test]
fn busy_client_refuses_a_second_transfer() {
    let mut c = SdoClient::new(node(SERVER));
    c.read(Instant::ZERO, ObjectAddr::new(0x1000, 0)).unwrap();
    assert_eq!(
        c.read(Instant::ZERO, ObjectAddr::new(0x1001, 0)),
        Err(tether_canopen::sdo::SdoClientError::Busy)
    );
}

/// Feed `late` (an answer to an earlier transfer) while `c` waits: it is taken and ignored.
fn ignores_late(c: &mut SdoClient, late: &[u8; 8], waiting: &str) {
    assert!(c.handle(Instant::ZERO, &CanMsg::new(0x585, late).unwrap()));
    assert!(c.poll_event().is_none(), "still waiting for {waiting}");
}

/// Answer the pending read of 0x1000 with the device type; the read completes.
fn answer_device_type(c: &mut SdoClient) {
    let right = CanMsg::new(0x585, &[0x43, 0x00, 0x10, 0, 0x92, 1, 2, 0]).unwrap();
    assert!(c.handle(Instant::ZERO, &right));
    assert!(matches!(
        c.poll_event(),
        Some(SdoClientEvent::ReadDone { data, .. }) if data.as_u32() == Some(0x0002_0192)
    ));
}

#[test]
fn stale_response_for_another_object_is_ignored() {
    let mut c = SdoClient::new(node(SERVER));
    c.read(Instant::ZERO, ObjectAddr::new(0x1000, 0)).unwrap();
    ignores_late(&mut c, &[0x4F, 0x01, 0x10, 0, 9, 0, 0, 0], "0x1000");
    answer_device_type(&mut c);
}

#[test]
fn a_late_answer_of_the_other_kind_for_another_object_is_ignored() {
    // A read of 0x1001 timed out; its answer comes while a write of 0x1017 waits, and the
    // answer to a timed-out write of 0x1017 while a read of 0x1000 waits.
    let mut c = SdoClient::new(node(SERVER));
    let heartbeat = ObjectAddr::new(0x1017, 0);
    c.write(Instant::ZERO, heartbeat, &100u16.to_le_bytes())
        .unwrap();
    ignores_late(&mut c, &[0x4F, 0x01, 0x10, 0, 0, 0, 0, 0], "0x1017");
    let right = CanMsg::new(0x585, &[0x60, 0x17, 0x10, 0, 0, 0, 0, 0]).unwrap();
    assert!(c.handle(Instant::ZERO, &right));
    assert!(matches!(
        c.poll_event(),
        Some(SdoClientEvent::WriteDone { addr }) if addr == heartbeat
    ));
    c.read(Instant::ZERO, ObjectAddr::new(0x1000, 0)).unwrap();
    ignores_late(&mut c, &[0x60, 0x17, 0x10, 0, 0, 0, 0, 0], "0x1000");
    answer_device_type(&mut c);
}
