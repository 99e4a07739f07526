//! The in-process CAN bus: any number of endpoints, one global frame order, bounded
//! receive queues whose overflows are counted, timestamps from a given clock.
//!
//! How order is kept: a send takes the bus's one order lock, numbers the frame, stamps it
//! and pushes it into every receiving endpoint's queue before releasing the lock. So every
//! queue holds frames in increasing sequence number, and all endpoints see one order.
//! Receivers lock only their own queue, so they contend with senders but not with each
//! other.
//!
//! Like a CAN bus, a send never waits for a slow receiver: a full receive queue loses the
//! new frame and counts it in that endpoint's [`BusStats::rx_overflows`].

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};

use socketcan::{CanAnyFrame, CanError, CanErrorFrame};
use tokio::sync::Notify;

use crate::bus::{CanBus, IdFilter, Received};
use crate::clock::{Clock, MonotonicClock, SharedClock};
use crate::error::BusError;
use crate::stats::{BusStats, StatsRecorder};

/// Receive queue length of an endpoint unless configured otherwise.
pub const DEFAULT_QUEUE_CAPACITY: usize = 1024;

/// Locks a mutex, taking the data even if another thread panicked while holding it: every
/// critical section here leaves the data consistent at each step.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// A small deterministic generator (SplitMix64) for the seeded loss setting.
#[derive(Debug)]
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// Seeded random loss of deliveries, for fault-injection tests.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Loss {
    /// Probability that one delivery (one frame to one endpoint) is dropped, 0.0–1.0.
    pub probability: f64,
    /// Seed: the same seed and the same sends drop the same deliveries.
    pub seed: u64,
}

/// How one endpoint receives.
#[derive(Clone, Debug, Default)]
pub struct EndpointConfig {
    /// Receive this endpoint's own frames too (like `CAN_RAW_RECV_OWN_MSGS`). Off by default.
    pub own_echo: bool,
    /// Accept only frames passing these filters (empty: all).
    pub filters: Vec<IdFilter>,
    /// Receive queue length; `None` takes the bus's default.
    pub queue_capacity: Option<usize>,
}

/// Builds a [`VirtualBus`].
pub struct VirtualBusBuilder {
    name: String,
    fd: bool,
    queue_capacity: usize,
    loss: Option<Loss>,
    clock: SharedClock,
}

impl VirtualBusBuilder {
    /// Whether CAN FD frames may be sent (default: yes).
    pub fn fd(mut self, fd: bool) -> Self {
        self.fd = fd;
        self
    }

    /// Default receive queue length of endpoints (at least 1).
    pub fn queue_capacity(mut self, capacity: usize) -> Self {
        self.queue_capacity = capacity.max(1);
        self
    }

    /// Drop deliveries at random (seeded). Probabilities outside 0–1 are clamped.
    pub fn loss(mut self, probability: f64, seed: u64) -> Self {
        let probability = if probability.is_nan() {
            0.0
        } else {
            probability.clamp(0.0, 1.0)
        };
        self.loss = Some(Loss { probability, seed });
        self
    }

    /// The clock that stamps frames (default [`MonotonicClock`]).
    pub fn clock(mut self, clock: impl Clock + 'static) -> Self {
        self.clock = Arc::new(clock);
        self
    }

    /// A clock already shared with others (the simulator's, the master's).
    pub fn shared_clock(mut self, clock: SharedClock) -> Self {
        self.clock = clock;
        self
    }

    /// The bus.
    pub fn build(self) -> VirtualBus {
        VirtualBus {
            shared: Arc::new(Shared {
                name: self.name,
                fd: self.fd,
                default_capacity: self.queue_capacity,
                clock: self.clock,
                wire: StatsRecorder::new(),
                order: Mutex::new(Order {
                    next_seq: 0,
                    next_endpoint_id: 0,
                    endpoints: Vec::new(),
                    loss: self.loss.map(|l| (SplitMix64(l.seed), l.probability)),
                }),
            }),
        }
    }
}

struct Shared {
    name: String,
    fd: bool,
    default_capacity: usize,
    clock: SharedClock,
    /// Everything that went onto the wire.
    wire: StatsRecorder,
    order: Mutex<Order>,
}

struct Order {
    next_seq: u64,
    next_endpoint_id: u64,
    endpoints: Vec<Arc<EndpointState>>,
    loss: Option<(SplitMix64, f64)>,
}

