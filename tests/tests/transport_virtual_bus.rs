//! The in-process CAN bus as its users see it: one global order at every endpoint under
//! concurrent senders, fan-out to many endpoints, own echo, counted overflows, filters,
//! statistics, FD frames, timestamps from the bus clock (paused tokio time, lock-step).

use std::collections::HashMap;
use std::sync::Arc;
use std::time::Duration;

use tether_drivers::socketcan::id::FdFlags;
use tether_drivers::socketcan::{CanFdFrame, CanFrame, EmbeddedFrame, Id, StandardId};
use tether_drivers::{
    AnyBus, BusError, CanAnyFrame, CanBus, EndpointConfig, IdFilter, ManualClock, Received,
    TokioClock, VirtualBus, VirtualEndpoint,
};
use tether_hal::Instant;

fn sid(raw: u16) -> StandardId {
    StandardId::new(raw).unwrap()
}

fn classic(id: u16, data: &[u8]) -> CanAnyFrame {
    CanFrame::new(sid(id), data).unwrap().into()
}

/// A frame naming its sender and its number among that sender's frames.
fn tagged(sender: u16, n: u32) -> CanAnyFrame {
    classic(0x100 + sender, &n.to_le_bytes())
}

fn untag(f: &CanAnyFrame) -> (u16, u32) {
    let Id::Standard(s) = f.id() else {
        panic!("extended id")
    };
    let d = f.data();
    (
        s.as_raw() - 0x100,
        u32::from_le_bytes([d[0], d[1], d[2], d[3]]),
    )
}

fn drain(ep: &VirtualEndpoint) -> Vec<Received> {
    std::iter::from_fn(|| ep.try_recv().unwrap()).collect()
}

fn echo(on: bool) -> EndpointConfig {
    EndpointConfig {
        own_echo: on,
        ..EndpointConfig::default()
    }
}

/// Checks the order invariants for one endpoint's view and returns it as (seq, sender, n).
fn check_view(view: &[Received]) -> Vec<(u64, u16, u32)> {
    let v: Vec<_> = view
        .iter()
        .map(|r| {
            let (s, n) = untag(&r.frame);
            (r.seq, s, n)
        })
        .collect();
    assert!(
        v.windows(2).all(|w| w[0].0 < w[1].0),
        "sequence numbers increase"
    );
    assert!(
        view.windows(2).all(|w| w[0].timestamp <= w[1].timestamp),
        "timestamps never decrease along the order"
    );
    // Each sender's frames arrive in the order it sent them.
    let mut last: HashMap<u16, u32> = HashMap::new();
    for &(_, s, n) in &v {
        if let Some(prev) = last.insert(s, n) {
            assert!(n > prev, "sender {s}: {n} after {prev}");
        }
    }
    v
}

