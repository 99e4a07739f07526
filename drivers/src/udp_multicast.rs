//! UDP multicast transport, wire-compatible with python-can 4.x's `udp_multicast`
//! interface: a virtual CAN bus shared by processes (and machines on a LAN) with no kernel
//! CAN. One datagram per frame, the msgpack map of [`wire`]; any number of members, python-can
//! or ours, on one group and port.
//!
//! What python-can 4.6.1 does (`can/interfaces/udp_multicast/bus.py`), and what this does:
//!
//! | | python-can | here |
//! | --- | --- | --- |
//! | groups, port | 239.74.163.2 (IPv4), ff15:7079:7468:6f6e:6465:6d6f:6d63:6173 (IPv6, its default), 43113 | the same constants; `udp-multicast` alone means the IPv4 group |
//! | TTL / hop limit | `hop_limit = 1`: `IP_MULTICAST_TTL` or `IPV6_MULTICAST_HOPS` | 1 by default, [`UdpMulticastConfig::hop_limit`] |
//! | sharing the port | `SO_REUSEADDR` and `SO_REUSEPORT`, bound to the wildcard address | the same options, bound to the group address, and `IP_MULTICAST_ALL` off, so a second bus on another group of the same port hears nothing of this one (python-can's would) |
//! | own messages | `receive_own_messages=True` raises `NotImplementedError`; yet its one socket is a member of the group with multicast loop on, so a python-can bus **does** receive every message it sent | sent from a second socket on an ephemeral port and recognised on receive (source port and a digest of the datagram), so own frames are dropped unless [`UdpMulticastConfig::recv_own_msgs`]; then they come back counted as echoes ([`BusStats::echo_frames`]) |
//! | receive time | the kernel's `SO_TIMESTAMPNS` (wall clock) replaces the sender's `timestamp` | the same kernel stamp in [`Received::kernel_time`], mapped onto the transport's clock as SocketCAN's are; the sender's field is ignored |
//! | send time | the message's own `timestamp` (0.0 for a fresh `can.Message`) | the wall clock at sending, s since the UNIX epoch |
//! | FD | on by default; with `fd=False` sending FD raises and received FD frames are dropped silently | the same, [`UdpMulticastConfig::fd`] |
//! | filters | in user space | in user space ([`IdFilter`]) |
//! | a bad datagram | `recv` raises `CanOperationError` | counted in [`BusStats::rx_malformed`] and skipped, never a panic |
//!
//! **The receive queue** is the socket's kernel buffer (`SO_RCVBUF`, asked for
//! [`DEFAULT_RX_BUFFER_BYTES`] and capped by `net.core.rmem_max`): bounded, and what it
//! drops the kernel counts (`SO_RXQ_OVFL`): the count comes with the next datagram that
//! gets into the queue after the drops, so they show up in [`BusStats::rx_overflows`] when
//! that one is read. No task runs behind the bus: `try_recv` works in plain loops, as on
//! SocketCAN.
//!
//! **Crates.** tokio's `UdpSocket` for readiness and sends; socket2 for the options std
//! lacks (reuse-port, memberships by interface index, `IP_MULTICAST_ALL`); nix for
//! `recvmsg` with the timestamp and drop-count control messages, which neither offers;
//! rmpv for msgpack (see [`wire`]): it writes exactly the wire types python-can writes (float
//! 64 timestamp, bin data, nil channel) from a value tree, and reads any bytes into one
//! without trusting declared lengths (no preallocation from them) and with a depth limit, so
//! hostile datagrams cost no more than their size; rmp-serde would tie the accepted types
//! to serde's derive, and bare rmp would need a hand-written skipper for unknown values.
//!
//! **Limits** (it is UDP, not CAN): no arbitration, no ACK, no error frames from a
//! controller, datagrams can be lost or (across machines) reordered, and no real-time
//! guarantee.

pub mod wire;

use std::collections::VecDeque;
use std::hash::{Hash, Hasher};
use std::io::{self, IoSliceMut};
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr};
use std::os::fd::AsRawFd;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use nix::sys::socket::{
    recvmsg, setsockopt, sockopt, ControlMessageOwned, MsgFlags, SockaddrStorage,
};
use socket2::{Domain, InterfaceIndexOrAddress, Protocol, SockAddr, Socket, Type};
use socketcan::{CanAnyFrame, CanError};
use tether_hal::Instant;
use tokio::io::Interest;
use tokio::net::UdpSocket;

