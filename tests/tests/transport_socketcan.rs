//! The SocketCAN transport on vcan0/vcan1: frames both ways, classic and FD, kernel
//! filters, kernel timestamps, interface isolation, own echo, error frames, statistics.
//!
//! Needs vcan: run through `tests/vcan/run.sh` (which sets TETHER_VCAN=1). Without it each
//! test prints `SKIPPED (no vcan; …)` and returns. The missing-interface test runs anywhere.
//! Tests share vcan0, so they take one lock and run one at a time even when the harness
//! runs them in parallel.

use std::time::{Duration, SystemTime};

use tether_drivers::socketcan::id::FdFlags;
use tether_drivers::socketcan::{
    CanErrorFrame, CanFdFrame, CanFdSocket, CanFrame, EmbeddedFrame, Id, Socket, StandardId,
};
use tether_drivers::{
    BusError, CanAnyFrame, CanBus, Clock, IdFilter, MonotonicClock, Received, SocketCanBus,
    SocketCanConfig,
};
use tether_tests::require_vcan;

/// vcan0 is one shared medium: one test at a time.
static VCAN: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// Longest wait for a frame that must come.
const WAIT: Duration = Duration::from_secs(2);
/// How long to wait before concluding a frame will not come.
const QUIET: Duration = Duration::from_millis(100);

fn sid(raw: u16) -> StandardId {
    StandardId::new(raw).unwrap()
}

fn classic(id: u16, data: &[u8]) -> CanAnyFrame {
    CanFrame::new(sid(id), data).unwrap().into()
}

fn raw_id(f: &CanAnyFrame) -> u16 {
    match f.id() {
        Id::Standard(s) => s.as_raw(),
        Id::Extended(_) => panic!("extended id"),
    }
}

async fn recv(bus: &SocketCanBus) -> Received {
    match tokio::time::timeout(WAIT, bus.recv()).await {
        Ok(r) => r.unwrap_or_else(|e| panic!("{}: {e}", bus.name())),
        Err(_) => panic!("{}: no frame within {WAIT:?}", bus.name()),
    }
}

async fn assert_quiet(bus: &SocketCanBus) {
    if let Ok(r) = tokio::time::timeout(QUIET, bus.recv()).await {
        panic!("{}: unexpected {r:?}", bus.name());
    }
}

fn open(interface: &str) -> SocketCanBus {
    SocketCanBus::open(interface).unwrap_or_else(|e| panic!("{e}"))
}

#[tokio::test]
async fn a_missing_interface_is_an_error_naming_it_and_the_fix() {
    let e = SocketCanBus::open("nosuch0").unwrap_err();
    assert!(matches!(e, BusError::NoSuchInterface { .. }), "{e}");
    let m = e.to_string();
    assert!(m.contains("`nosuch0`"), "{m}");
    assert!(
        m.contains("sudo ip link add dev nosuch0 type vcan && sudo ip link set up nosuch0"),
        "{m}"
    );
    assert!(m.contains("tests/vcan/run.sh"), "{m}");
}

#[tokio::test]
async fn classic_frames_go_both_ways_and_do_not_echo() {
    require_vcan!("classic_frames_go_both_ways_and_do_not_echo");
    let _vcan = VCAN.lock().await;
    let a = open("vcan0");
    let b = open("vcan0");
    let sync = classic(0x080, &[]);
    let pdo = classic(0x181, &[1, 2, 3, 4, 5, 6, 7, 8]);
    a.send(&sync).await.unwrap();
    assert_eq!(recv(&b).await.frame, sync);
    b.send(&pdo).await.unwrap();
    assert_eq!(recv(&a).await.frame, pdo);
    assert_quiet(&a).await; // its own SYNC did not come back
    assert_quiet(&b).await;
    // Worst-case bits, as on the in-process bus.
    let (sa, sb) = (a.stats(), b.stats());
    assert_eq!((sa.tx_bits.nominal, sa.rx_bits.nominal), (55, 135));
    assert_eq!((sb.tx_bits.nominal, sb.rx_bits.nominal), (135, 55));
    assert_eq!(sa.tx_frames + sa.rx_frames, 2);
}

