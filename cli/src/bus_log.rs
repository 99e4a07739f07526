//! `bus-*.log` for `tether run`: a [`CanBus`] that passes everything through to the
//! transport and writes every frame the host sends or receives in `candump -l` format. The
//! demo logs from an endpoint of its in-process bus; across processes the host's own view
//! is what it can log on any transport: its sends (stamped when sent) and its receives
//! (stamped by the transport). Lines go to a [`Recorder`] (a writer thread with a bounded
//! queue), whose dropped lines are counted, never waited for.

use std::path::Path;
use std::sync::Mutex;

use tether_drivers::{BusError, BusStats, CanAnyFrame, CanBus, Received, SharedClock};
use tether_hal::can::Frame as _;
use tether_host::telemetry::{push_candump_line, RecordError, RecordStats, Recorder};

/// A transport whose traffic is also written to a candump log.
pub struct LoggedBus<B: CanBus> {
    inner: B,
    log: Mutex<Recorder>,
    /// The interface name written in each line.
    iface: String,
    /// What a sent frame is stamped with (the host's protocol clock).
    clock: SharedClock,
}

impl<B: CanBus> LoggedBus<B> {
    /// `inner`, logging to `path` (created now) under the interface name `iface`.
    pub fn new(
        inner: B,
        path: &Path,
        iface: &str,
        clock: SharedClock,
    ) -> Result<Self, RecordError> {
        Ok(LoggedBus {
            inner,
            log: Mutex::new(Recorder::create(path, &[], 1 << 18)?),
            iface: iface.to_string(),
            clock,
        })
    }

    /// Flush and close the log; its line counts.
    pub fn finish(&self) -> Result<RecordStats, RecordError> {
        self.recorder().finish()
    }

    fn recorder(&self) -> std::sync::MutexGuard<'_, Recorder> {
        // A panic while a line was being formatted leaves the recorder usable.
        self.log.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn write(&self, frame: &CanAnyFrame, time_s: f64) {
        let id = match frame.id() {
            tether_hal::can::Id::Standard(s) => u32::from(s.as_raw()),
            tether_hal::can::Id::Extended(e) => e.as_raw(),
        };
        let fd = matches!(frame, CanAnyFrame::Fd(_)).then_some(0);
        let (extended, data) = (frame.is_extended(), frame.data());
        self.recorder().record_with(|line| {
            push_candump_line(line, time_s, &self.iface, id, extended, data, fd)
        });
    }

    fn sent(&self, frames: &[CanAnyFrame]) {
        let t = tether_drivers::Clock::now(&*self.clock).as_secs_f64();
        for f in frames {
            self.write(f, t);
        }
    }

    fn received(&self, r: Result<Received, BusError>) -> Result<Received, BusError> {
        if let Ok(rx) = &r {
            self.write(&rx.frame, rx.timestamp.as_secs_f64());
        }
        r
    }
}

impl<B: CanBus> CanBus for LoggedBus<B> {
    async fn send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        let r = self.inner.send(frame).await;
        if r.is_ok() {
            self.sent(std::slice::from_ref(frame));
        }
        r
    }

    fn try_send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        let r = self.inner.try_send(frame);
        if r.is_ok() {
            self.sent(std::slice::from_ref(frame));
        }
        r
    }

    async fn send_all(&self, frames: &[CanAnyFrame]) -> (usize, Result<(), BusError>) {
        let (n, r) = self.inner.send_all(frames).await;
        self.sent(frames.get(..n).unwrap_or(frames));
        (n, r)
    }

    async fn recv(&self) -> Result<Received, BusError> {
        let r = self.inner.recv().await;
        self.received(r)
    }

    fn try_recv(&self) -> Result<Option<Received>, BusError> {
        match self.inner.try_recv() {
            Ok(Some(rx)) => self.received(Ok(rx)).map(Some),
            other => other,
        }
    }

    fn stats(&self) -> BusStats {
        self.inner.stats()
    }

    fn name(&self) -> &str {
        self.inner.name()
    }

    fn supports_fd(&self) -> bool {
        self.inner.supports_fd()
    }

    fn settled(&self) -> bool {
        self.inner.settled()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use tether_drivers::{ManualClock, VirtualBus};
    use tether_hal::Instant;

    fn frame(id: u16, data: &[u8]) -> CanAnyFrame {
        use tether_drivers::socketcan::{CanDataFrame, EmbeddedFrame as _, StandardId};
        let id = StandardId::new(id).unwrap();
        CanAnyFrame::Normal(CanDataFrame::new(id, data).unwrap())
    }

    #[tokio::test]
    async fn every_frame_sent_and_received_is_logged_in_order() {
        let dir = tempfile::tempdir().unwrap();
        let clock = ManualClock::new(Instant::ZERO);
        let shared: SharedClock = Arc::new(clock.clone());
        let bus = VirtualBus::builder("t")
            .shared_clock(shared.clone())
            .build();
        let peer = bus.endpoint("peer");
        let path = dir.path().join("bus-t.log");
        let logged = LoggedBus::new(bus.endpoint("host"), &path, "vcan0", shared).unwrap();

        clock.set(Instant::from_secs_f64(0.5));
        logged.send(&frame(0x080, &[])).await.unwrap();
        let (n, r) = logged
            .send_all(&[frame(0x201, &[1, 2]), frame(0x301, &[3])])
            .await;
        assert_eq!((n, r.is_ok()), (2, true));
        clock.set(Instant::from_secs_f64(0.75));
        peer.send(&frame(0x181, &[0xAB; 8])).await.unwrap();
        let rx = logged.recv().await.unwrap();
        assert_eq!(rx.frame.data(), &[0xAB; 8]);
        assert!(logged.try_recv().unwrap().is_none());

        let stats = logged.finish().unwrap();
        assert_eq!((stats.written, stats.dropped), (4, 0));
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines,
            [
                "(0.500000) vcan0 080#",
                "(0.500000) vcan0 201#0102",
                "(0.500000) vcan0 301#03",
                "(0.750000) vcan0 181#ABABABABABABABAB",
            ]
        );
    }
}
