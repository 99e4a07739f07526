//! The UDP multicast transport (python-can's `udp_multicast` wire format) between sockets of
//! this process: frames both ways (classic, extended, remote, FD), own echo, isolation of
//! groups and ports, malformed datagrams, error frames, receive-queue overflows, FD on a
//! classic bus, the typed error for a missing route, a named interface, IPv6.
//!
//! Every test runs in a network namespace of its own, never on the machine's interfaces:
//! the test binary re-runs itself, that one test only, under `unshare --net` after bringing
//! up loopback with multicast on and a route for 224.0.0.0/4. Without root (or `unshare`)
//! each test prints `SKIPPED (…)` and returns. The python-can side of the same transport is
//! `tests/python/test_udp_multicast.py`.

use std::net::{IpAddr, SocketAddr, UdpSocket};
use std::process::Command;
use std::time::Duration;

use tether_drivers::socketcan::id::FdFlags;
use tether_drivers::socketcan::{
    CanDataFrame, CanFdFrame, CanRemoteFrame, EmbeddedFrame, ExtendedId, StandardId,
};
use tether_drivers::udp_multicast::{encode_datagram, DEFAULT_GROUP_V6, DEFAULT_PORT};
use tether_drivers::{
    BusError, CanAnyFrame, CanBus, Received, UdpMulticastBus, UdpMulticastConfig,
};

/// Loopback up, multicast on it, IPv4 multicast routed over it.
const MULTICAST_LO: &str =
    "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo";
/// Loopback does not carry IPv6 multicast: a veth pair, both ends in the namespace.
const WITH_IPV6: &str = "echo 0 > /proc/sys/net/ipv6/conf/default/accept_dad && \
    ip link add mc0 type veth peer name mc1 && ip link set mc0 up && ip link set mc1 up && \
    for i in $(seq 100); do ip -6 route show table local | grep -q 'ff00::/8 dev mc0' && break; sleep 0.05; done";
/// Which test this process runs inside its namespace.
const ENV: &str = "TETHER_IN_NETNS";

const WAIT: Duration = Duration::from_secs(2);
const QUIET: Duration = Duration::from_millis(150);

fn skip(test: &str, why: &str) {
    use std::io::Write;
    let line = format!("SKIPPED ({why}): {test}\n");
    let _ = std::io::stderr().lock().write_all(line.as_bytes());
}

fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("Uid:"))
                .map(|l| l.split_whitespace().nth(1) == Some("0"))
        })
        .unwrap_or(false)
}

/// True in the namespace (run the test's body); false in the outer process, which has run
/// this test in a fresh namespace set up by `setup` and asserted that it passed (or
/// skipped it, saying why).
fn in_netns(test: &str, setup: &str) -> bool {
    if std::env::var(ENV).as_deref() == Ok(test) {
        return true;
    }
    if !is_root() {
        skip(
            test,
            "needs root to make a network namespace (unshare --net)",
        );
        return false;
    }
    let exe = std::env::current_exe().unwrap();
    let out = Command::new("unshare")
        .args(["--net", "--", "sh", "-c"])
        .arg(format!(
            "{setup} && exec \"$0\" --exact {test} --nocapture --test-threads=1"
        ))
        .arg(&exe)
        .env(ENV, test)
        .output();
    let out = match out {
        Ok(o) => o,
        Err(e) => {
            skip(test, &format!("cannot run unshare: {e}"));
            return false;
        }
    };
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.status.success() && text.contains("1 passed"),
        "{test} in its namespace: {}\n{text}",
        out.status
    );
    false
}

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
}

fn group(port: u16) -> SocketAddr {
    SocketAddr::new("239.74.163.2".parse().unwrap(), port)
}

fn open(c: UdpMulticastConfig) -> UdpMulticastBus {
    UdpMulticastBus::open_with(c).unwrap_or_else(|e| panic!("{e}"))
}

fn on(port: u16) -> UdpMulticastBus {
    open(UdpMulticastConfig::new(group(port)))
}

