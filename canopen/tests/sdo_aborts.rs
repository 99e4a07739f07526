//! Every abort an SDO server or client produces, with its CiA 301 code, and a property
//! test: any 8-byte request gets exactly one well-formed response or abort.

mod support;

use proptest::prelude::*;
use support::*;
use tether_canopen::od::{ObjectDesc, Value, WriteValue};
use tether_canopen::sdo::{ObjectAddr, SdoClient, SdoClientEvent, SdoFailure, SdoServer};
use tether_canopen::{AbortCode, CanMsg, Instant};
use tether_hal::time::Duration;

fn expect_abort(p: &mut Pair, e: SdoClientEvent, code: AbortCode) {
    match e {
        SdoClientEvent::Failed {
            error: SdoFailure::ServerAbort(raw),
            ..
        } => assert_eq!(AbortCode::try_from(raw), Ok(code)),
        other => panic!("expected abort {code}, got {other:?}"),
    }
    let last = *p.responses().last().unwrap();
    assert_eq!(abort_code(&last), Some(code as u32));
    assert!(!p.server.is_busy());
}

fn t() -> Instant {
    Instant::from_micros(10)
}

#[test]
fn object_and_sub_index_errors() {
    let mut p = Pair::new();
    let e = p.read(0x3000, 0);
    expect_abort(&mut p, e, AbortCode::NoSuchObject);
    let e = p.write(0x3000, 0, &[1]);
    expect_abort(&mut p, e, AbortCode::NoSuchObject);
    let e = p.read(REC, 8);
    expect_abort(&mut p, e, AbortCode::NoSuchSubIndex);
    let e = p.write(REC, 9, &[0; 10]); // segmented initiate checks too
    expect_abort(&mut p, e, AbortCode::NoSuchSubIndex);
    // The abort frame names the object it is about.
    let last = *p.responses().last().unwrap();
    assert_eq!(&last.data()[1..4], &[0x00, 0x21, 9]);
}

#[test]
fn access_errors() {
    let mut p = Pair::new();
    let e = p.write(0x1000, 0, &[0; 4]);
    expect_abort(&mut p, e, AbortCode::ReadOnly);
    let e = p.write(0x1001, 0, &[0]);
    expect_abort(&mut p, e, AbortCode::ReadOnly);
    let e = p.write(STR7, 0, b"abcdefgh");
    expect_abort(&mut p, e, AbortCode::ReadOnly);
    let e = p.read(WO, 0);
    expect_abort(&mut p, e, AbortCode::WriteOnly);
}

#[test]
fn length_errors() {
    let mut p = Pair::new();
    let e = p.write(REC, 1, &[1, 2]); // u8 given 2 bytes
    expect_abort(&mut p, e, AbortCode::LengthTooHigh);
    let e = p.write(REC, 3, &[1, 2, 3]); // u32 given 3 bytes
    expect_abort(&mut p, e, AbortCode::LengthTooLow);
    let e = p.write(REC, 3, &[0; 5]); // segmented initiate, size 5 for a u32
    expect_abort(&mut p, e, AbortCode::LengthTooHigh);
    let e = p.write(DOMAIN, 0, &[0; 64]); // fits: capacity 64
    assert!(matches!(e, SdoClientEvent::WriteDone { .. }));

    // Indicated size 5, segments carrying 6 bytes: 0x06070010.
    let mut s = SdoServer::new(node(SERVER));
    let mut od = test_od();
    let r = raw_request(&mut s, &mut od, t(), [0x21, 0x10, 0x20, 0, 5, 0, 0, 0]).unwrap();
    assert_eq!(r.data()[0], 0x60);
    // Last segment with n = 1: 6 bytes.
    let r = raw_request(&mut s, &mut od, t(), [0x03, 1, 2, 3, 4, 5, 6, 0]).unwrap();
    assert_eq!(abort_code(&r), Some(AbortCode::LengthMismatch as u32));
    // Too few: indicated 9, last segment after 7.
    raw_request(&mut s, &mut od, t(), [0x21, 0x10, 0x20, 0, 9, 0, 0, 0]).unwrap();
    raw_request(&mut s, &mut od, t(), [0x00, 1, 2, 3, 4, 5, 6, 7]).unwrap();
    let r = raw_request(&mut s, &mut od, t(), [0x1F, 0, 0, 0, 0, 0, 0, 0]).unwrap();
    assert_eq!(abort_code(&r), Some(AbortCode::LengthMismatch as u32));
    assert_eq!(od.bytes(DOMAIN, 0).unwrap(), b"", "nothing stored");
}

