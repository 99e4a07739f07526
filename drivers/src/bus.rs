//! The one bus trait every transport implements, what a receive returns, and id filters.

use std::future::Future;
use std::sync::Arc;
use std::time::SystemTime;

use socketcan::{CanAnyFrame, EmbeddedFrame, Id};
use tether_hal::Instant;

use crate::error::BusError;
use crate::stats::BusStats;

/// A frame as a transport delivers it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Received {
    /// The frame (never `CanAnyFrame::Error`: error frames arrive as
    /// [`BusError::ErrorFrame`]).
    pub frame: CanAnyFrame,
    /// When the frame was on the wire, on the transport's [`Clock`](crate::Clock): the send
    /// time on the in-process bus (identical at every endpoint), the kernel's receive time
    /// mapped onto the clock on SocketCAN. Never decreases from one receive to the next.
    pub timestamp: Instant,
    /// Order number. On the in-process bus it is global: every endpoint sees the same
    /// frame under the same number, and numbers increase in the one bus order. On
    /// SocketCAN it counts this socket's receives.
    pub seq: u64,
    /// The kernel's software receive timestamp (`SO_TIMESTAMPNS`, wall clock) on
    /// SocketCAN; `None` on the in-process bus.
    pub kernel_time: Option<SystemTime>,
}

/// What [`send_all_past_transient`] did.
#[derive(Debug)]
pub struct BatchSent {
    /// Frames that went out.
    pub sent: usize,
    /// Frames skipped for a transient error (each counted once).
    pub transient: usize,
    /// The error that ended the batch early, if one did (never a transient one).
    pub result: Result<(), BusError>,
}

/// Send `frames` as a batch ([`CanBus::send_all`]), going on past transient errors: what a
/// loop of `send` that counts and skips them does, frame for frame.
pub async fn send_all_past_transient<B: CanBus + ?Sized>(
    bus: &B,
    frames: &[CanAnyFrame],
) -> BatchSent {
    let mut done = BatchSent {
        sent: 0,
        transient: 0,
        result: Ok(()),
    };
    let mut rest = frames;
    while !rest.is_empty() {
        let (sent, r) = bus.send_all(rest).await;
        done.sent += sent;
        match r {
            Ok(()) => break,
            Err(e) if e.is_transient() => {
                done.transient += 1;
                rest = rest.get(sent + 1..).unwrap_or_default();
            }
            Err(e) => {
                done.result = Err(e);
                break;
            }
        }
    }
    done
}

/// A CAN transport: the in-process [`VirtualBus`](crate::VirtualBus) endpoint, a
/// [`SocketCanBus`](crate::SocketCanBus), or [`AnyBus`](crate::AnyBus) choosing between
/// them at run time.
///
/// Every method takes `&self`, so one task can await [`recv`](CanBus::recv) while another
/// (or the same one, in `select!`/`join!`) sends; share a transport with `Arc`. Both async
/// methods are cancel-safe: a `recv` dropped before it completes has consumed nothing, a
/// `send` dropped before it completes has sent nothing or the whole frame.
///
/// Two faces: async `send`/`recv` for tokio tasks, and the never-waiting
/// `try_send`/`try_recv` for plain loops (the lock-step simulator).
pub trait CanBus: Send + Sync {
    /// Sends `frame`, waiting for room in the transmit queue.
    fn send(&self, frame: &CanAnyFrame) -> impl Future<Output = Result<(), BusError>> + Send;

    /// Sends `frame` if that needs no waiting; [`BusError::TxQueueFull`] otherwise.
    fn try_send(&self, frame: &CanAnyFrame) -> Result<(), BusError>;

    /// Sends `frames` in order, as [`send`](CanBus::send) would one by one, and stops at
    /// the first error: how many went out, and that error. The in-process bus queues a
    /// batch under one lock per receiver (a SYNC's answer is six or seven frames).
    fn send_all(
        &self,
        frames: &[CanAnyFrame],
    ) -> impl Future<Output = (usize, Result<(), BusError>)> + Send {
        async move {
            for (i, f) in frames.iter().enumerate() {
                if let Err(e) = self.send(f).await {
                    return (i, Err(e));
                }
            }
            (frames.len(), Ok(()))
        }
    }

    /// Waits for the next frame. A bus error reported by the controller comes back as
    /// [`BusError::ErrorFrame`]; it is transient, call `recv` again.
    fn recv(&self) -> impl Future<Output = Result<Received, BusError>> + Send;