use crate::bus::{CanBus, IdFilter, Received};
use crate::clock::{MonotonicClock, SharedClock};
use crate::error::BusError;
use crate::stats::{BusStats, StatsRecorder};

pub use wire::{decode_datagram, encode_datagram, Decoded, Malformed, MAX_DATAGRAM_BYTES};

/// python-can's `UdpMulticastBus.DEFAULT_GROUP_IPv4`, our default group.
pub const DEFAULT_GROUP_V4: Ipv4Addr = Ipv4Addr::new(239, 74, 163, 2);
/// python-can's `UdpMulticastBus.DEFAULT_GROUP_IPv6` (python-can's default channel).
pub const DEFAULT_GROUP_V6: Ipv6Addr = Ipv6Addr::new(
    0xff15, 0x7079, 0x7468, 0x6f6e, 0x6465, 0x6d6f, 0x6d63, 0x6173,
);
/// python-can's default port.
pub const DEFAULT_PORT: u16 = 43113;
/// python-can's default hop limit (IPv6) / time to live (IPv4): the local network only.
pub const DEFAULT_HOP_LIMIT: u32 = 1;
/// The receive buffer asked for (the kernel caps it at `net.core.rmem_max`, 208 KiB by
/// default: about 400 of these small datagrams).
pub const DEFAULT_RX_BUFFER_BYTES: usize = 4 << 20;
/// Own datagrams remembered until they come back (a send burst longer than this without a
/// receive in between forgets the oldest, which then arrive as others' frames).
const OWN_IN_FLIGHT: usize = 4096;

/// How a [`UdpMulticastBus`] is opened.
#[derive(Clone)]
pub struct UdpMulticastConfig {
    /// Multicast group (224.0.0.0/4 or ff00::/8) and port.
    pub group: SocketAddr,
    /// The interface to join on and send through (`lo`, `eth0`); `None` lets the routing
    /// table choose, as python-can does.
    pub interface: Option<String>,
    /// IPv4 TTL / IPv6 hop limit of sent datagrams (python-can: 1).
    pub hop_limit: u32,
    /// Receive this bus's own frames too, counted as echoes. Off by default.
    pub recv_own_msgs: bool,
    /// Whether CAN FD frames may be sent and are received (on by default, as in python-can).
    pub fd: bool,
    /// Accept only frames passing these filters (empty: all). Error frames always pass.
    pub filters: Vec<IdFilter>,
    /// Receive buffer to ask the kernel for, bytes.
    pub rx_buffer_bytes: usize,
    /// Clock onto which kernel receive times are mapped (default [`MonotonicClock`]).
    pub clock: SharedClock,
}

impl UdpMulticastConfig {
    /// Defaults for `group`: no interface, hop limit 1, no own echo, FD on, no filters.
    pub fn new(group: SocketAddr) -> Self {
        UdpMulticastConfig {
            group,
            interface: None,
            hop_limit: DEFAULT_HOP_LIMIT,
            recv_own_msgs: false,
            fd: true,
            filters: Vec::new(),
            rx_buffer_bytes: DEFAULT_RX_BUFFER_BYTES,
            clock: Arc::new(MonotonicClock),
        }
    }
}

impl Default for UdpMulticastConfig {
    /// python-can's IPv4 group and port.
    fn default() -> Self {
        Self::new(SocketAddr::new(IpAddr::V4(DEFAULT_GROUP_V4), DEFAULT_PORT))
    }
}

impl std::fmt::Debug for UdpMulticastConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UdpMulticastConfig")
            .field("group", &self.group)
            .field("interface", &self.interface)
            .field("hop_limit", &self.hop_limit)
            .field("recv_own_msgs", &self.recv_own_msgs)
            .field("fd", &self.fd)
            .field("filters", &self.filters)
            .field("rx_buffer_bytes", &self.rx_buffer_bytes)
            .finish_non_exhaustive()
    }
}

