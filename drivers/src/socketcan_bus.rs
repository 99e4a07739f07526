//! SocketCAN transport: a real interface (`can0`) or a virtual one (`vcan0`), through the
//! `socketcan` crate, driven by tokio.
//!
//! One raw socket with CAN FD frames enabled serves both classic and FD interfaces (the
//! kernel accepts the FD option on either and delivers classic frames as classic); the
//! interface's MTU decides whether FD frames may be *sent*. The socket is wrapped in
//! tokio's `AsyncFd` here rather than in `socketcan::tokio::CanFdSocket`, because that
//! wrapper offers no non-blocking read with timestamps, which `try_recv` needs.
//!
//! Received frames carry the kernel's software receive timestamp (`SO_TIMESTAMPNS`), and
//! that time mapped onto the transport's clock. Error frames are decoded into
//! `socketcan::CanError` and returned as [`BusError::ErrorFrame`].

use std::io;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::SystemTime;

use socketcan::{
    CanAnyFrame, CanError, CanFdSocket, CanFilter, CanTimestamps, Socket, SocketOptions,
};
use tether_hal::Instant;
use tokio::io::unix::AsyncFd;
use tokio::io::Interest;

use crate::bus::{CanBus, IdFilter, Received};
use crate::clock::{MonotonicClock, SharedClock};
use crate::error::BusError;
use crate::stats::{BusStats, StatsRecorder};

/// How a [`SocketCanBus`] is opened.
#[derive(Clone)]
pub struct SocketCanConfig {
    /// Kernel-side id filters (empty: receive every frame).
    pub filters: Vec<IdFilter>,
    /// Receive this socket's own frames (`CAN_RAW_RECV_OWN_MSGS`). Off by default.
    pub recv_own_msgs: bool,
    /// Receive error frames (all error classes) as [`BusError::ErrorFrame`]. On by default.
    pub error_frames: bool,
    /// Clock onto which kernel receive times are mapped (default [`MonotonicClock`]). Use a
    /// real-time clock here: kernel times are wall-clock times.
    pub clock: SharedClock,
}

impl Default for SocketCanConfig {
    fn default() -> Self {
        SocketCanConfig {
            filters: Vec::new(),
            recv_own_msgs: false,
            error_frames: true,
            clock: Arc::new(MonotonicClock),
        }
    }
}

impl std::fmt::Debug for SocketCanConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SocketCanConfig")
            .field("filters", &self.filters)
            .field("recv_own_msgs", &self.recv_own_msgs)
            .field("error_frames", &self.error_frames)
            .finish_non_exhaustive()
    }
}

/// A CAN interface opened through SocketCAN.
pub struct SocketCanBus {
    interface: String,
    socket: AsyncFd<CanFdSocket>,
    fd: bool,
    clock: SharedClock,
    stats: StatsRecorder,
    rx_seq: AtomicU64,
    last_stamp_ns: AtomicU64,
}

impl std::fmt::Debug for SocketCanBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SocketCanBus")
            .field("interface", &self.interface)
            .field("fd", &self.fd)
            .finish_non_exhaustive()
    }
}

/// The error for a failed `socket`/`bind` on `interface`.
fn open_error(interface: &str, source: io::Error) -> BusError {
    let interface = interface.to_owned();
    match source.raw_os_error() {
        Some(libc::ENODEV) | Some(libc::ENXIO) => BusError::NoSuchInterface { interface, source },
        Some(libc::EAFNOSUPPORT) | Some(libc::EPROTONOSUPPORT) => {
            BusError::NoKernelCan { interface, source }
        }
        Some(libc::ENETDOWN) => BusError::InterfaceDown { interface },
        _ => BusError::Io {
            interface,
            action: "opening the socket",
            source,
        },
    }
}

/// The interface's MTU: sysfs first, netlink if sysfs is not mounted.
fn interface_mtu(interface: &str) -> Option<u32> {
    let path = format!("/sys/class/net/{interface}/mtu");
    if let Ok(text) = std::fs::read_to_string(path) {
        return text.trim().parse().ok();
    }
    let details = socketcan::CanInterface::open(interface)
        .ok()?
        .details()
        .ok()?;
    details.mtu.map(|m| m as u32)
}

/// Whether the interface is administratively up, if sysfs says (`IFF_UP` = bit 0).
fn interface_is_up(interface: &str) -> Option<bool> {
    let path = format!("/sys/class/net/{interface}/flags");
    let text = std::fs::read_to_string(path).ok()?;
    let flags = u32::from_str_radix(text.trim().trim_start_matches("0x"), 16).ok()?;
    Some(flags & 1 != 0)
}