#[tokio::test]
async fn fd_frames_go_both_ways() {
    require_vcan!("fd_frames_go_both_ways");
    let _vcan = VCAN.lock().await;
    let a = open("vcan0");
    let b = open("vcan0");
    assert!(a.supports_fd(), "run.sh brings vcan0 up with mtu 72");
    let payload: Vec<u8> = (0..64).collect();
    let fd: CanAnyFrame = CanFdFrame::with_flags(sid(0x281), &payload, FdFlags::BRS)
        .unwrap()
        .into();
    a.send(&fd).await.unwrap();
    let got = recv(&b).await.frame;
    assert!(matches!(got, CanAnyFrame::Fd(_)), "{got:?}");
    assert_eq!(got.data(), &payload[..]);
    // Classic and FD frames share one socket.
    let short = classic(0x381, &[9]);
    b.send(&short).await.unwrap();
    assert_eq!(recv(&a).await.frame, short);
    b.send(&fd).await.unwrap();
    assert_eq!(recv(&a).await.frame.data(), &payload[..]);
    assert!(b.stats().tx_bits.data > 0, "FD data phase counted");
}

#[tokio::test]
async fn kernel_filters_pass_only_matching_ids() {
    require_vcan!("kernel_filters_pass_only_matching_ids");
    let _vcan = VCAN.lock().await;
    let tx = open("vcan0");
    let config = SocketCanConfig {
        filters: vec![
            IdFilter::standard(0x180, 0x780),
            IdFilter::exact(Id::Standard(sid(0x080))),
        ],
        ..SocketCanConfig::default()
    };
    let rx = SocketCanBus::open_with("vcan0", config).unwrap();
    for id in [0x201, 0x181, 0x080, 0x701, 0x1FF, 0x200] {
        tx.send(&classic(id, &[])).await.unwrap();
    }
    // An extended id with the same low bits must not pass a standard filter.
    let ext: CanAnyFrame = CanFrame::new(
        tether_drivers::socketcan::ExtendedId::new(0x181).unwrap(),
        &[],
    )
    .unwrap()
    .into();
    tx.send(&ext).await.unwrap();
    let mut ids = Vec::new();
    for _ in 0..3 {
        ids.push(raw_id(&recv(&rx).await.frame));
    }
    assert_eq!(ids, [0x181, 0x080, 0x1FF]);
    assert_quiet(&rx).await;
}