/// The bus's name for `group` and `interface`: `udp-multicast:239.74.163.2:43113`,
/// `udp-multicast:[ff15::1]:43113@eth0` (what [`crate::BusSpec`] parses back).
pub fn bus_name(group: SocketAddr, interface: Option<&str>) -> String {
    match interface {
        Some(i) => format!("udp-multicast:{group}@{i}"),
        None => format!("udp-multicast:{group}"),
    }
}

/// A UDP multicast group as a CAN bus.
pub struct UdpMulticastBus {
    name: String,
    group: SocketAddr,
    rx: UdpSocket,
    tx: UdpSocket,
    tx_port: u16,
    fd: bool,
    recv_own_msgs: bool,
    filters: Vec<IdFilter>,
    clock: SharedClock,
    stats: StatsRecorder,
    rx_seq: AtomicU64,
    last_stamp_ns: AtomicU64,
    kernel_drops: AtomicU64,
    ignored_fd: AtomicU64,
    /// Digests of datagrams sent and not yet seen again, oldest first.
    own: Mutex<VecDeque<u64>>,
}

impl std::fmt::Debug for UdpMulticastBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UdpMulticastBus")
            .field("name", &self.name)
            .field("fd", &self.fd)
            .field("recv_own_msgs", &self.recv_own_msgs)
            .finish_non_exhaustive()
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // Every critical section leaves the queue consistent at each step.
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn digest(datagram: &[u8]) -> u64 {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    datagram.hash(&mut h);
    h.finish()
}

/// Which `recvmsg` outcome a datagram had.
enum Step {
    /// A frame for the application (or an error frame, as its error).
    Deliver(Result<Received, BusError>),
    /// Skipped (own, filtered, malformed, FD on a classic bus); read the next one.
    Skip,
}

impl UdpMulticastBus {
    /// Opens python-can's default IPv4 group and port. Inside a tokio runtime with I/O.
    pub fn open_default() -> Result<UdpMulticastBus, BusError> {
        Self::open_with(UdpMulticastConfig::default())
    }

    /// Opens a bus on `config.group`. Must be called inside a tokio runtime with I/O
    /// enabled.
    pub fn open_with(config: UdpMulticastConfig) -> Result<UdpMulticastBus, BusError> {
        let name = bus_name(config.group, config.interface.as_deref());
        if tokio::runtime::Handle::try_current().is_err() {
            return Err(BusError::NoRuntime { interface: name });
        }
        let group = config.group;
        let not_joinable = |hint: String, source: io::Error| BusError::GroupNotJoinable {
            bus: name.clone(),
            group: group.ip(),
            hint,
            source,
        };
        if !group.ip().is_multicast() {
            return Err(not_joinable(
                "use a multicast group: 224.0.0.0/4 (python-can's 239.74.163.2) or ff00::/8".into(),
                io::Error::from_raw_os_error(libc::EINVAL),
            ));
        }
        let ifindex = match &config.interface {
            None => 0,
            Some(i) => nix::net::if_::if_nametoindex(i.as_str()).map_err(|e| {
                not_joinable(
                    format!("there is no interface `{i}` (`ip link` lists them)"),
                    e.into(),
                )
            })?,
        };
        let io_err = |action: &'static str| {
            let name = name.clone();
            move |source| BusError::Io {
                interface: name,
                action,
                source,
            }
        };
        let no_route = |source: io::Error| BusError::NoMulticastRoute {
            bus: name.clone(),
            group: group.ip(),
            source,
        };
        let routeless = |e: &io::Error| {
            matches!(
                e.raw_os_error(),
                Some(libc::ENODEV) | Some(libc::ENETUNREACH) | Some(libc::EHOSTUNREACH)
            )
        };
        let domain = Domain::for_address(group);

