//! One-way latency of the in-process bus, printed as percentiles (not criterion: criterion
//! reports means of batches, latency needs the distribution of single frames).
//!
//! Each frame is stamped by the bus clock when sent; the receiver reads the same clock when
//! `recv`/`try_recv` hands the frame over. Frames go one at a time, `GAP` apart, so this is
//! the unloaded latency: the cost of the queue and of waking the receiver.
//!
//! Run: `cargo bench -p tether-drivers --bench virtual_bus_latency`.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use tether_drivers::socketcan::{CanFrame, EmbeddedFrame, StandardId};
use tether_drivers::{CanAnyFrame, CanBus, Clock, MonotonicClock, VirtualBus};

const SAMPLES: usize = 20_000;
const WARMUP: usize = 500;
const GAP: Duration = Duration::from_micros(50);

fn frame() -> CanAnyFrame {
    CanFrame::new(StandardId::new(0x181).unwrap(), &[0; 8])
        .unwrap()
        .into()
}

fn spin_for(d: Duration) {
    let until = Instant::now() + d;
    while Instant::now() < until {
        std::hint::spin_loop();
    }
}

fn report(label: &str, mut ns: Vec<u64>) {
    ns.sort_unstable();
    let pct = |p: f64| ns[((ns.len() as f64 - 1.0) * p).round() as usize] as f64 / 1e3;
    println!(
        "{label:<44} n={:<6} median {:>7.2} µs  p99 {:>7.2} µs  p99.9 {:>7.2} µs  max {:>8.2} µs",
        ns.len(),
        pct(0.5),
        pct(0.99),
        pct(0.999),
        pct(1.0)
    );
}

/// Receivers are tokio tasks awaiting `recv` on a 2-worker runtime; the sender is a plain
/// thread (like the lock-step loop or a blocking producer).
fn async_receivers(receivers: usize) {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .build()
        .unwrap();
    let bus = VirtualBus::new("latency");
    let tx = bus.endpoint("tx");
    let done = Arc::new(AtomicU64::new(0));
    let mut handles = Vec::new();
    for r in 0..receivers {
        let ep = bus.endpoint(&format!("rx{r}"));
        let done = Arc::clone(&done);
        handles.push(rt.spawn(async move {
            let mut lat = Vec::with_capacity(SAMPLES);
            for i in 0..WARMUP + SAMPLES {
                let rx = ep.recv().await.unwrap();
                let now = MonotonicClock.now();
                if i >= WARMUP {
                    lat.push((now - rx.timestamp).as_nanos() as u64);
                }
                done.fetch_add(1, Ordering::Release);
            }
            lat
        }));
    }
    for i in 0..WARMUP + SAMPLES {
        tx.send_now(&frame()).unwrap();
        // Wait for every receiver, then leave a gap so samples do not queue up.
        let target = ((i + 1) * receivers) as u64;
        while done.load(Ordering::Acquire) < target {
            std::hint::spin_loop();
        }
        spin_for(GAP);
    }
    let mut all = Vec::new();
    for h in handles {
        all.extend(rt.block_on(h).unwrap());
    }
    report(
        &format!("async recv, 1 -> {receivers} (all receivers)"),
        all,
    );
}

/// Receiver is a thread spinning on `try_recv` (the synchronous face).
fn spinning_receiver() {
    let bus = VirtualBus::new("latency");
    let tx = bus.endpoint("tx");
    let rx = bus.endpoint("rx");
    let got = Arc::new(AtomicU64::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let (got2, stop2) = (Arc::clone(&got), Arc::clone(&stop));
    let h = std::thread::spawn(move || {
        let mut lat = Vec::with_capacity(SAMPLES + WARMUP);
        while !stop2.load(Ordering::Acquire) {
            if let Some(r) = rx.try_recv().unwrap() {
                lat.push((MonotonicClock.now() - r.timestamp).as_nanos() as u64);
                got2.fetch_add(1, Ordering::Release);
            }
        }
        lat
    });
    for i in 0..WARMUP + SAMPLES {
        tx.send_now(&frame()).unwrap();
        while got.load(Ordering::Acquire) < (i + 1) as u64 {
            std::hint::spin_loop();
        }
        spin_for(GAP);
    }
    stop.store(true, Ordering::Release);
    let lat = h.join().unwrap();
    report(
        "sync try_recv, spinning thread, 1 -> 1",
        lat[WARMUP..].to_vec(),
    );
}

fn main() {
    // `cargo bench` passes `--bench`; `cargo test --benches` passes nothing and wants speed.
    if !std::env::args().any(|a| a == "--bench") {
        println!("virtual_bus_latency: run with `cargo bench` to measure");
        return;
    }
    println!(
        "one-way latency, send -> receive on the same clock, {SAMPLES} samples, {GAP:?} apart"
    );
    spinning_receiver();
    async_receivers(1);
    async_receivers(12);
}