async fn recv(bus: &UdpMulticastBus) -> Received {
    match tokio::time::timeout(WAIT, bus.recv()).await {
        Ok(r) => r.unwrap_or_else(|e| panic!("{}: {e}", bus.name())),
        Err(_) => panic!("{}: no frame within {WAIT:?}", bus.name()),
    }
}

async fn assert_quiet(bus: &UdpMulticastBus) {
    if let Ok(r) = tokio::time::timeout(QUIET, bus.recv()).await {
        panic!("{}: unexpected {r:?}", bus.name());
    }
}

fn frames() -> Vec<CanAnyFrame> {
    let mut brs = FdFlags::empty();
    brs.set(FdFlags::BRS, true);
    vec![
        CanDataFrame::new(StandardId::new(0x123).unwrap(), &[1, 2, 3])
            .unwrap()
            .into(),
        CanDataFrame::new(ExtendedId::new(0x1ABC_DE00).unwrap(), &[0xDE, 0xAD])
            .unwrap()
            .into(),
        CanRemoteFrame::new_remote(StandardId::new(0x701).unwrap(), 1)
            .unwrap()
            .into(),
        CanFdFrame::with_flags(StandardId::new(0x456).unwrap(), &[7; 12], brs)
            .unwrap()
            .into(),
        CanFdFrame::new(ExtendedId::new(0x18FF_0001).unwrap(), &[9; 64])
            .unwrap()
            .into(),
    ]
}

#[test]
fn frames_go_both_ways_in_order_stamped_and_own_ones_stay_home() {
    if !in_netns(
        "frames_go_both_ways_in_order_stamped_and_own_ones_stay_home",
        MULTICAST_LO,
    ) {
        return;
    }
    rt().block_on(async {
        let (a, b) = (on(DEFAULT_PORT), on(DEFAULT_PORT));
        assert!(a.supports_fd());
        assert_eq!(a.name(), "udp-multicast:239.74.163.2:43113");
        let sent = frames();
        for f in &sent {
            a.send(f).await.unwrap();
        }
        let mut last = None;
        for f in &sent {
            let r = recv(&b).await;
            assert_eq!(&r.frame, f);
            let k = r.kernel_time.expect("SO_TIMESTAMPNS stamp");
            assert!(k.elapsed().unwrap_or_default() < Duration::from_secs(5));
            if let Some(t) = last {
                assert!(r.timestamp >= t);
            }
            last = Some(r.timestamp);
        }
        assert_quiet(&b).await;
        // The sender hears nothing of its own (python-can's would: see the module docs).
        assert_quiet(&a).await;
        assert!(a.try_recv().unwrap().is_none());
        // And back the other way, through the never-waiting faces.
        b.try_send(&sent[0]).unwrap();
        let r = recv(&a).await;
        assert_eq!(r.frame, sent[0]);
        let (sa, sb) = (a.stats(), b.stats());
        assert_eq!((sa.tx_frames, sa.rx_frames, sa.echo_frames), (5, 1, 0));
        assert_eq!((sb.tx_frames, sb.rx_frames), (1, 5));
        assert_eq!((sb.rx_malformed, sb.rx_overflows), (0, 0));
        // Error frames are reports of a controller: refused, and counted as a failed send.
        let ef = tether_drivers::socketcan::CanErrorFrame::new_error(0x4, &[]).unwrap();
        let e = a.send(&CanAnyFrame::Error(ef)).await.unwrap_err();
        assert!(matches!(e, BusError::ErrorFrameNotSendable { .. }), "{e}");
    });
}