        // Receiving: the group's port, shared with every other member on this machine.
        let rx = Socket::new(domain, Type::DGRAM, Some(Protocol::UDP))
            .map_err(io_err("creating the receive socket"))?;
        rx.set_reuse_address(true)
            .map_err(io_err("setting SO_REUSEADDR"))?;
        rx.set_reuse_port(true)
            .map_err(io_err("setting SO_REUSEPORT"))?;
        if group.is_ipv6() {
            rx.set_only_v6(true)
                .map_err(io_err("setting IPV6_V6ONLY"))?;
        }
        // Best effort: the kernel caps the size at net.core.rmem_max.
        let _ = rx.set_recv_buffer_size(config.rx_buffer_bytes);
        rx.bind(&SockAddr::from(group)).map_err(|e| {
            not_joinable(
                format!(
                    "port {} is taken by a program that did not set SO_REUSEADDR, or the \
                     address cannot be bound here",
                    group.port()
                ),
                e,
            )
        })?;
        let joined = match group.ip() {
            IpAddr::V4(g) => rx
                .join_multicast_v4_n(&g, &InterfaceIndexOrAddress::Index(ifindex))
                .and_then(|()| rx.set_multicast_all_v4(false)),
            IpAddr::V6(g) => rx.join_multicast_v6(&g, ifindex).and_then(|()| {
                // IPV6_MULTICAST_ALL exists since Linux 4.20; without it the bind to the
                // group address still keeps other groups out.
                match rx.set_multicast_all_v6(false) {
                    Err(e) if e.raw_os_error() == Some(libc::ENOPROTOOPT) => Ok(()),
                    r => r,
                }
            }),
        };
        joined.map_err(|e| {
            if routeless(&e) {
                return no_route(e);
            }
            let hint = match e.raw_os_error() {
                Some(libc::ENOBUFS) => {
                    "this socket's membership limit is reached (net.ipv4.igmp_max_memberships)"
                }
                Some(libc::EADDRNOTAVAIL) | Some(libc::EINVAL) => {
                    "the interface has no address of the group's family, or is not \
                     multicast-capable (`ip link set DEV multicast on`)"
                }
                _ => "check the group and the interface (`ip maddr` lists memberships)",
            };
            not_joinable(hint.into(), e)
        })?;
        setsockopt(&rx, sockopt::ReceiveTimestampns, &true)
            .map_err(|e| io_err("enabling SO_TIMESTAMPNS")(e.into()))?;
        setsockopt(&rx, sockopt::RxqOvfl, &1)
            .map_err(|e| io_err("enabling SO_RXQ_OVFL")(e.into()))?;
        rx.set_nonblocking(true)
            .map_err(io_err("setting non-blocking mode"))?;

        // Sending: a socket of its own, so that its datagrams are known when they loop back.
        let tx = Socket::new(domain, Type::DGRAM, Some(Protocol::UDP))
            .map_err(io_err("creating the send socket"))?;
        match group.ip() {
            IpAddr::V4(_) => {
                tx.set_multicast_ttl_v4(config.hop_limit)
                    .map_err(io_err("setting IP_MULTICAST_TTL"))?;
                tx.set_multicast_loop_v4(true)
                    .map_err(io_err("setting IP_MULTICAST_LOOP"))?;
                if let Some(i) = &config.interface {
                    let addr = interface_ipv4(i).ok_or_else(|| {
                        not_joinable(
                            format!("interface `{i}` has no IPv4 address to send from"),
                            io::Error::from_raw_os_error(libc::EADDRNOTAVAIL),
                        )
                    })?;
                    tx.set_multicast_if_v4(&addr)
                        .map_err(io_err("setting IP_MULTICAST_IF"))?;
                }
                tx.bind(&SockAddr::from(SocketAddr::new(
                    IpAddr::V4(Ipv4Addr::UNSPECIFIED),
                    0,
                )))
                .map_err(io_err("binding the send socket"))?;
            }
            IpAddr::V6(_) => {
                tx.set_only_v6(true)
                    .map_err(io_err("setting IPV6_V6ONLY"))?;
                tx.set_multicast_hops_v6(config.hop_limit)
                    .map_err(io_err("setting IPV6_MULTICAST_HOPS"))?;
                tx.set_multicast_loop_v6(true)
                    .map_err(io_err("setting IPV6_MULTICAST_LOOP"))?;
                if ifindex != 0 {
                    tx.set_multicast_if_v6(ifindex)
                        .map_err(io_err("setting IPV6_MULTICAST_IF"))?;
                }
                tx.bind(&SockAddr::from(SocketAddr::new(
                    IpAddr::V6(Ipv6Addr::UNSPECIFIED),
                    0,
                )))
                .map_err(io_err("binding the send socket"))?;
            }
        }
        tx.connect(&SockAddr::from(group)).map_err(|e| {
            if routeless(&e) {
                no_route(e)
            } else {
                io_err("connecting the send socket to the group")(e)
            }
        })?;
        let tx_port = tx
            .local_addr()
            .ok()
            .and_then(|a| a.as_socket())
            .map(|a| a.port())
            .unwrap_or(0);
        tx.set_nonblocking(true)
            .map_err(io_err("setting non-blocking mode"))?;