/// Kernel filter for one [`IdFilter`]: the EFF flag is part of id and mask, so the id kind
/// must match as well.
fn kernel_filter(f: &IdFilter) -> CanFilter {
    let (id, mask, extended) = f.parts();
    let eff = if extended { libc::CAN_EFF_FLAG } else { 0 };
    CanFilter::new(id | eff, mask | libc::CAN_EFF_FLAG)
}

/// Registers the socket with tokio's reactor.
#[allow(unsafe_code)]
fn register(socket: CanFdSocket) -> io::Result<AsyncFd<CanFdSocket>> {
    // SAFETY: `CanFdSocket` owns its file descriptor (a `socket2::Socket`) from creation
    // to drop and never replaces it, so the fd `AsyncFd` registers stays valid and the
    // same for the whole life of the `AsyncFd`, which owns the socket.
    unsafe { AsyncFd::register(socket) }.map_err(|e| e.into_parts().1)
}

impl SocketCanBus {
    /// Opens `interface` with default settings (all frames, no own echo, error frames on).
    /// Must be called inside a tokio runtime with I/O enabled.
    pub fn open(interface: &str) -> Result<SocketCanBus, BusError> {
        Self::open_with(interface, SocketCanConfig::default())
    }

    /// Opens `interface`. Must be called inside a tokio runtime with I/O enabled.
    pub fn open_with(interface: &str, config: SocketCanConfig) -> Result<SocketCanBus, BusError> {
        if tokio::runtime::Handle::try_current().is_err() {
            return Err(BusError::NoRuntime {
                interface: interface.to_owned(),
            });
        }
        let socket = CanFdSocket::open(interface).map_err(|e| open_error(interface, e))?;
        if interface_is_up(interface) == Some(false) {
            return Err(BusError::InterfaceDown {
                interface: interface.to_owned(),
            });
        }
        let io = |action: &'static str| {
            move |source| BusError::Io {
                interface: interface.to_owned(),
                action,
                source,
            }
        };
        socket
            .set_nonblocking(true)
            .map_err(io("setting non-blocking mode"))?;
        socket
            .set_recv_own_msgs(config.recv_own_msgs)
            .map_err(io("setting CAN_RAW_RECV_OWN_MSGS"))?;
        if config.filters.is_empty() {
            socket.set_filter_accept_all()
        } else {
            let filters: Vec<CanFilter> = config.filters.iter().map(kernel_filter).collect();
            socket.set_filters(&filters)
        }
        .map_err(io("setting CAN_RAW_FILTER"))?;
        if config.error_frames {
            socket.set_error_filter_accept_all()
        } else {
            socket.set_error_filter_drop_all()
        }
        .map_err(io("setting CAN_RAW_ERR_FILTER"))?;
        socket
            .set_recv_timestamp(true)
            .map_err(io("enabling SO_TIMESTAMPNS"))?;
        // An unknown MTU is taken as classic: never claim FD the interface may not have.
        let fd = interface_mtu(interface) == Some(72);
        let socket = register(socket).map_err(io("registering with tokio"))?;
        Ok(SocketCanBus {
            interface: interface.to_owned(),
            socket,
            fd,
            clock: config.clock,
            stats: StatsRecorder::new(),
            rx_seq: AtomicU64::new(0),
            last_stamp_ns: AtomicU64::new(0),
        })
    }

    /// The interface name.
    pub fn interface(&self) -> &str {
        &self.interface
    }

    fn check_sendable(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        let err = match frame {
            CanAnyFrame::Error(_) => BusError::ErrorFrameNotSendable {
                bus: self.interface.clone(),
            },
            CanAnyFrame::Fd(_) if !self.fd => BusError::FdNotSupported {
                bus: self.interface.clone(),
            },
            _ => return Ok(()),
        };
        self.stats.record_tx_failure();
        Err(err)
    }

    fn send_result(&self, frame: &CanAnyFrame, r: io::Result<()>) -> Result<(), BusError> {
        let source = match r {
            Ok(()) => {
                self.stats.record_tx(frame);
                return Ok(());
            }
            Err(e) => e,
        };
        self.stats.record_tx_failure();
        let bus = self.interface.clone();
        Err(match source.raw_os_error() {
            Some(libc::ENOBUFS) | Some(libc::EAGAIN) => BusError::TxQueueFull { bus },
            Some(libc::ENETDOWN) => BusError::InterfaceDown { interface: bus },
            Some(libc::EINVAL) if matches!(frame, CanAnyFrame::Fd(_)) => {
                BusError::FdNotSupported { bus }
            }
            _ => BusError::Io {
                interface: bus,
                action: "sending a frame",
                source,
            },
        })
    }

    fn recv_error(&self, source: io::Error) -> BusError {
        let interface = self.interface.clone();
        match source.raw_os_error() {
            Some(libc::ENETDOWN) => BusError::InterfaceDown { interface },
            _ => BusError::Io {
                interface,
                action: "receiving a frame",
                source,
            },
        }
    }

    /// The kernel receive time mapped onto our clock: now on the clock, less the frame's
    /// age on the wall clock; never earlier than the previous stamp.
    fn stamp(&self, kernel: Option<SystemTime>) -> Instant {
        crate::clock::stamp_kernel_time(&*self.clock, &self.last_stamp_ns, kernel)
    }

    fn accept(&self, frame: CanAnyFrame, ts: CanTimestamps) -> Result<Received, BusError> {
        let timestamp = self.stamp(ts.socket);
        if let CanAnyFrame::Error(ef) = frame {
            self.stats.record_error_frame();
            return Err(BusError::ErrorFrame {
                bus: self.interface.clone(),
                error: CanError::from(ef),
                timestamp,
            });
        }
        self.stats.record_rx(&frame, false);
        Ok(Received {
            frame,
            timestamp,
            seq: self.rx_seq.fetch_add(1, Ordering::Relaxed),
            kernel_time: ts.socket,
        })
    }
}