    /// The next frame if one is waiting, `Ok(None)` if not.
    fn try_recv(&self) -> Result<Option<Received>, BusError>;

    /// Counters since the transport was opened.
    fn stats(&self) -> BusStats;

    /// A name for messages and logs: the interface (`vcan0`) or `bus/endpoint`.
    fn name(&self) -> &str;

    /// Whether CAN FD frames can be sent.
    fn supports_fd(&self) -> bool;

    /// True when no frame can arrive until this end sends one: an in-memory lock-step peer
    /// that has answered everything and whose answers were all read. A waiting host ends
    /// its wait at once instead of at its time-out. Real transports never know that.
    fn settled(&self) -> bool {
        false
    }
}

impl<T: CanBus + ?Sized> CanBus for &T {
    fn send(&self, frame: &CanAnyFrame) -> impl Future<Output = Result<(), BusError>> + Send {
        (**self).send(frame)
    }
    fn send_all(
        &self,
        frames: &[CanAnyFrame],
    ) -> impl Future<Output = (usize, Result<(), BusError>)> + Send {
        (**self).send_all(frames)
    }
    fn try_send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        (**self).try_send(frame)
    }
    fn recv(&self) -> impl Future<Output = Result<Received, BusError>> + Send {
        (**self).recv()
    }
    fn try_recv(&self) -> Result<Option<Received>, BusError> {
        (**self).try_recv()
    }
    fn stats(&self) -> BusStats {
        (**self).stats()
    }
    fn name(&self) -> &str {
        (**self).name()
    }
    fn supports_fd(&self) -> bool {
        (**self).supports_fd()
    }
    fn settled(&self) -> bool {
        (**self).settled()
    }
}

impl<T: CanBus + ?Sized> CanBus for Arc<T> {
    fn send(&self, frame: &CanAnyFrame) -> impl Future<Output = Result<(), BusError>> + Send {
        (**self).send(frame)
    }
    fn send_all(
        &self,
        frames: &[CanAnyFrame],
    ) -> impl Future<Output = (usize, Result<(), BusError>)> + Send {
        (**self).send_all(frames)
    }
    fn try_send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        (**self).try_send(frame)
    }
    fn recv(&self) -> impl Future<Output = Result<Received, BusError>> + Send {
        (**self).recv()
    }
    fn try_recv(&self) -> Result<Option<Received>, BusError> {
        (**self).try_recv()
    }
    fn stats(&self) -> BusStats {
        (**self).stats()
    }
    fn name(&self) -> &str {
        (**self).name()
    }
    fn supports_fd(&self) -> bool {
        (**self).supports_fd()
    }
    fn settled(&self) -> bool {
        (**self).settled()
    }
}

/// Accept frames whose id, under `mask`, equals `id` (and whose id kind, standard or
/// extended, matches). A transport with several filters accepts a frame if any matches;
/// with none it accepts every frame. Error frames are not filtered.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct IdFilter {
    id: u32,
    mask: u32,
    extended: bool,
}

impl IdFilter {
    /// Standard (11-bit) ids with `id & mask == frame_id & mask`. Bits above 11 are ignored.
    pub const fn standard(id: u16, mask: u16) -> Self {
        IdFilter {
            id: (id & 0x7FF) as u32,
            mask: (mask & 0x7FF) as u32,
            extended: false,
        }
    }

    /// Extended (29-bit) ids with `id & mask == frame_id & mask`. Bits above 29 are ignored.
    pub const fn extended(id: u32, mask: u32) -> Self {
        IdFilter {
            id: id & 0x1FFF_FFFF,
            mask: mask & 0x1FFF_FFFF,
            extended: true,
        }
    }

    /// Exactly one id.
    pub fn exact(id: Id) -> Self {
        match id {
            Id::Standard(s) => Self::standard(s.as_raw(), 0x7FF),
            Id::Extended(e) => Self::extended(e.as_raw(), 0x1FFF_FFFF),
        }
    }

    /// The id pattern, `mask` and kind, as given.
    pub fn parts(&self) -> (u32, u32, bool) {
        (self.id, self.mask, self.extended)
    }