#[test]
fn out_of_memory_for_objects_beyond_the_sdo_buffer() {
    let mut s = SdoServer::new(node(SERVER));
    let mut od = test_od();
    // BIG has capacity 100 but a transfer holds 64.
    let r = raw_request(&mut s, &mut od, t(), [0x21, 0x11, 0x20, 0, 80, 0, 0, 0]).unwrap();
    assert_eq!(abort_code(&r), Some(AbortCode::OutOfMemory as u32));
    od.set_bytes(BIG, 0, &[7; 90]).unwrap();
    let r = raw_request(&mut s, &mut od, t(), [0x40, 0x11, 0x20, 0, 0, 0, 0, 0]).unwrap();
    assert_eq!(abort_code(&r), Some(AbortCode::OutOfMemory as u32));
}

#[test]
fn value_range_errors() {
    let mut p = Pair::new();
    let e = p.write(LIMITED, 0, &101i16.to_le_bytes());
    expect_abort(&mut p, e, AbortCode::ValueTooHigh);
    let e = p.write(LIMITED, 0, &(-101i16).to_le_bytes());
    expect_abort(&mut p, e, AbortCode::ValueTooLow);
    assert!(matches!(
        p.write(LIMITED, 0, &100i16.to_le_bytes()),
        SdoClientEvent::WriteDone { .. }
    ));

    fn no_dead(_: &TestOd, d: &ObjectDesc, v: WriteValue<'_>) -> Result<(), AbortCode> {
        match (d.index, v) {
            (WO, WriteValue::Scalar(Value::U16(0xDEAD))) => Err(AbortCode::InvalidValue),
            _ => Ok(()),
        }
    }
    p.od.set_validator(Some(no_dead));
    let e = p.write(WO, 0, &0xDEADu16.to_le_bytes());
    expect_abort(&mut p, e, AbortCode::InvalidValue);
    assert!(matches!(
        p.write(WO, 0, &1u16.to_le_bytes()),
        SdoClientEvent::WriteDone { .. }
    ));
}

#[test]
fn unknown_and_block_command_specifiers() {
    let mut s = SdoServer::new(node(SERVER));
    let mut od = test_od();
    for cmd in [0xA0u8, 0xC0, 0xE0, 0xE5] {
        let r = raw_request(&mut s, &mut od, t(), [cmd, 0x00, 0x10, 0, 0, 0, 0, 0]).unwrap();
        assert_eq!(
            abort_code(&r),
            Some(AbortCode::InvalidCommand as u32),
            "cmd {cmd:#x}"
        );
    }
    // Segments without an open transfer.
    for cmd in [0x00u8, 0x60, 0x70] {
        let r = raw_request(&mut s, &mut od, t(), [cmd, 0, 0, 0, 0, 0, 0, 0]).unwrap();
        assert_eq!(
            abort_code(&r),
            Some(AbortCode::InvalidCommand as u32),
            "cmd {cmd:#x}"
        );
    }
    // A download segment inside an upload.
    raw_request(&mut s, &mut od, t(), [0x40, 0x03, 0x20, 0, 0, 0, 0, 0]).unwrap();
    let r = raw_request(&mut s, &mut od, t(), [0x00, 0, 0, 0, 0, 0, 0, 0]).unwrap();
    assert_eq!(abort_code(&r), Some(AbortCode::InvalidCommand as u32));
    assert_eq!(
        &r.data()[1..4],
        &[0x03, 0x20, 0],
        "abort names the open transfer"
    );
    assert!(!s.is_busy());
}

