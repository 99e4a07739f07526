//! A transport chosen at run time (from configuration), without `dyn`: the composition
//! root opens one of these ([`AnyBus::open`] from a [`BusSpec`]) and hands it to code
//! generic over [`CanBus`].

use socketcan::CanAnyFrame;

use crate::bus::{CanBus, Received};
use crate::clock::SharedClock;
use crate::error::BusError;
use crate::socketcan_bus::{SocketCanBus, SocketCanConfig};
use crate::spec::BusSpec;
use crate::stats::BusStats;
use crate::udp_multicast::{UdpMulticastBus, UdpMulticastConfig};
use crate::virtual_bus::VirtualEndpoint;

/// Any transport.
#[derive(Debug)]
pub enum AnyBus {
    /// An endpoint of the in-process bus.
    Virtual(VirtualEndpoint),
    /// A SocketCAN interface.
    SocketCan(SocketCanBus),
    /// A UDP multicast group (python-can's `udp_multicast`).
    UdpMulticast(UdpMulticastBus),
}

impl AnyBus {
    /// Opens the bus `spec` names, with each transport's defaults (no own echo, every
    /// frame, the monotonic clock). Inside a tokio runtime with I/O enabled.
    pub fn open(spec: &BusSpec) -> Result<AnyBus, BusError> {
        match spec {
            BusSpec::SocketCan { interface } => SocketCanBus::open(interface).map(AnyBus::from),
            BusSpec::UdpMulticast(u) => {
                let mut c = UdpMulticastConfig::new(u.group);
                c.interface = u.interface.clone();
                c.hop_limit = u.hop_limit;
                UdpMulticastBus::open_with(c).map(AnyBus::from)
            }
        }
    }

    /// Like [`AnyBus::open`], with receive times mapped onto `clock`.
    pub fn open_with_clock(spec: &BusSpec, clock: SharedClock) -> Result<AnyBus, BusError> {
        match spec {
            BusSpec::SocketCan { interface } => SocketCanBus::open_with(
                interface,
                SocketCanConfig {
                    clock,
                    ..SocketCanConfig::default()
                },
            )
            .map(AnyBus::from),
            BusSpec::UdpMulticast(u) => {
                let mut c = UdpMulticastConfig::new(u.group);
                c.interface = u.interface.clone();
                c.hop_limit = u.hop_limit;
                c.clock = clock;
                UdpMulticastBus::open_with(c).map(AnyBus::from)
            }
        }
    }

    /// Whether a failure to open is the caller's to fix (a missing interface, no kernel
    /// CAN, an interface down, no multicast route, a group that cannot be joined): bad
    /// input rather than a runtime failure.
    pub fn is_setup_error(e: &BusError) -> bool {
        matches!(
            e,
            BusError::NoSuchInterface { .. }
                | BusError::NoKernelCan { .. }
                | BusError::InterfaceDown { .. }
                | BusError::NoMulticastRoute { .. }
                | BusError::GroupNotJoinable { .. }
        )
    }
}

impl From<UdpMulticastBus> for AnyBus {
    fn from(b: UdpMulticastBus) -> Self {
        AnyBus::UdpMulticast(b)
    }
}

impl From<VirtualEndpoint> for AnyBus {
    fn from(e: VirtualEndpoint) -> Self {
        AnyBus::Virtual(e)
    }
}

impl From<SocketCanBus> for AnyBus {
    fn from(b: SocketCanBus) -> Self {
        AnyBus::SocketCan(b)
    }
}

impl CanBus for AnyBus {
    async fn send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        match self {
            AnyBus::Virtual(b) => b.send(frame).await,
            AnyBus::SocketCan(b) => b.send(frame).await,
            AnyBus::UdpMulticast(b) => b.send(frame).await,
        }
    }

    async fn send_all(&self, frames: &[CanAnyFrame]) -> (usize, Result<(), BusError>) {
        match self {
            AnyBus::Virtual(b) => b.send_all(frames).await,
            AnyBus::SocketCan(b) => b.send_all(frames).await,
            AnyBus::UdpMulticast(b) => b.send_all(frames).await,
        }
    }

    fn try_send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        match self {
            AnyBus::Virtual(b) => b.try_send(frame),
            AnyBus::SocketCan(b) => b.try_send(frame),
            AnyBus::UdpMulticast(b) => b.try_send(frame),
        }
    }

    async fn recv(&self) -> Result<Received, BusError> {
        match self {
            AnyBus::Virtual(b) => b.recv().await,
            AnyBus::SocketCan(b) => b.recv().await,
            AnyBus::UdpMulticast(b) => b.recv().await,
        }
    }

    fn try_recv(&self) -> Result<Option<Received>, BusError> {
        match self {
            AnyBus::Virtual(b) => b.try_recv(),
            AnyBus::SocketCan(b) => b.try_recv(),
            AnyBus::UdpMulticast(b) => b.try_recv(),
        }
    }

    fn stats(&self) -> BusStats {
        match self {
            AnyBus::Virtual(b) => b.stats(),
            AnyBus::SocketCan(b) => b.stats(),
            AnyBus::UdpMulticast(b) => b.stats(),
        }
    }

    fn name(&self) -> &str {
        match self {
            AnyBus::Virtual(b) => b.name(),
            AnyBus::SocketCan(b) => b.name(),
            AnyBus::UdpMulticast(b) => b.name(),
        }
    }

    fn supports_fd(&self) -> bool {
        match self {
            AnyBus::Virtual(b) => b.supports_fd(),
            AnyBus::SocketCan(b) => b.supports_fd(),
            AnyBus::UdpMulticast(b) => b.supports_fd(),
        }
    }
}