struct Queued {
    rx: Received,
    own: bool,
}

struct EndpointState {
    id: u64,
    label: String,
    own_echo: bool,
    filters: Vec<IdFilter>,
    capacity: usize,
    queue: Mutex<VecDeque<Queued>>,
    ready: Notify,
    stats: StatsRecorder,
}

/// An in-process CAN bus. Cheap to clone (clones are the same bus).
#[derive(Clone)]
pub struct VirtualBus {
    shared: Arc<Shared>,
}

impl std::fmt::Debug for VirtualBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VirtualBus")
            .field("name", &self.shared.name)
            .field("fd", &self.shared.fd)
            .field("endpoints", &self.endpoint_count())
            .finish()
    }
}

impl VirtualBus {
    /// A bus with default settings: FD allowed, queues of [`DEFAULT_QUEUE_CAPACITY`], no
    /// loss, stamped by [`MonotonicClock`].
    pub fn new(name: impl Into<String>) -> VirtualBus {
        Self::builder(name).build()
    }

    /// A bus to configure.
    pub fn builder(name: impl Into<String>) -> VirtualBusBuilder {
        VirtualBusBuilder {
            name: name.into(),
            fd: true,
            queue_capacity: DEFAULT_QUEUE_CAPACITY,
            loss: None,
            clock: Arc::new(MonotonicClock),
        }
    }

    /// The bus's name.
    pub fn name(&self) -> &str {
        &self.shared.name
    }

    /// A new endpoint with default settings (no own echo, no filters).
    pub fn endpoint(&self, name: &str) -> VirtualEndpoint {
        self.endpoint_with(name, EndpointConfig::default())
    }

    /// A new endpoint. It receives every frame sent after this call.
    pub fn endpoint_with(&self, name: &str, config: EndpointConfig) -> VirtualEndpoint {
        let mut order = lock(&self.shared.order);
        let id = order.next_endpoint_id;
        order.next_endpoint_id += 1;
        let capacity = config
            .queue_capacity
            .unwrap_or(self.shared.default_capacity)
            .max(1);
        let state = Arc::new(EndpointState {
            id,
            label: format!("{}/{}", self.shared.name, name),
            own_echo: config.own_echo,
            filters: config.filters,
            capacity,
            queue: Mutex::new(VecDeque::with_capacity(capacity.min(256))),
            ready: Notify::new(),
            stats: StatsRecorder::new(),
        });
        order.endpoints.push(Arc::clone(&state));
        VirtualEndpoint {
            bus: Arc::clone(&self.shared),
            state,
        }
    }

    /// How many endpoints are open.
    pub fn endpoint_count(&self) -> usize {
        lock(&self.shared.order).endpoints.len()
    }

    /// Everything sent on the bus so far: `tx_*` counts every frame on the wire, so
    /// `stats().load(window, bitrate)` is the bus load.
    pub fn stats(&self) -> BusStats {
        self.shared.wire.snapshot()
    }

    /// Simulates a bus error: every endpoint's next receive in order reports
    /// [`BusError::ErrorFrame`] with this error. Returns the sequence number it took.
    pub fn inject_error(&self, frame: CanErrorFrame) -> u64 {
        self.shared.deliver(CanAnyFrame::Error(frame), None)
    }

    /// The clock that stamps this bus's frames.
    pub fn clock(&self) -> SharedClock {
        Arc::clone(&self.shared.clock)
    }
}

impl Shared {
    /// Numbers, stamps and queues `frame` for every endpoint that should receive it;
    /// `from` is the sending endpoint's id. Returns the sequence number.
    fn deliver(&self, frame: CanAnyFrame, from: Option<u64>) -> u64 {
        let mut order = lock(&self.order);
        let seq = order.next_seq;
        order.next_seq += 1;
        // Stamped under the lock, so timestamps never decrease along the sequence.
        let rx = Received {
            frame,
            timestamp: self.clock.now(),
            seq,
            kernel_time: None,
        };
        let Order {
            endpoints, loss, ..
        } = &mut *order;
        for ep in endpoints.iter() {
            let own = from == Some(ep.id);
            if (own && !ep.own_echo) || !IdFilter::list_accepts(&ep.filters, &frame) {
                continue;
            }
            // An echo is local loopback, not a trip over the wire: never lost.
            if let (false, Some((rng, p))) = (own, loss.as_mut()) {
                if rng.next_f64() < *p {
                    ep.stats.record_injected_drop();
                    continue;
                }
            }
            let mut q = lock(&ep.queue);
            if q.len() >= ep.capacity {
                drop(q);
                ep.stats.record_rx_overflow();
                continue;
            }
            q.push_back(Queued { rx, own });
            drop(q);
            ep.ready.notify_one();
        }
        seq
    }