#[test]
fn toggle_errors_on_both_sides() {
    // Server: second download segment repeats toggle 0.
    let mut s = SdoServer::new(node(SERVER));
    let mut od = test_od();
    raw_request(&mut s, &mut od, t(), [0x21, 0x10, 0x20, 0, 14, 0, 0, 0]).unwrap();
    let r = raw_request(&mut s, &mut od, t(), [0x00, 1, 2, 3, 4, 5, 6, 7]).unwrap();
    assert_eq!(r.data()[0], 0x20);
    let r = raw_request(&mut s, &mut od, t(), [0x01, 1, 2, 3, 4, 5, 6, 7]).unwrap();
    assert_eq!(abort_code(&r), Some(AbortCode::ToggleNotAlternated as u32));
    // Server: first upload segment request with toggle 1.
    raw_request(&mut s, &mut od, t(), [0x40, 0x03, 0x20, 0, 0, 0, 0, 0]).unwrap();
    let r = raw_request(&mut s, &mut od, t(), [0x70, 0, 0, 0, 0, 0, 0, 0]).unwrap();
    assert_eq!(abort_code(&r), Some(AbortCode::ToggleNotAlternated as u32));

    // Client: the server answers the first upload segment with toggle 1.
    let mut c = SdoClient::new(node(SERVER));
    c.read(t(), ObjectAddr::new(STR13, 0)).unwrap();
    c.poll_transmit().unwrap();
    c.handle(
        t(),
        &CanMsg::new(0x585, &[0x41, 0x03, 0x20, 0, 13, 0, 0, 0]).unwrap(),
    );
    assert_eq!(c.poll_transmit().unwrap().data()[0], 0x60);
    c.handle(
        t(),
        &CanMsg::new(0x585, &[0x10, 1, 2, 3, 4, 5, 6, 7]).unwrap(),
    );
    assert_eq!(
        c.poll_event(),
        Some(SdoClientEvent::Failed {
            addr: ObjectAddr::new(STR13, 0),
            error: SdoFailure::Protocol(AbortCode::ToggleNotAlternated)
        })
    );
    assert_eq!(
        abort_code(&c.poll_transmit().unwrap()),
        Some(AbortCode::ToggleNotAlternated as u32)
    );
}

#[test]
fn server_times_out_a_stalled_segmented_transfer() {
    let mut s = SdoServer::new(node(SERVER));
    s.set_timeout(Duration::from_millis(50));
    let mut od = test_od();
    raw_request(&mut s, &mut od, t(), [0x21, 0x10, 0x20, 0, 14, 0, 0, 0]).unwrap();
    assert_eq!(s.poll_timeout(), Some(t() + Duration::from_millis(50)));
    s.handle_timeout(t() + Duration::from_millis(49));
    assert!(s.poll_transmit().is_none());
    s.handle_timeout(t() + Duration::from_millis(50));
    let r = s.poll_transmit().unwrap();
    assert_eq!(abort_code(&r), Some(AbortCode::Timeout as u32));
    assert_eq!(&r.data()[1..4], &[0x10, 0x20, 0]);
    assert!(!s.is_busy());
    assert_eq!(s.poll_timeout(), None);
}

#[test]
fn client_timeout_through_a_lossy_pair() {
    let mut p = Pair::new();
    p.client.set_timeout(Duration::from_millis(20));
    p.drop_to_server = vec![1]; // lose the first upload-segment request
    let e = p.read(STR13, 0);
    assert_eq!(
        e,
        SdoClientEvent::Failed {
            addr: ObjectAddr::new(STR13, 0),
            error: SdoFailure::Timeout
        }
    );
    // The client's abort reached the server, which is idle again.
    assert!(!p.server.is_busy());
    assert!(matches!(p.read(STR7, 0), SdoClientEvent::ReadDone { .. }));
}

#[test]
fn client_abort_request_gets_no_answer_and_closes_the_transfer() {
    let mut s = SdoServer::new(node(SERVER));
    let mut od = test_od();
    raw_request(&mut s, &mut od, t(), [0x40, 0x03, 0x20, 0, 0, 0, 0, 0]).unwrap();
    assert!(s.is_busy());
    let r = raw_request(&mut s, &mut od, t(), [0x80, 0x03, 0x20, 0, 0, 0, 4, 5]);
    assert!(r.is_none());
    assert!(!s.is_busy());
}

#[test]
fn client_rejects_an_unexpected_response_type() {
    let mut c = SdoClient::new(node(SERVER));
    c.write(t(), ObjectAddr::new(REC, 1), &[1]).unwrap();
    c.poll_transmit();
    // An upload response to a download request.
    assert!(c.handle(
        t(),
        &CanMsg::new(0x585, &[0x4F, 0x00, 0x21, 1, 0, 0, 0, 0]).unwrap()
    ));
    assert!(matches!(
        c.poll_event(),
        Some(SdoClientEvent::Failed {
            error: SdoFailure::Protocol(AbortCode::InvalidCommand),
            ..
        })
    ));
    assert_eq!(
        abort_code(&c.poll_transmit().unwrap()),
        Some(AbortCode::InvalidCommand as u32)
    );
}

