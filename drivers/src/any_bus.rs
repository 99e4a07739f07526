//! A transport chosen at run time (from configuration), without `dyn`: the composition
//! root opens one of these and hands it to code generic over [`CanBus`].

use socketcan::CanAnyFrame;

use crate::bus::{CanBus, Received};
use crate::error::BusError;
use crate::socketcan_bus::SocketCanBus;
use crate::stats::BusStats;
use crate::virtual_bus::VirtualEndpoint;

/// Either transport.
#[derive(Debug)]
pub enum AnyBus {
    /// An endpoint of the in-process bus.
    Virtual(VirtualEndpoint),
    /// A SocketCAN interface.
    SocketCan(SocketCanBus),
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
        }
    }

    async fn send_all(&self, frames: &[CanAnyFrame]) -> (usize, Result<(), BusError>) {
        match self {
            AnyBus::Virtual(b) => b.send_all(frames).await,
            AnyBus::SocketCan(b) => b.send_all(frames).await,
        }
    }

    fn try_send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        match self {
            AnyBus::Virtual(b) => b.try_send(frame),
            AnyBus::SocketCan(b) => b.try_send(frame),
        }
    }

    async fn recv(&self) -> Result<Received, BusError> {
        match self {
            AnyBus::Virtual(b) => b.recv().await,
            AnyBus::SocketCan(b) => b.recv().await,
        }
    }

    fn try_recv(&self) -> Result<Option<Received>, BusError> {
        match self {
            AnyBus::Virtual(b) => b.try_recv(),
            AnyBus::SocketCan(b) => b.try_recv(),
        }
    }

    fn stats(&self) -> BusStats {
        match self {
            AnyBus::Virtual(b) => b.stats(),
            AnyBus::SocketCan(b) => b.stats(),
        }
    }

    fn name(&self) -> &str {
        match self {
            AnyBus::Virtual(b) => b.name(),
            AnyBus::SocketCan(b) => b.name(),
        }
    }

    fn supports_fd(&self) -> bool {
        match self {
            AnyBus::Virtual(b) => b.supports_fd(),
            AnyBus::SocketCan(b) => b.supports_fd(),
        }
    }
}