    /// [`Self::deliver`] for several frames in order: the same queues and sequence numbers,
    /// with one lock and one wake-up per receiver. The batch is stamped once: the same
    /// stamps as frame by frame with a clock that does not move meanwhile (the lock-step
    /// one), the same instant for the whole batch with a running clock. With frame loss
    /// the frames go one by one, so that the loss generator draws as it always does.
    fn deliver_all(&self, frames: &[CanAnyFrame], from: Option<u64>) {
        let mut order = lock(&self.order);
        if order.loss.is_some() || frames.len() < 2 {
            drop(order);
            for f in frames {
                self.deliver(*f, from);
            }
            return;
        }
        let first_seq = order.next_seq;
        order.next_seq += frames.len() as u64;
        let timestamp = self.clock.now();
        for ep in order.endpoints.iter() {
            let own = from == Some(ep.id);
            if own && !ep.own_echo {
                continue;
            }
            let mut q = lock(&ep.queue);
            let before = q.len();
            for (k, &frame) in frames.iter().enumerate() {
                if !IdFilter::list_accepts(&ep.filters, &frame) {
                    continue;
                }
                if q.len() >= ep.capacity {
                    ep.stats.record_rx_overflow();
                    continue;
                }
                let rx = Received {
                    frame,
                    timestamp,
                    seq: first_seq + k as u64,
                    kernel_time: None,
                };
                q.push_back(Queued { rx, own });
            }
            let pushed = q.len() > before;
            drop(q);
            if pushed {
                ep.ready.notify_one();
            }
        }
    }
}

/// One node's connection to a [`VirtualBus`]. Dropping it detaches it from the bus.
///
/// It is the async [`CanBus`] and, for plain loops, a synchronous one:
/// [`send_now`](VirtualEndpoint::send_now) and [`CanBus::try_recv`] never wait.
pub struct VirtualEndpoint {
    bus: Arc<Shared>,
    state: Arc<EndpointState>,
}

impl std::fmt::Debug for VirtualEndpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VirtualEndpoint")
            .field("name", &self.state.label)
            .field("queued", &self.queued())
            .finish()
    }
}

impl VirtualEndpoint {
    /// Puts `frame` on the bus now and returns its global sequence number. Never waits;
    /// fails only for frames the bus cannot carry (FD on a classic bus, error frames).
    pub fn send_now(&self, frame: &CanAnyFrame) -> Result<u64, BusError> {
        self.sendable(frame)?;
        let seq = self.bus.deliver(*frame, Some(self.state.id));
        self.state.stats.record_tx(frame);
        self.bus.wire.record_tx(frame);
        Ok(seq)
    }

    /// [`Self::send_now`] for several frames in order, stopping at the first the bus
    /// cannot carry: how many went out, and the error.
    pub fn send_all_now(&self, frames: &[CanAnyFrame]) -> (usize, Result<(), BusError>) {
        let mut result = Ok(());
        let mut ok = frames.len();
        for (i, f) in frames.iter().enumerate() {
            if let Err(e) = self.sendable(f) {
                (ok, result) = (i, Err(e));
                break;
            }
        }
        self.bus.deliver_all(&frames[..ok], Some(self.state.id));
        for f in &frames[..ok] {
            self.state.stats.record_tx(f);
            self.bus.wire.record_tx(f);
        }
        (ok, result)
    }

    /// `Ok` for a frame this bus carries; else the error, counted as a failed send.
    fn sendable(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        match frame {
            CanAnyFrame::Error(_) => {
                self.state.stats.record_tx_failure();
                return Err(BusError::ErrorFrameNotSendable {
                    bus: self.state.label.clone(),
                });
            }
            CanAnyFrame::Fd(_) if !self.bus.fd => {
                self.state.stats.record_tx_failure();
                return Err(BusError::FdNotSupported {
                    bus: self.state.label.clone(),
                });
            }
            _ => {}
        }
        Ok(())
    }