        let rx = UdpSocket::from_std(rx.into()).map_err(io_err("registering with tokio"))?;
        let tx = UdpSocket::from_std(tx.into()).map_err(io_err("registering with tokio"))?;
        Ok(UdpMulticastBus {
            name,
            group,
            rx,
            tx,
            tx_port,
            fd: config.fd,
            recv_own_msgs: config.recv_own_msgs,
            filters: config.filters,
            clock: config.clock,
            stats: StatsRecorder::new(),
            rx_seq: AtomicU64::new(0),
            last_stamp_ns: AtomicU64::new(0),
            kernel_drops: AtomicU64::new(0),
            ignored_fd: AtomicU64::new(0),
            own: Mutex::new(VecDeque::new()),
        })
    }

    /// The group and port.
    pub fn group(&self) -> SocketAddr {
        self.group
    }

    /// CAN FD frames received and dropped because this bus was opened without FD (what
    /// python-can does with them too).
    pub fn ignored_fd_frames(&self) -> u64 {
        self.ignored_fd.load(Ordering::Relaxed)
    }

    fn check_sendable(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        let err = match frame {
            CanAnyFrame::Error(_) => BusError::ErrorFrameNotSendable {
                bus: self.name.clone(),
            },
            CanAnyFrame::Fd(_) if !self.fd => BusError::FdNotSupported {
                bus: self.name.clone(),
            },
            _ => return Ok(()),
        };
        self.stats.record_tx_failure();
        Err(err)
    }

    /// The datagram for `frame`, remembered as our own before it can loop back.
    fn prepare(&self, frame: &CanAnyFrame) -> (Vec<u8>, u64) {
        let now_s = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_secs_f64())
            .unwrap_or(0.0);
        let datagram = encode_datagram(frame, now_s);
        let d = digest(&datagram);
        let mut own = lock(&self.own);
        if own.len() >= OWN_IN_FLIGHT {
            own.pop_front();
        }
        own.push_back(d);
        (datagram, d)
    }

    fn send_result(
        &self,
        frame: &CanAnyFrame,
        d: u64,
        r: io::Result<usize>,
    ) -> Result<(), BusError> {
        let source = match r {
            Ok(_) => {
                self.stats.record_tx(frame);
                return Ok(());
            }
            Err(e) => e,
        };
        {
            let mut own = lock(&self.own);
            if let Some(i) = own.iter().rposition(|&x| x == d) {
                own.remove(i);
            }
        }
        self.stats.record_tx_failure();
        let bus = self.name.clone();
        Err(match source.raw_os_error() {
            Some(libc::ENOBUFS) | Some(libc::EAGAIN) => BusError::TxQueueFull { bus },
            Some(libc::ENETUNREACH) | Some(libc::EHOSTUNREACH) | Some(libc::ENODEV) => {
                BusError::NoMulticastRoute {
                    bus,
                    group: self.group.ip(),
                    source,
                }
            }
            _ => BusError::Io {
                interface: bus,
                action: "sending a datagram",
                source,
            },
        })
    }

    /// Whether a datagram from `from` is one this bus sent: removes it (and any older ones,
    /// lost on the way: one socket's datagrams loop back in order) from the in-flight list.
    fn is_own(&self, from: Option<SocketAddr>, datagram: &[u8]) -> bool {
        if from.map(|a| a.port()) != Some(self.tx_port) {
            return false;
        }
        let d = digest(datagram);
        let mut own = lock(&self.own);
        match own.iter().position(|&x| x == d) {
            Some(i) => {
                own.drain(..=i);
                true
            }
            None => false,
        }
    }

    /// The kernel receive time mapped onto our clock (as `SocketCanBus` does): now on the
    /// clock less the datagram's age on the wall clock, never earlier than the last stamp.
    fn stamp(&self, kernel: Option<SystemTime>) -> Instant {
        crate::clock::stamp_kernel_time(&*self.clock, &self.last_stamp_ns, kernel)
    }

    /// Reads one datagram (`WouldBlock` when there is none) and decides what it is.
    fn read_one(&self) -> io::Result<Step> {
        let mut buf = [0u8; MAX_DATAGRAM_BYTES + 1];
        let mut cmsg = CmsgBuf([0; 128]);
        let (len, truncated, from, kernel, drops) = {
            let mut iov = [IoSliceMut::new(&mut buf)];
            let msg = recvmsg::<SockaddrStorage>(
                self.rx.as_raw_fd(),
                &mut iov,
                Some(&mut cmsg.0[..]),
                MsgFlags::MSG_DONTWAIT,
            )
            .map_err(io::Error::from)?;
            let mut kernel = None;
            let mut drops = None;
            if let Ok(cmsgs) = msg.cmsgs() {
                for c in cmsgs {
                    match c {
                        ControlMessageOwned::ScmTimestampns(ts) => {
                            kernel = u64::try_from(ts.tv_sec())
                                .ok()
                                .zip(u32::try_from(ts.tv_nsec()).ok())
                                .map(|(s, ns)| UNIX_EPOCH + Duration::new(s, ns));
                        }
                        ControlMessageOwned::RxqOvfl(n) => drops = Some(u64::from(n)),
                        _ => {}
                    }
                }
            }
            let from = msg.address.and_then(|a: SockaddrStorage| {
                a.as_sockaddr_in()
                    .map(|a| SocketAddr::from(*a))
                    .or_else(|| a.as_sockaddr_in6().map(|a| SocketAddr::from(*a)))
            });
            let truncated = msg.flags.contains(MsgFlags::MSG_TRUNC);
            (msg.bytes, truncated, from, kernel, drops)
        };
        if let Some(total) = drops {
            // The kernel's count is cumulative (and wraps at 2^32).
            let prev = self.kernel_drops.swap(total, Ordering::AcqRel);
            let new = if total >= prev {
                total - prev
            } else {
                total + (1 << 32) - prev
            };
            if new > 0 {
                self.stats.record_rx_overflows(new);
                tracing::warn!(bus = %self.name, lost = new, "receive buffer overflowed: datagrams lost");
            }
        }
        let datagram = buf.get(..len).unwrap_or_default();
        if truncated || len > MAX_DATAGRAM_BYTES {
            self.malformed(from, &Malformed::Truncated);
            return Ok(Step::Skip);
        }
        let own = self.is_own(from, datagram);
        if own && !self.recv_own_msgs {
            return Ok(Step::Skip);
        }
        let decoded = match decode_datagram(datagram) {
            Ok(d) => d,
            Err(e) => {
                self.malformed(from, &e);
                return Ok(Step::Skip);
            }
        };
        let frame = decoded.frame;
        if matches!(frame, CanAnyFrame::Fd(_)) && !self.fd {
            self.ignored_fd.fetch_add(1, Ordering::Relaxed);
            return Ok(Step::Skip);
        }
        if !IdFilter::list_accepts(&self.filters, &frame) {
            return Ok(Step::Skip);
        }
        let timestamp = self.stamp(kernel);
        if let CanAnyFrame::Error(ef) = frame {
            self.stats.record_error_frame();
            return Ok(Step::Deliver(Err(BusError::ErrorFrame {
                bus: self.name.clone(),
                error: CanError::from(ef),
                timestamp,
            })));
        }
        self.stats.record_rx(&frame, own);
        Ok(Step::Deliver(Ok(Received {
            frame,
            timestamp,
            seq: self.rx_seq.fetch_add(1, Ordering::Relaxed),
            kernel_time: kernel,
        })))
    }

    fn malformed(&self, from: Option<SocketAddr>, why: &Malformed) {
        let before = self.stats.snapshot().rx_malformed;
        self.stats.record_rx_malformed();
        let from = from.map(|a| a.to_string()).unwrap_or_else(|| "?".into());
        if before == 0 {
            tracing::warn!(bus = %self.name, %from, "skipped a datagram that is no frame: {why} (further ones are logged at debug)");
        } else {
            tracing::debug!(bus = %self.name, %from, "skipped a datagram that is no frame: {why}");
        }
    }

    /// Reads datagrams until one is for the application; `WouldBlock` when none is left.
    fn next_frame(&self) -> io::Result<Result<Received, BusError>> {
        loop {
            if let Step::Deliver(r) = self.read_one()? {
                return Ok(r);
            }
        }
    }

    fn recv_error(&self, source: io::Error) -> BusError {
        BusError::Io {
            interface: self.name.clone(),
            action: "receiving a datagram",
            source,
        }
    }
}