#[tokio::test]
async fn receive_timestamps_are_present_monotonic_and_on_our_clock() {
    require_vcan!("receive_timestamps_are_present_monotonic_and_on_our_clock");
    let _vcan = VCAN.lock().await;
    let tx = open("vcan0");
    let rx = open("vcan0");
    let wall_before = SystemTime::now();
    let clock_before = MonotonicClock.now();
    for n in 0..50u8 {
        tx.send(&classic(0x181, &[n])).await.unwrap();
        if n % 10 == 0 {
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    }
    let mut got = Vec::new();
    for _ in 0..50 {
        got.push(recv(&rx).await);
    }
    let clock_after = MonotonicClock.now();
    let wall_after = SystemTime::now();
    for (n, r) in got.iter().enumerate() {
        assert_eq!(r.frame.data(), [n as u8], "in order");
        let k = r.kernel_time.expect("SO_TIMESTAMPNS timestamp present");
        assert!(
            k >= wall_before && k <= wall_after,
            "kernel time {k:?} in the window"
        );
        assert!(r.timestamp >= clock_before && r.timestamp <= clock_after);
    }
    for w in got.windows(2) {
        assert!(
            w[0].kernel_time <= w[1].kernel_time,
            "kernel times monotonic"
        );
        assert!(w[0].timestamp <= w[1].timestamp, "mapped times monotonic");
        assert_eq!(w[0].seq + 1, w[1].seq);
    }
    // The sleeps show up in the timestamps: they are receive times, not all "now".
    let spread = got[49].timestamp - got[0].timestamp;
    assert!(spread >= Duration::from_millis(8), "{spread:?}");
}

#[tokio::test]
async fn vcan0_and_vcan1_are_separate_buses() {
    require_vcan!("vcan0_and_vcan1_are_separate_buses");
    let _vcan = VCAN.lock().await;
    let (a0, b0) = (open("vcan0"), open("vcan0"));
    let (a1, b1) = (open("vcan1"), open("vcan1"));
    a0.send(&classic(0x100, &[0])).await.unwrap();
    a1.send(&classic(0x101, &[1])).await.unwrap();
    assert_eq!(raw_id(&recv(&b0).await.frame), 0x100);
    assert_eq!(raw_id(&recv(&b1).await.frame), 0x101);
    assert_quiet(&b0).await;
    assert_quiet(&b1).await;
    assert_eq!(b1.name(), "vcan1");
}

#[tokio::test]
async fn own_echo_can_be_enabled() {
    require_vcan!("own_echo_can_be_enabled");
    let _vcan = VCAN.lock().await;
    let config = SocketCanConfig {
        recv_own_msgs: true,
        ..SocketCanConfig::default()
    };
    let loud = SocketCanBus::open_with("vcan0", config).unwrap();
    let f = classic(0x700 + 5, &[0x05]);
    loud.send(&f).await.unwrap();
    assert_eq!(recv(&loud).await.frame, f);
}

#[tokio::test]
async fn the_non_waiting_face_works_on_a_socket() {
    require_vcan!("the_non_waiting_face_works_on_a_socket");
    let _vcan = VCAN.lock().await;
    let a = open("vcan0");
    let b = open("vcan0");
    assert!(b.try_recv().unwrap().is_none());
    a.try_send(&classic(0x080, &[])).unwrap();
    // vcan delivers synchronously in the sender's syscall, but allow for a slow VM.
    let deadline = std::time::Instant::now() + WAIT;
    let got = loop {
        if let Some(r) = b.try_recv().unwrap() {
            break r;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "no frame via try_recv"
        );
        tokio::time::sleep(Duration::from_millis(1)).await;
    };
    assert_eq!(raw_id(&got.frame), 0x080);
    assert!(
        got.kernel_time.is_some(),
        "try_recv keeps the kernel timestamp"
    );
}

#[tokio::test]
async fn error_frames_arrive_as_typed_transient_errors() {
    require_vcan!("error_frames_arrive_as_typed_transient_errors");
    let _vcan = VCAN.lock().await;
    let rx = open("vcan0");
    // Our transport refuses to send error frames; a raw socket plays the controller.
    let bus_off = CanErrorFrame::new_error(0x040, &[0; 8]).unwrap();
    let e = rx.send(&CanAnyFrame::Error(bus_off)).await.unwrap_err();
    assert!(matches!(e, BusError::ErrorFrameNotSendable { .. }), "{e}");
    let raw = CanFdSocket::open("vcan0").unwrap();
    raw.write_frame(&CanAnyFrame::Error(bus_off)).unwrap();
    let r = tokio::time::timeout(WAIT, rx.recv())
        .await
        .expect("error frame within WAIT");
    match r {
        Err(e @ BusError::ErrorFrame { .. }) => {
            assert!(e.is_transient());
            let BusError::ErrorFrame { error, .. } = &e else {
                unreachable!()
            };
            assert!(error.is_bus_off(), "{error}");
        }
        other => panic!("expected an error frame, got {other:?}"),
    }
    assert_eq!(rx.stats().error_frames, 1);
    // The bus is still usable.
    raw.write_frame(&classic(0x080, &[])).unwrap();
    assert_eq!(raw_id(&recv(&rx).await.frame), 0x080);
}