#[test]
fn own_frames_come_back_as_echoes_when_asked() {
    if !in_netns("own_frames_come_back_as_echoes_when_asked", MULTICAST_LO) {
        return;
    }
    rt().block_on(async {
        let mut c = UdpMulticastConfig::new(group(DEFAULT_PORT));
        c.recv_own_msgs = true;
        let a = open(c);
        let b = on(DEFAULT_PORT);
        let f = &frames()[0];
        a.send(f).await.unwrap();
        b.send(&frames()[1]).await.unwrap();
        assert_eq!(&recv(&a).await.frame, f);
        assert_eq!(recv(&a).await.frame, frames()[1]);
        let s = a.stats();
        assert_eq!((s.rx_frames, s.echo_frames, s.tx_frames), (2, 1, 1));
        // The wire as this bus saw it: its frame once, the other's once.
        assert_eq!(s.wire_bits(), s.tx_bits + b.stats().tx_bits);
    });
}

#[test]
fn other_groups_and_ports_are_other_buses() {
    if !in_netns("other_groups_and_ports_are_other_buses", MULTICAST_LO) {
        return;
    }
    rt().block_on(async {
        let a = on(DEFAULT_PORT);
        let a2 = on(DEFAULT_PORT);
        let other_port = on(DEFAULT_PORT + 1);
        let other_group = open(UdpMulticastConfig::new(SocketAddr::new(
            "239.74.163.3".parse().unwrap(),
            DEFAULT_PORT,
        )));
        a.send(&frames()[0]).await.unwrap();
        other_port.send(&frames()[1]).await.unwrap();
        other_group.send(&frames()[2]).await.unwrap();
        assert_eq!(recv(&a2).await.frame, frames()[0]);
        assert_quiet(&a2).await;
        assert_quiet(&other_port).await;
        assert_quiet(&other_group).await;
    });
}

#[test]
fn bad_datagrams_are_counted_and_skipped_and_fd_is_dropped_on_a_classic_bus() {
    if !in_netns(
        "bad_datagrams_are_counted_and_skipped_and_fd_is_dropped_on_a_classic_bus",
        MULTICAST_LO,
    ) {
        return;
    }
    rt().block_on(async {
        let mut c = UdpMulticastConfig::new(group(DEFAULT_PORT));
        c.fd = false;
        let classic = open(c);
        assert!(!classic.supports_fd());
        let e = classic.send(&frames()[3]).await.unwrap_err();
        assert!(matches!(e, BusError::FdNotSupported { .. }), "{e}");
        // A sender that is not a bus of ours: plain UDP to the group.
        let raw = UdpSocket::bind("0.0.0.0:0").unwrap();
        let to = group(DEFAULT_PORT);
        for junk in [
            &b"not msgpack"[..],
            &[0x81, 0xA1, b'x'],
            &[0xDD, 0xFF, 0xFF, 0xFF, 0xFF],
        ] {
            raw.send_to(junk, to).unwrap();
        }
        raw.send_to(&encode_datagram(&frames()[3], 1.0), to)
            .unwrap();
        // python-can may send error frames: they come as the transient error they report.
        let ef = tether_drivers::socketcan::CanErrorFrame::new_error(0x004, &[0, 0x10]).unwrap();
        raw.send_to(&encode_datagram(&CanAnyFrame::Error(ef), 1.0), to)
            .unwrap();
        raw.send_to(&encode_datagram(&frames()[1], 1.0), to)
            .unwrap();
        let e = tokio::time::timeout(WAIT, classic.recv())
            .await
            .unwrap()
            .unwrap_err();
        assert!(
            matches!(e, BusError::ErrorFrame { .. }) && e.is_transient(),
            "{e}"
        );
        let r = recv(&classic).await;
        assert_eq!(r.frame, frames()[1]);
        assert_quiet(&classic).await;
        let s = classic.stats();
        assert_eq!((s.rx_frames, s.rx_malformed, s.error_frames), (1, 3, 1));
        assert_eq!(classic.ignored_fd_frames(), 1);
    });
}