    /// Whether a frame with `id` passes.
    pub fn matches(&self, id: Id) -> bool {
        let (raw, extended) = match id {
            Id::Standard(s) => (u32::from(s.as_raw()), false),
            Id::Extended(e) => (e.as_raw(), true),
        };
        extended == self.extended && (raw & self.mask) == (self.id & self.mask)
    }

    /// Whether `frame` passes a list of filters (an empty list passes everything).
    pub fn list_accepts(filters: &[IdFilter], frame: &CanAnyFrame) -> bool {
        if filters.is_empty() || matches!(frame, CanAnyFrame::Error(_)) {
            return true;
        }
        let id = frame.id();
        filters.iter().any(|f| f.matches(id))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use socketcan::{CanFrame, ExtendedId, StandardId};

    fn sid(raw: u16) -> Id {
        Id::Standard(StandardId::new(raw).unwrap())
    }

    /// Refuses the frames whose first data byte is in `transient` (queue full) or is 0xFF
    /// (fatal); logs what it accepted.
    struct Picky {
        transient: Vec<u8>,
        sent: std::sync::Mutex<Vec<u8>>,
    }

    impl CanBus for Picky {
        async fn send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
            let b = frame.data()[0];
            if self.transient.contains(&b) {
                return Err(BusError::TxQueueFull {
                    bus: "picky".into(),
                });
            }
            if b == 0xFF {
                return Err(BusError::FdNotSupported {
                    bus: "picky".into(),
                });
            }
            self.sent.lock().unwrap().push(b);
            Ok(())
        }
        fn try_send(&self, _: &CanAnyFrame) -> Result<(), BusError> {
            unreachable!("not used")
        }
        async fn recv(&self) -> Result<Received, BusError> {
            std::future::pending().await
        }
        fn try_recv(&self) -> Result<Option<Received>, BusError> {
            Ok(None)
        }
        fn stats(&self) -> BusStats {
            BusStats::default()
        }
        fn name(&self) -> &str {
            "picky"
        }
        fn supports_fd(&self) -> bool {
            false
        }
    }

    #[test]
    fn a_batch_goes_on_past_transient_errors_and_stops_at_a_fatal_one() {
        let frames: Vec<CanAnyFrame> = [1u8, 2, 3, 4, 5, 0xFF, 7]
            .iter()
            .map(|&b| {
                CanFrame::new(StandardId::new(0x100).unwrap(), &[b])
                    .unwrap()
                    .into()
            })
            .collect();
        let bus = Picky {
            transient: vec![2, 3, 5],
            sent: std::sync::Mutex::new(Vec::new()),
        };
        let rt = tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap();
        let done = rt.block_on(send_all_past_transient(&bus, &frames));
        assert_eq!(*bus.sent.lock().unwrap(), [1, 4]);
        assert_eq!((done.sent, done.transient), (2, 3));
        assert!(matches!(done.result, Err(BusError::FdNotSupported { .. })));
        let done = rt.block_on(send_all_past_transient(&bus, &frames[..5]));
        assert_eq!((done.sent, done.transient), (2, 3));
        assert!(done.result.is_ok(), "a transient error last ends nothing");
    }

    #[test]
    fn masks_select_a_function_code_range() {
        // All TPDO1s (0x180 + node) and nothing else.
        let tpdo1 = IdFilter::standard(0x180, 0x780);
        assert!(tpdo1.matches(sid(0x181)));
        assert!(tpdo1.matches(sid(0x1FF)));
        assert!(!tpdo1.matches(sid(0x201)));
        assert!(!tpdo1.matches(sid(0x080)));
        // An extended id with the same low bits is a different frame.
        assert!(!tpdo1.matches(Id::Extended(ExtendedId::new(0x181).unwrap())));
        assert!(
            IdFilter::exact(Id::Extended(ExtendedId::new(0x181).unwrap()))
                .matches(Id::Extended(ExtendedId::new(0x181).unwrap()))
        );
    }

    #[test]
    fn a_list_accepts_if_any_filter_matches() {
        let f: CanAnyFrame = CanFrame::new(StandardId::new(0x701).unwrap(), &[5])
            .unwrap()
            .into();
        assert!(IdFilter::list_accepts(&[], &f));
        let list = [
            IdFilter::exact(sid(0x080)),
            IdFilter::standard(0x700, 0x780),
        ];
        assert!(IdFilter::list_accepts(&list, &f));
        assert!(!IdFilter::list_accepts(&list[..1], &f));
    }
}