/// Control-message space, aligned for `cmsghdr` (a timespec and a u32 need 56 bytes).
#[repr(C, align(8))]
struct CmsgBuf([u8; 128]);

/// The first IPv4 address of interface `name`.
fn interface_ipv4(name: &str) -> Option<Ipv4Addr> {
    nix::ifaddrs::getifaddrs()
        .ok()?
        .filter(|a| a.interface_name == name)
        .find_map(|a| a.address.and_then(|s| s.as_sockaddr_in().map(|s| s.ip())))
}

impl CanBus for UdpMulticastBus {
    async fn send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        self.check_sendable(frame)?;
        let (datagram, d) = self.prepare(frame);
        let r = self.tx.send(&datagram).await;
        self.send_result(frame, d, r)
    }

    fn try_send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        self.check_sendable(frame)?;
        let (datagram, d) = self.prepare(frame);
        let r = self.tx.try_send(&datagram);
        self.send_result(frame, d, r)
    }

    async fn recv(&self) -> Result<Received, BusError> {
        match self
            .rx
            .async_io(Interest::READABLE, || self.next_frame())
            .await
        {
            Ok(r) => r,
            Err(e) => Err(self.recv_error(e)),
        }
    }

    fn try_recv(&self) -> Result<Option<Received>, BusError> {
        match self.next_frame() {
            Ok(r) => r.map(Some),
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(None),
            Err(e) => Err(self.recv_error(e)),
        }
    }

    fn stats(&self) -> BusStats {
        self.stats.snapshot()
    }

    fn name(&self) -> &str {
        &self.name
    }

    fn supports_fd(&self) -> bool {
        self.fd
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_python_cans() {
        let c = UdpMulticastConfig::default();
        assert_eq!(c.group, "239.74.163.2:43113".parse().unwrap());
        assert_eq!(c.hop_limit, 1);
        assert!(c.fd && !c.recv_own_msgs);
        assert_eq!(
            DEFAULT_GROUP_V6,
            "ff15:7079:7468:6f6e:6465:6d6f:6d63:6173"
                .parse::<Ipv6Addr>()
                .unwrap()
        );
        assert_eq!(bus_name(c.group, None), "udp-multicast:239.74.163.2:43113");
        assert_eq!(
            bus_name(
                SocketAddr::new(IpAddr::V6(DEFAULT_GROUP_V6), 1),
                Some("eth0")
            ),
            "udp-multicast:[ff15:7079:7468:6f6e:6465:6d6f:6d63:6173]:1@eth0"
        );
    }

    #[test]
    fn opening_outside_a_runtime_is_an_error_not_a_panic() {
        let e = UdpMulticastBus::open_default().unwrap_err();
        assert!(matches!(e, BusError::NoRuntime { .. }), "{e}");
    }

    #[tokio::test]
    async fn a_unicast_group_or_a_missing_interface_is_refused_saying_why() {
        let e =
            UdpMulticastBus::open_with(UdpMulticastConfig::new("127.0.0.1:43113".parse().unwrap()))
                .unwrap_err();
        assert!(matches!(e, BusError::GroupNotJoinable { .. }), "{e}");
        assert!(e.to_string().contains("224.0.0.0/4"), "{e}");
        let e = UdpMulticastBus::open_with(UdpMulticastConfig {
            interface: Some("nosuch0".into()),
            ..UdpMulticastConfig::default()
        })
        .unwrap_err();
        assert!(e.to_string().contains("no interface `nosuch0`"), "{e}");
    }

    #[test]
    fn no_route_says_how_to_add_one() {
        let e = BusError::NoMulticastRoute {
            bus: "udp-multicast:239.74.163.2:43113".into(),
            group: IpAddr::V4(DEFAULT_GROUP_V4),
            source: io::Error::from_raw_os_error(libc::ENODEV),
        };
        let m = e.to_string();
        assert!(m.contains("ip route add 224.0.0.0/4 dev lo"), "{m}");
        assert!(m.contains("@eth0"), "{m}");
        assert!(!e.is_transient());
    }
}