#[test]
fn every_abort_code_value_is_cia_301() {
    let expect: [(AbortCode, u32); 15] = [
        (AbortCode::ToggleNotAlternated, 0x0503_0000),
        (AbortCode::Timeout, 0x0504_0000),
        (AbortCode::InvalidCommand, 0x0504_0001),
        (AbortCode::OutOfMemory, 0x0504_0005),
        (AbortCode::WriteOnly, 0x0601_0001),
        (AbortCode::ReadOnly, 0x0601_0002),
        (AbortCode::NoSuchObject, 0x0602_0000),
        (AbortCode::NotMappable, 0x0604_0041),
        (AbortCode::MappingTooLong, 0x0604_0042),
        (AbortCode::LengthMismatch, 0x0607_0010),
        (AbortCode::LengthTooHigh, 0x0607_0012),
        (AbortCode::LengthTooLow, 0x0607_0013),
        (AbortCode::NoSuchSubIndex, 0x0609_0011),
        (AbortCode::InvalidValue, 0x0609_0030),
        (AbortCode::DeviceState, 0x0800_0022),
    ];
    for (c, v) in expect {
        assert_eq!(c as u32, v, "{c:?}");
    }
    assert_eq!(AbortCode::ValueTooHigh as u32, 0x0609_0031);
    assert_eq!(AbortCode::ValueTooLow as u32, 0x0609_0032);
}

/// A response is well formed if it is an abort with a CiA 301 code, or its server command
/// specifier answers the request's client command specifier.
fn well_formed(req: &[u8; 8], resp: &CanMsg) -> bool {
    let d = resp.data();
    if resp.id() != 0x585 || d.len() != 8 {
        return false;
    }
    if d[0] == 0x80 {
        let code = u32::from_le_bytes([d[4], d[5], d[6], d[7]]);
        return AbortCode::try_from(code).is_ok();
    }
    match req[0] >> 5 {
        1 => d[0] == 0x60 && d[1..4] == req[1..4],
        0 => d[0] & 0xEF == 0x20,
        2 => d[0] & 0xE0 == 0x40 && d[1..4] == req[1..4] && (d[0] & 0x01 == 1),
        3 => d[0] & 0xE0 == 0x00,
        _ => false,
    }
}

fn any_request() -> impl Strategy<Value = [u8; 8]> {
    // Bias the multiplexer towards objects that exist so that success paths are covered.
    let index = prop_oneof![
        Just(0x1000u16),
        Just(0x1017),
        Just(STR13),
        Just(DOMAIN),
        Just(REC),
        Just(WO),
        Just(LIMITED),
        any::<u16>()
    ];
    (any::<u8>(), index, 0u8..10, any::<[u8; 4]>()).prop_map(|(c, i, s, d)| {
        let i = i.to_le_bytes();
        [c, i[0], i[1], s, d[0], d[1], d[2], d[3]]
    })
}

proptest! {
    #[test]
    fn any_request_gets_one_valid_answer_and_never_panics(
        reqs in proptest::collection::vec(any_request(), 1..40)
    ) {
        let mut s = SdoServer::new(node(SERVER));
        let mut od = test_od();
        for (k, req) in reqs.iter().enumerate() {
            let now = Instant::from_micros(k as u64 * 100);
            let m = CanMsg::new(0x605, req).unwrap();
            prop_assert!(s.handle(now, &m, &mut od));
            let resp = s.poll_transmit();
            prop_assert!(s.poll_transmit().is_none());
            if req[0] >> 5 == 4 {
                prop_assert!(resp.is_none(), "client aborts are not answered");
            } else {
                let resp = resp.expect("every other request is answered");
                prop_assert!(well_formed(req, &resp), "{req:02X?} -> {resp:?}");
            }
            s.handle_timeout(now);
            while s.poll_transmit().is_some() {}
        }
    }

    #[test]
    fn short_frames_are_answered_too(len in 0usize..8, req in any_request()) {
        let mut s = SdoServer::new(node(SERVER));
        let mut od = test_od();
        let m = CanMsg::new(0x605, &req[..len]).unwrap();
        s.handle(Instant::ZERO, &m, &mut od);
        let mut padded = [0u8; 8];
        padded[..len].copy_from_slice(&req[..len]);
        match s.poll_transmit() {
            Some(resp) => prop_assert!(well_formed(&padded, &resp)),
            None => prop_assert_eq!(padded[0] >> 5, 4),
        }
    }
}
