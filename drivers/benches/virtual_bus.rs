//! Throughput of the in-process bus (criterion): frames per second from one sender to 1 and
//! to 12 receivers, each receiver a tokio task awaiting `recv` on a 2-worker runtime, and the
//! cost of one frame through the synchronous face (what the lock-step simulator pays).
//!
//! Run: `cargo bench -p tether-drivers --bench virtual_bus`.
// criterion's macros generate undocumented public functions.
#![allow(missing_docs)]

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use tether_drivers::socketcan::{CanFrame, EmbeddedFrame, StandardId};
use tether_drivers::{CanAnyFrame, CanBus, EndpointConfig, VirtualBus};

/// Frames sent before the sender waits for every receiver to catch up. Receive queues hold
/// a whole chunk, so nothing overflows and every frame is counted at every receiver.
const CHUNK: u64 = 2048;

fn pdo(i: u64) -> CanAnyFrame {
    let id = StandardId::new(0x181 + (i % 6) as u16).unwrap();
    CanFrame::new(id, &i.to_le_bytes()).unwrap().into()
}

/// Sends `frames` frames from one endpoint to `receivers` receiving tasks and returns the
/// time until the last receiver has the last frame.
fn fan_out(rt: &tokio::runtime::Runtime, receivers: usize, frames: u64) -> Duration {
    rt.block_on(async {
        let bus = VirtualBus::builder("bench")
            .queue_capacity(2 * CHUNK as usize)
            .build();
        let tx = bus.endpoint("tx");
        let got: Arc<Vec<AtomicU64>> =
            Arc::new((0..receivers).map(|_| AtomicU64::new(0)).collect());
        let mut tasks = Vec::new();
        for r in 0..receivers {
            let ep = bus.endpoint_with(&format!("rx{r}"), EndpointConfig::default());
            let got = Arc::clone(&got);
            tasks.push(tokio::spawn(async move {
                for _ in 0..frames {
                    ep.recv().await.unwrap();
                    got[r].fetch_add(1, Ordering::Release);
                }
                assert_eq!(ep.stats().rx_overflows, 0);
            }));
        }
        let start = Instant::now();
        let mut sent = 0;
        while sent < frames {
            let end = (sent + CHUNK).min(frames);
            for i in sent..end {
                tx.send_now(&pdo(i)).unwrap();
            }
            sent = end;
            // Let receivers catch up to within one chunk before sending more.
            while got.iter().any(|g| g.load(Ordering::Acquire) + CHUNK < sent) {
                tokio::task::yield_now().await;
            }
        }
        for t in tasks {
            t.await.unwrap();
        }
        start.elapsed()
    })
}

fn throughput(c: &mut Criterion) {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .build()
        .unwrap();
    let mut g = c.benchmark_group("virtual_bus_throughput");
    g.throughput(Throughput::Elements(1));
    for receivers in [1usize, 12] {
        g.bench_function(format!("1_to_{receivers}"), |b| {
            b.iter_custom(|iters| fan_out(&rt, receivers, iters))
        });
    }
    g.finish();
}

fn sync_face(c: &mut Criterion) {
    let mut g = c.benchmark_group("virtual_bus_sync");
    g.throughput(Throughput::Elements(1));
    g.bench_function("send_now_then_try_recv", |b| {
        let bus = VirtualBus::new("bench");
        let tx = bus.endpoint("tx");
        let rx = bus.endpoint("rx");
        let f = pdo(7);
        b.iter(|| {
            tx.send_now(&f).unwrap();
            rx.try_recv().unwrap().unwrap()
        })
    });
    g.bench_function("one_cycle_sync_tpdo_7_nodes", |b| {
        // One 1 kHz cycle of a rig: master sends SYNC, 6 drives answer with a TPDO each,
        // and all 7 nodes drain their queues (the lock-step simulator's inner loop).
        b.iter_batched_ref(
            || {
                let bus = VirtualBus::new("bench");
                let nodes: Vec<_> = (0..7).map(|n| bus.endpoint(&format!("n{n}"))).collect();
                (bus, nodes)
            },
            |(_bus, nodes)| {
                let sync: CanAnyFrame = CanFrame::new(StandardId::new(0x80).unwrap(), &[])
                    .unwrap()
                    .into();
                nodes[0].send_now(&sync).unwrap();
                for (n, node) in nodes.iter().enumerate().skip(1) {
                    node.send_now(&pdo(n as u64)).unwrap();
                }
                let mut seen = 0;
                for node in nodes.iter() {
                    while node.try_recv().unwrap().is_some() {
                        seen += 1;
                    }
                }
                assert_eq!(seen, 7 * 6);
            },
            BatchSize::SmallInput,
        )
    });
    g.finish();
}

criterion_group!(benches, throughput, sync_face);
criterion_main!(benches);