    /// Frames waiting in this endpoint's queue.
    pub fn queued(&self) -> usize {
        lock(&self.state.queue).len()
    }

    fn pop(&self) -> Result<Option<Received>, BusError> {
        let Some(q) = lock(&self.state.queue).pop_front() else {
            return Ok(None);
        };
        match q.rx.frame {
            CanAnyFrame::Error(ef) => {
                self.state.stats.record_error_frame();
                Err(BusError::ErrorFrame {
                    bus: self.state.label.clone(),
                    error: CanError::from(ef),
                    timestamp: q.rx.timestamp,
                })
            }
            frame => {
                self.state.stats.record_rx(&frame, q.own);
                Ok(Some(q.rx))
            }
        }
    }
}

impl Drop for VirtualEndpoint {
    fn drop(&mut self) {
        let id = self.state.id;
        lock(&self.bus.order).endpoints.retain(|e| e.id != id);
    }
}

impl CanBus for VirtualEndpoint {
    async fn send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        // Never waits for room, so take part in tokio's cooperative budget: a task sending
        // in a tight loop still lets the receivers on its worker run.
        tokio::task::coop::consume_budget().await;
        self.send_now(frame).map(|_| ())
    }

    async fn send_all(&self, frames: &[CanAnyFrame]) -> (usize, Result<(), BusError>) {
        tokio::task::coop::consume_budget().await;
        self.send_all_now(frames)
    }

    fn try_send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        self.send_now(frame).map(|_| ())
    }

    async fn recv(&self) -> Result<Received, BusError> {
        tokio::task::coop::consume_budget().await;
        loop {
            // Register interest before looking, so a frame queued in between is not missed
            // (notify_one leaves a permit when nobody waits yet).
            let ready = self.state.ready.notified();
            if let Some(rx) = self.pop()? {
                return Ok(rx);
            }
            ready.await;
        }
    }

    fn try_recv(&self) -> Result<Option<Received>, BusError> {
        self.pop()
    }

    fn stats(&self) -> BusStats {
        self.state.stats.snapshot()
    }

    fn name(&self) -> &str {
        &self.state.label
    }

    fn supports_fd(&self) -> bool {
        self.bus.fd
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::ManualClock;
    use socketcan::{CanFrame, EmbeddedFrame, StandardId};
    use tether_hal::Instant;

    fn frame(id: u16, data: &[u8]) -> CanAnyFrame {
        CanFrame::new(StandardId::new(id).unwrap(), data)
            .unwrap()
            .into()
    }

    #[test]
    fn loss_is_deterministic_for_a_seed_and_counted() {
        let run = |seed| {
            let bus = VirtualBus::builder("b").loss(0.3, seed).build();
            let tx = bus.endpoint("tx");
            let rx = bus.endpoint("rx");
            for i in 0..200u16 {
                tx.send_now(&frame(0x100 + (i % 64), &[i as u8])).unwrap();
            }
            let mut got = Vec::new();
            while let Some(r) = rx.try_recv().unwrap() {
                got.push(r.seq);
            }
            (got, rx.stats().injected_drops)
        };
        let (a, drops) = run(7);
        assert_eq!(run(7).0, a, "same seed, same losses");
        assert_ne!(run(8).0, a, "another seed, other losses");
        assert_eq!(
            a.len() as u64 + drops,
            200,
            "every frame delivered or counted"
        );
        assert!((40..=80).contains(&drops), "about 30 % lost: {drops}");
    }

    #[test]
    fn frames_are_stamped_with_the_bus_clock() {
        let clock = ManualClock::new(Instant::from_micros(100));
        let bus = VirtualBus::builder("b").clock(clock.clone()).build();
        let a = bus.endpoint("a");
        let b = bus.endpoint("b");
        a.send_now(&frame(0x80, &[])).unwrap();
        clock.advance(std::time::Duration::from_micros(1000));
        a.send_now(&frame(0x80, &[])).unwrap();
        let t: Vec<_> = std::iter::from_fn(|| b.try_recv().unwrap())
            .map(|r| r.timestamp)
            .collect();
        assert_eq!(t, [Instant::from_micros(100), Instant::from_micros(1100)]);
    }

    #[test]
    fn a_batch_arrives_as_its_frames_sent_one_by_one() {
        use socketcan::CanFdFrame;
        // Receivers of every kind: all frames, filtered, a short queue, the sender's echo.
        let run = |batched: bool| {
            let clock = ManualClock::new(Instant::from_micros(7));
            let bus = VirtualBus::builder("b").fd(false).clock(clock).build();
            let tx = bus.endpoint_with(
                "tx",
                EndpointConfig {
                    own_echo: true,
                    ..EndpointConfig::default()
                },
            );
            let all = bus.endpoint("all");
            let odd = bus.endpoint_with(
                "odd",
                EndpointConfig {
                    filters: vec![IdFilter::standard(0x101, 0x001)],
                    ..EndpointConfig::default()
                },
            );
            let short = bus.endpoint_with(
                "short",
                EndpointConfig {
                    queue_capacity: Some(5),
                    ..EndpointConfig::default()
                },
            );
            let fd: CanAnyFrame = CanFdFrame::new(StandardId::new(0x300).unwrap(), &[0; 12])
                .unwrap()
                .into();
            let mut frames: Vec<CanAnyFrame> =
                (0..8u16).map(|i| frame(0x100 + i, &[i as u8])).collect();
            frames.insert(6, fd); // a classic bus cannot carry it: the batch stops there
            let sent = if batched {
                tx.send_all_now(&frames)
            } else {
                let mut n = 0;
                let mut r = Ok(());
                for f in &frames {
                    if let Err(e) = tx.send_now(f) {
                        r = Err(e);
                        break;
                    }
                    n += 1;
                }
                (n, r)
            };
            let queue = |ep: &VirtualEndpoint| {
                std::iter::from_fn(|| ep.try_recv().unwrap())
                    .map(|r| (r.frame, r.seq, r.timestamp))
                    .collect::<Vec<_>>()
            };
            let stats = |ep: &VirtualEndpoint| format!("{:?}", ep.stats());
            (
                (sent.0, sent.1.map_err(|e| e.to_string())),
                [queue(&tx), queue(&all), queue(&odd), queue(&short)],
                [stats(&tx), stats(&all), stats(&odd), stats(&short)],
                format!("{:?}", bus.stats()),
            )
        };
        let (one_by_one, batched) = (run(false), run(true));
        assert_eq!(batched, one_by_one);
        assert_eq!(batched.0 .0, 6, "up to the FD frame");
        assert!(batched.0 .1.is_err());
        assert_eq!(batched.1[1].len(), 6);
        assert_eq!(batched.1[2].len(), 3, "the odd ids");
        assert_eq!(batched.1[3].len(), 5, "the short queue's capacity");
    }

    #[test]
    fn dropped_endpoints_stop_receiving() {
        let bus = VirtualBus::new("b");
        let a = bus.endpoint("a");
        let b = bus.endpoint("b");
        assert_eq!(bus.endpoint_count(), 2);
        drop(b);
        assert_eq!(bus.endpoint_count(), 1);
        a.send_now(&frame(0x80, &[])).unwrap();
        assert_eq!(bus.stats().tx_frames, 1);
    }

    #[test]
    fn injected_errors_arrive_in_order_as_transient_errors() {
        let bus = VirtualBus::new("b");
        let a = bus.endpoint("a");
        let b = bus.endpoint("b");
        a.send_now(&frame(0x80, &[])).unwrap();
        let err = CanErrorFrame::new_error(0x040, &[0; 8]).unwrap(); // bus-off
        bus.inject_error(err);
        a.send_now(&frame(0x81, &[])).unwrap();
        assert_eq!(b.try_recv().unwrap().unwrap().seq, 0);
        let e = b.try_recv().unwrap_err();
        assert!(e.is_transient(), "{e}");
        assert!(matches!(e, BusError::ErrorFrame { .. }));
        assert_eq!(b.try_recv().unwrap().unwrap().seq, 2);
        assert_eq!(b.stats().error_frames, 1);
        // The sender gets the error frame too: it is the bus's, not a node's.
        assert!(matches!(a.try_recv(), Err(BusError::ErrorFrame { .. })));
        assert!(a.send_now(&CanAnyFrame::Error(err)).is_err());
    }
}