impl CanBus for SocketCanBus {
    async fn send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        self.check_sendable(frame)?;
        let r = self
            .socket
            .async_io(Interest::WRITABLE, |s| s.write_frame(frame))
            .await;
        self.send_result(frame, r)
    }

    fn try_send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        self.check_sendable(frame)?;
        let r = self.socket.get_ref().write_frame(frame);
        self.send_result(frame, r)
    }

    async fn recv(&self) -> Result<Received, BusError> {
        let (frame, ts) = self
            .socket
            .async_io(Interest::READABLE, |s| s.read_frame_with_timestamps())
            .await
            .map_err(|e| self.recv_error(e))?;
        self.accept(frame, ts)
    }

    fn try_recv(&self) -> Result<Option<Received>, BusError> {
        match self.socket.get_ref().read_frame_with_timestamps() {
            Ok((frame, ts)) => self.accept(frame, ts).map(Some),
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(None),
            Err(e) => Err(self.recv_error(e)),
        }
    }

    fn stats(&self) -> BusStats {
        self.stats.snapshot()
    }

    fn name(&self) -> &str {
        &self.interface
    }

    fn supports_fd(&self) -> bool {
        self.fd
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errnos_map_to_errors_that_say_what_to_do() {
        let e = open_error("vcan3", io::Error::from_raw_os_error(libc::ENODEV));
        assert!(matches!(e, BusError::NoSuchInterface { .. }), "{e}");
        let e = open_error("vcan3", io::Error::from_raw_os_error(libc::EAFNOSUPPORT));
        assert!(matches!(e, BusError::NoKernelCan { .. }), "{e}");
        assert!(e.to_string().contains("modprobe"));
        let e = open_error("vcan3", io::Error::from_raw_os_error(libc::EPERM));
        assert!(matches!(e, BusError::Io { .. }), "{e}");
    }

    #[test]
    fn kernel_filters_pin_the_id_kind() {
        let f = kernel_filter(&IdFilter::standard(0x180, 0x780));
        let raw: &libc::can_filter = f.as_ref();
        assert_eq!(raw.can_id, 0x180);
        assert_eq!(raw.can_mask, 0x780 | libc::CAN_EFF_FLAG);
        let f = kernel_filter(&IdFilter::extended(0x18FF_0001, 0x1FFF_FFFF));
        let raw: &libc::can_filter = f.as_ref();
        assert_eq!(raw.can_id, 0x18FF_0001 | libc::CAN_EFF_FLAG);
    }

    #[test]
    fn opening_outside_a_runtime_is_an_error_not_a_panic() {
        let e = SocketCanBus::open("vcan0").unwrap_err();
        assert!(matches!(e, BusError::NoRuntime { .. }), "{e}");
    }

    #[tokio::test]
    async fn a_missing_interface_names_itself_and_the_fix() {
        let e = SocketCanBus::open("nosuch0").unwrap_err();
        assert!(matches!(e, BusError::NoSuchInterface { .. }), "{e}");
        assert!(
            e.to_string().contains("ip link add dev nosuch0 type vcan"),
            "{e}"
        );
    }
}