#[test]
fn a_full_receive_queue_loses_datagrams_and_counts_every_one() {
    if !in_netns(
        "a_full_receive_queue_loses_datagrams_and_counts_every_one",
        MULTICAST_LO,
    ) {
        return;
    }
    rt().block_on(async {
        let mut c = UdpMulticastConfig::new(group(DEFAULT_PORT));
        c.rx_buffer_bytes = 1; // the kernel's minimum: a few datagrams
        let small = open(c);
        let tx = on(DEFAULT_PORT);
        const SENT: u64 = 300;
        for i in 0..SENT {
            let f: CanAnyFrame =
                CanDataFrame::new(StandardId::new(0x181).unwrap(), &i.to_le_bytes())
                    .unwrap()
                    .into();
            tx.send(&f).await.unwrap();
        }
        // Loopback delivers from a softirq: let the last datagrams land (or be dropped).
        tokio::time::sleep(Duration::from_millis(200)).await;
        let mut got = Vec::new();
        while let Some(r) = small.try_recv().unwrap() {
            got.push(u64::from_le_bytes(r.frame.data().try_into().unwrap()));
        }
        // The kernel tells the drop count with the next datagram that gets in: one more.
        let f: CanAnyFrame =
            CanDataFrame::new(StandardId::new(0x181).unwrap(), &SENT.to_le_bytes())
                .unwrap()
                .into();
        tx.send(&f).await.unwrap();
        got.push(u64::from_le_bytes(
            recv(&small).await.frame.data().try_into().unwrap(),
        ));
        let s = small.stats();
        assert!(s.rx_overflows > 0, "{s:?}");
        assert_eq!(s.rx_frames + s.rx_overflows, SENT + 1, "{s:?}");
        assert_eq!(got.len() as u64, s.rx_frames);
        assert!(got.windows(2).all(|w| w[0] < w[1]), "{got:?}");
        eprintln!(
            "queue of the kernel's minimum size: {} of {} datagrams kept, {} lost and counted",
            s.rx_frames,
            SENT + 1,
            s.rx_overflows
        );
    });
}

#[test]
fn no_multicast_route_is_a_typed_error_that_names_the_fix() {
    if !in_netns(
        "no_multicast_route_is_a_typed_error_that_names_the_fix",
        "ip link set lo up",
    ) {
        return;
    }
    rt().block_on(async {
        let e = UdpMulticastBus::open_default().unwrap_err();
        assert!(matches!(e, BusError::NoMulticastRoute { .. }), "{e}");
        let m = e.to_string();
        assert!(m.contains("ip route add 224.0.0.0/4 dev lo"), "{m}");
        assert!(tether_drivers::AnyBus::is_setup_error(&e));
    });
}

#[test]
fn a_named_interface_is_joined_and_sent_through() {
    if !in_netns("a_named_interface_is_joined_and_sent_through", MULTICAST_LO) {
        return;
    }
    rt().block_on(async {
        let mut c = UdpMulticastConfig::new(group(DEFAULT_PORT));
        c.interface = Some("lo".into());
        let a = open(c);
        assert_eq!(a.name(), "udp-multicast:239.74.163.2:43113@lo");
        let b = on(DEFAULT_PORT);
        a.send(&frames()[0]).await.unwrap();
        assert_eq!(recv(&b).await.frame, frames()[0]);
    });
}

#[test]
fn ipv6_groups_work_where_ipv6_multicast_is_routed() {
    let setup = format!("{MULTICAST_LO} && {WITH_IPV6}");
    if !in_netns("ipv6_groups_work_where_ipv6_multicast_is_routed", &setup) {
        return;
    }
    rt().block_on(async {
        let g = SocketAddr::new(IpAddr::V6(DEFAULT_GROUP_V6), DEFAULT_PORT);
        let mut c = UdpMulticastConfig::new(g);
        c.interface = Some("mc0".into());
        let a = open(c.clone());
        let b = open(c);
        for f in &frames() {
            a.send(f).await.unwrap();
            assert_eq!(&recv(&b).await.frame, f);
        }
        assert_quiet(&a).await;
        assert!(a.name().starts_with("udp-multicast:[ff15:"), "{}", a.name());
    });
}