#[test]
fn concurrent_senders_all_endpoints_see_one_order() {
    const SENDERS: u16 = 4;
    const PER_SENDER: u32 = 3000;
    let total = SENDERS as usize * PER_SENDER as usize;
    let bus = VirtualBus::builder("order").queue_capacity(total).build();
    // Senders 0 and 1 hear their own frames, 2 and 3 do not; 3 listeners only listen.
    let senders: Vec<_> = (0..SENDERS)
        .map(|s| Arc::new(bus.endpoint_with(&format!("s{s}"), echo(s < 2))))
        .collect();
    let listeners: Vec<_> = (0..3).map(|l| bus.endpoint(&format!("l{l}"))).collect();

    std::thread::scope(|scope| {
        for (s, ep) in senders.iter().enumerate() {
            scope.spawn(move || {
                for n in 0..PER_SENDER {
                    ep.send_now(&tagged(s as u16, n)).unwrap();
                    if n % 64 == 0 {
                        std::thread::yield_now(); // interleave senders
                    }
                }
            });
        }
    });

    let reference = check_view(&drain(&listeners[0]));
    assert_eq!(reference.len(), total);
    let seqs: Vec<u64> = reference.iter().map(|r| r.0).collect();
    assert_eq!(seqs, (0..total as u64).collect::<Vec<_>>(), "no gaps");
    // The senders really interleaved (otherwise this test proves little).
    let switches = reference.windows(2).filter(|w| w[0].1 != w[1].1).count();
    assert!(switches > 10, "only {switches} sender switches");

    for l in &listeners[1..] {
        assert_eq!(check_view(&drain(l)), reference);
    }
    for (s, ep) in senders.iter().enumerate() {
        let view = check_view(&drain(ep));
        let expected: Vec<_> = reference
            .iter()
            .copied()
            .filter(|r| s < 2 || r.1 != s as u16)
            .collect();
        assert_eq!(view, expected, "sender {s} (echo {})", s < 2);
        let stats = ep.stats();
        assert_eq!(stats.tx_frames, PER_SENDER as u64);
        assert_eq!(stats.rx_overflows, 0);
        let own = if s < 2 { PER_SENDER as u64 } else { 0 };
        assert_eq!(stats.echo_frames, own);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn async_senders_and_waiting_receivers_agree_on_order() {
    const SENDERS: u16 = 3;
    const PER_SENDER: u32 = 500;
    let total = SENDERS as usize * PER_SENDER as usize;
    let bus = VirtualBus::new("async-order");
    let receivers: Vec<_> = (0..4)
        .map(|r| {
            let ep = bus.endpoint(&format!("r{r}"));
            tokio::spawn(async move {
                let mut v = Vec::with_capacity(total);
                while v.len() < total {
                    v.push(ep.recv().await.unwrap());
                }
                v
            })
        })
        .collect();
    let senders: Vec<_> = (0..SENDERS)
        .map(|s| {
            let ep = bus.endpoint(&format!("s{s}"));
            tokio::spawn(async move {
                for n in 0..PER_SENDER {
                    ep.send(&tagged(s, n)).await.unwrap();
                    tokio::task::yield_now().await;
                }
            })
        })
        .collect();
    for s in senders {
        s.await.unwrap();
    }
    let mut views = Vec::new();
    for r in receivers {
        views.push(check_view(&r.await.unwrap()));
    }
    assert_eq!(views[0].len(), total);
    for v in &views[1..] {
        assert_eq!(v, &views[0]);
    }
}

#[test]
fn one_frame_reaches_64_endpoints_once_with_the_same_seq_and_time() {
    let bus = VirtualBus::new("fanout");
    let tx = bus.endpoint("master");
    let nodes: Vec<_> = (0..64).map(|n| bus.endpoint(&format!("n{n}"))).collect();
    assert_eq!(bus.endpoint_count(), 65);
    let sync = classic(0x080, &[]);
    let seq = tx.send_now(&sync).unwrap();
    let pdo = classic(0x181, &[1, 2, 3, 4, 5, 6, 7, 8]);
    tx.send_now(&pdo).unwrap();
    let views: Vec<Vec<Received>> = nodes.iter().map(drain).collect();
    for (node, got) in nodes.iter().zip(&views) {
        assert_eq!(got.len(), 2, "{}", node.name());
        assert_eq!((got[0].frame, got[0].seq), (sync, seq));
        assert_eq!(got[0].timestamp, views[0][0].timestamp);
        assert_eq!(got[1].frame, pdo);
    }
    assert!(tx.try_recv().unwrap().is_none(), "no own echo by default");
}

#[test]
fn own_echo_is_per_endpoint() {
    let bus = VirtualBus::new("echo");
    let loud = bus.endpoint_with("loud", echo(true));
    let quiet = bus.endpoint("quiet");
    let f = classic(0x601, &[0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0]);
    loud.send_now(&f).unwrap();
    quiet.send_now(&f).unwrap();
    let loud_got = drain(&loud);
    let quiet_got = drain(&quiet);
    assert_eq!(loud_got.len(), 2, "its own frame and quiet's");
    assert_eq!(quiet_got.len(), 1, "only loud's frame");
    assert_eq!(quiet_got[0].seq, 0);
    assert_eq!(loud.stats().echo_frames, 1);
    assert_eq!(quiet.stats().echo_frames, 0);
    // Echo is not traffic twice: loud saw two frames on the wire, each once.
    assert_eq!(loud.stats().wire_bits().total(), 2 * 135);
}

#[test]
fn a_full_queue_loses_new_frames_counts_them_and_blocks_nobody() {
    let bus = VirtualBus::new("overflow");
    let tx = bus.endpoint("tx");
    let small = bus.endpoint_with(
        "small",
        EndpointConfig {
            queue_capacity: Some(4),
            ..EndpointConfig::default()
        },
    );
    let big = bus.endpoint("big");
    for n in 0..10 {
        tx.send_now(&tagged(0, n)).unwrap();
    }
    let kept: Vec<_> = drain(&small).iter().map(|r| untag(&r.frame).1).collect();
    assert_eq!(
        kept,
        [0, 1, 2, 3],
        "the oldest frames are kept, like a CAN FIFO"
    );
    assert_eq!(small.stats().rx_overflows, 6);
    assert_eq!(small.stats().rx_frames, 4);
    assert_eq!(
        drain(&big).len(),
        10,
        "one slow receiver does not cost others"
    );
    assert_eq!(big.stats().rx_overflows, 0);
    // Room again after draining.
    tx.send_now(&tagged(0, 10)).unwrap();
    assert_eq!(untag(&small.try_recv().unwrap().unwrap().frame).1, 10);
}

#[test]
fn filters_pass_only_matching_ids() {
    let bus = VirtualBus::new("filters");
    let tx = bus.endpoint("tx");
    let tpdo1 = bus.endpoint_with(
        "tpdo1",
        EndpointConfig {
            filters: vec![
                IdFilter::standard(0x180, 0x780),
                IdFilter::exact(Id::Standard(sid(0x080))),
            ],
            ..EndpointConfig::default()
        },
    );
    for id in [0x080, 0x181, 0x201, 0x1FF, 0x701, 0x200] {
        tx.send_now(&classic(id, &[])).unwrap();
    }
    let ids: Vec<_> = drain(&tpdo1)
        .iter()
        .map(|r| match r.frame.id() {
            Id::Standard(s) => s.as_raw(),
            Id::Extended(_) => 0,
        })
        .collect();
    assert_eq!(ids, [0x080, 0x181, 0x1FF]);
}

#[test]
fn statistics_count_worst_case_bits() {
    let bus = VirtualBus::new("stats");
    let master = bus.endpoint("master");
    let drive = bus.endpoint("drive");
    master.send_now(&classic(0x080, &[])).unwrap();
    drive.send_now(&classic(0x181, &[0; 8])).unwrap();
    assert_eq!(master.stats().tx_bits.nominal, 55, "SYNC");
    assert_eq!(drive.stats().tx_bits.nominal, 135, "8-byte PDO");
    assert_eq!(drain(&master).len(), 1);
    assert_eq!(drain(&drive).len(), 1);
    let m = master.stats();
    assert_eq!((m.tx_frames, m.rx_frames), (1, 1));
    assert_eq!(m.rx_bits.nominal, 135);
    assert_eq!(drive.stats().rx_bits.nominal, 55);
    // The bus's own count is the whole wire: 190 bits, 19 % of a 1 ms cycle at 1 Mbit/s.
    let wire = bus.stats();
    assert_eq!((wire.tx_frames, wire.tx_bits.total()), (2, 190));
    let load = wire.load(
        Duration::from_millis(1),
        tether_drivers::Bitrate::CLASSIC_1M,
    );
    assert!((load - 0.19).abs() < 1e-9, "{load}");
    assert_eq!(m.wire_bits(), wire.tx_bits, "the master saw the whole bus");
}

#[test]
fn fd_frames_are_carried_and_refused_on_a_classic_bus() {
    let bus = VirtualBus::new("fd");
    let a = bus.endpoint("a");
    let b = bus.endpoint("b");
    assert!(a.supports_fd());
    let payload: Vec<u8> = (0..64).collect();
    let fd: CanAnyFrame = CanFdFrame::with_flags(sid(0x181), &payload, FdFlags::BRS)
        .unwrap()
        .into();
    a.send_now(&fd).unwrap();
    let got = b.try_recv().unwrap().unwrap();
    assert_eq!(got.frame, fd);
    assert_eq!(got.frame.data(), &payload[..]);
    let bits = b.stats().rx_bits;
    assert!(bits.data > 512 && bits.nominal < 40, "{bits:?}");

    let classic_bus = VirtualBus::builder("classic").fd(false).build();
    let c = classic_bus.endpoint("c");
    let d = classic_bus.endpoint("d");
    assert!(!c.supports_fd());
    let e = c.send_now(&fd).unwrap_err();
    assert!(matches!(e, BusError::FdNotSupported { .. }), "{e}");
    assert_eq!(c.stats().tx_failures, 1);
    assert!(d.try_recv().unwrap().is_none(), "nothing reached the bus");
}

#[tokio::test(start_paused = true)]
async fn paused_time_stamps_frames_exactly_and_recv_times_out() {
    let bus = VirtualBus::builder("paused")
        .clock(TokioClock::new())
        .build();
    let rx = bus.endpoint("rx");
    let tx = bus.endpoint("tx");
    // Nothing sent: a bounded wait ends (instantly, tokio auto-advances paused time).
    let r = tokio::time::timeout(Duration::from_millis(10), rx.recv()).await;
    assert!(r.is_err(), "timed out");
    tokio::spawn(async move {
        tokio::time::sleep(Duration::from_millis(5)).await;
        tx.send(&classic(0x080, &[])).await.unwrap();
        tokio::time::sleep(Duration::from_millis(2)).await;
        tx.send(&classic(0x080, &[])).await.unwrap();
    });
    let a = rx.recv().await.unwrap();
    let b = rx.recv().await.unwrap();
    assert_eq!(a.timestamp, Instant::from_micros(15_000));
    assert_eq!(b.timestamp, Instant::from_micros(17_000));
}

#[tokio::test(start_paused = true)]
async fn a_cancelled_recv_loses_no_frame() {
    let bus = VirtualBus::new("cancel");
    let rx = bus.endpoint("rx");
    let tx = bus.endpoint("tx");
    for round in 0..3u32 {
        // A receive cancelled while it waits ...
        tokio::select! {
            r = rx.recv() => panic!("nothing was sent yet: {r:?}"),
            _ = tokio::time::sleep(Duration::from_millis(1)) => {}
        }
        tx.send_now(&tagged(0, round)).unwrap();
        // ... takes nothing with it: the next one gets exactly the frame sent since.
        let got = rx.recv().await.unwrap();
        assert_eq!(untag(&got.frame), (0, round));
    }
    assert!(rx.try_recv().unwrap().is_none());
}

/// Generic user of the trait: sends a request while its own receive is already waiting.
async fn request_reply<B: CanBus>(bus: &B, request: CanAnyFrame) -> Received {
    let (reply, sent) = tokio::join!(bus.recv(), bus.send(&request));
    sent.unwrap();
    reply.unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_trait_lets_a_node_send_while_its_receive_is_pending() {
    let bus = VirtualBus::new("generic");
    let master = AnyBus::from(bus.endpoint("master"));
    let drive = Arc::new(bus.endpoint("drive"));
    let responder = {
        let drive = Arc::clone(&drive);
        tokio::spawn(async move {
            let req = drive.recv().await.unwrap();
            let mut data = req.frame.data().to_vec();
            data[0] = 0x60;
            drive.send(&classic(0x581, &data)).await.unwrap();
        })
    };
    let reply = request_reply(&master, classic(0x601, &[0x40, 0x41, 0x60, 0, 0, 0, 0, 0])).await;
    responder.await.unwrap();
    assert_eq!(reply.frame.data()[..3], [0x60, 0x41, 0x60]);
    assert_eq!(master.name(), "generic/master");
    assert_eq!(drive.stats().rx_frames, 1);
}

#[test]
fn lock_step_loop_on_a_manual_clock() {
    // The simulator's loop: set the clock to the step's time, send, drain; no runtime.
    let clock = ManualClock::new(Instant::ZERO);
    let bus = VirtualBus::builder("lockstep").clock(clock.clone()).build();
    let master = bus.endpoint("master");
    let drives: Vec<_> = (1..=6)
        .map(|n| bus.endpoint(&format!("drive{n}")))
        .collect();
    for cycle in 0..100u64 {
        clock.set(Instant::from_micros(cycle * 1000));
        master.send_now(&classic(0x080, &[])).unwrap();
        for (n, d) in drives.iter().enumerate() {
            let sync = d.try_recv().unwrap().unwrap();
            assert_eq!(sync.timestamp, Instant::from_micros(cycle * 1000));
            d.send_now(&classic(0x181 + n as u16, &[0; 8])).unwrap();
        }
        let tpdos = drain(&master);
        assert_eq!(tpdos.len(), 6);
        // The other drives heard the TPDOs too; drain them for the next cycle.
        for d in &drives {
            assert_eq!(drain(d).len(), 5);
        }
    }
    let s = master.stats();
    assert_eq!((s.tx_frames, s.rx_frames, s.rx_overflows), (100, 600, 0));
    // 55 + 6 × 135 = 865 bits per 1 ms cycle: 86.5 % of 1 Mbit/s.
    let load = bus.stats().load(
        Duration::from_millis(100),
        tether_drivers::Bitrate::CLASSIC_1M,
    );
    assert!((load - 0.865).abs() < 1e-9, "{load}");
}

#[tokio::test(start_paused = true)]
async fn a_flooding_sender_lets_receivers_on_its_thread_run() {
    // One thread, a sender that never awaits anything but `send`: the bus takes part in
    // tokio's cooperative budget, so the receiver keeps up and a modest queue never fills.
    // (Paused time: if frames stop coming, the runtime idles and the timeout ends the loop.)
    const FRAMES: u32 = 10_000;
    let bus = VirtualBus::builder("flood").queue_capacity(512).build();
    let rx = bus.endpoint("rx");
    let tx = bus.endpoint("tx");
    let receiver = tokio::spawn(async move {
        while let Ok(r) = tokio::time::timeout(Duration::from_secs(1), rx.recv()).await {
            r.unwrap();
        }
        rx.stats()
    });
    for n in 0..FRAMES {
        tx.send(&tagged(0, n)).await.unwrap();
    }
    let stats = receiver.await.unwrap();
    assert_eq!((stats.rx_frames, stats.rx_overflows), (FRAMES as u64, 0));
}
