//! SDO segmented transfers of 0, 7, 8, 13 bytes and more, both directions, with toggle
//! alternation checked on the wire.

mod support;

use support::*;
use tether_canopen::sdo::{ObjectAddr, SdoClientError, SdoClientEvent, SDO_BUFFER_LEN};
use tether_canopen::CanMsg;

fn toggles(frames: &[CanMsg]) -> Vec<bool> {
    frames.iter().map(|m| m.data()[0] & 0x10 != 0).collect()
}

#[test]
fn upload_strings_of_0_7_8_13_bytes() {
    for (index, expect) in [
        (STR0, &b""[..]),
        (STR7, &b"1234567"[..]),
        (STR8, &b"12345678"[..]),
        (STR13, &b"thirteen byte"[..]),
    ] {
        let mut p = Pair::new();
        let e = p.read(index, 0);
        let SdoClientEvent::ReadDone { data, .. } = e else {
            panic!("{e:?}")
        };
        assert_eq!(data.as_slice(), expect);
        let resp = p.responses();
        // Initiate response: segmented, size indicated (0x41), size LE.
        assert_eq!(resp[0].data()[0], 0x41);
        assert_eq!(resp[0].data()[4..], (expect.len() as u32).to_le_bytes());
        let segments = &resp[1..];
        assert_eq!(segments.len(), expect.len().div_ceil(7).max(1));
        // Toggle alternates 0,1,0,… in requests and responses alike.
        let want: Vec<bool> = (0..segments.len()).map(|i| i % 2 == 1).collect();
        assert_eq!(toggles(segments), want);
        assert_eq!(toggles(&p.requests()[1..]), want);
        // Only the last segment has c = 1, and its n counts the unused bytes.
        let last = segments.last().unwrap().data()[0];
        assert_eq!(last & 1, 1);
        let used = expect.len() - 7 * (segments.len() - 1);
        assert_eq!(usize::from((last >> 1) & 7), 7 - used);
        for s in &segments[..segments.len() - 1] {
            assert_eq!(s.data()[0] & 1, 0);
        }
    }
}

#[test]
fn download_domains_of_several_lengths_and_read_back() {
    for len in [0usize, 5, 7, 8, 13, 14, 15, 63, 64] {
        let mut p = Pair::new();
        let data: Vec<u8> = (0..len as u8).map(|b| b.wrapping_mul(37) ^ 0x5A).collect();
        let e = p.write(DOMAIN, 0, &data);
        assert_eq!(
            e,
            SdoClientEvent::WriteDone {
                addr: ObjectAddr::new(DOMAIN, 0)
            },
            "len {len}"
        );
        assert_eq!(p.od.bytes(DOMAIN, 0).unwrap(), &data[..], "len {len}");
        let req = p.requests();
        assert_eq!(req[0].data()[0], 0x21, "segmented, size indicated");
        assert_eq!(req[0].data()[4..], (len as u32).to_le_bytes());
        let segs = &req[1..];
        assert_eq!(segs.len(), len.div_ceil(7).max(1), "len {len}");
        let want: Vec<bool> = (0..segs.len()).map(|i| i % 2 == 1).collect();
        assert_eq!(toggles(segs), want);
        // Server confirms each segment echoing its toggle: 0x20 / 0x30.
        for (r, t) in p.responses()[1..].iter().zip(&want) {
            assert_eq!(r.data()[0], if *t { 0x30 } else { 0x20 });
        }
        match p.read(DOMAIN, 0) {
            SdoClientEvent::ReadDone { data: back, .. } => assert_eq!(back.as_slice(), &data[..]),
            other => panic!("{other:?}"),
        }
    }
}

#[test]
fn four_byte_write_to_a_domain_goes_expedited() {
    let mut p = Pair::new();
    p.write(DOMAIN, 0, b"abcd");
    assert_eq!(p.requests()[0].data()[0], 0x23);
    assert_eq!(p.od.bytes(DOMAIN, 0).unwrap(), b"abcd");
}

#[test]
fn writes_beyond_the_buffer_are_refused_locally() {
    let mut p = Pair::new();
    let big = [0u8; SDO_BUFFER_LEN + 1];
    assert_eq!(
        p.client.write(p.time, ObjectAddr::new(BIG, 0), &big),
        Err(SdoClientError::TooLong(SDO_BUFFER_LEN + 1))
    );
}

#[test]
fn transfers_follow_each_other_on_one_client() {
    let mut p = Pair::new();
    for round in 0..3u8 {
        let data = [round; 20];
        assert!(matches!(
            p.write(DOMAIN, 0, &data),
            SdoClientEvent::WriteDone { .. }
        ));
        assert!(matches!(p.read(STR13, 0), SdoClientEvent::ReadDone { .. }));
        assert!(!p.server.is_busy());
    }
}
