//! # tether-drivers
//!
//! The host side of Tether's CAN stack. This part holds the **transports**; the CANopen
//! master and the CiA 402 axis drivers built on them live beside them.
//!
//! - [`CanBus`]: the one async bus trait (`&self` methods: receive in one task while
//!   sending from another), with a never-waiting face (`try_send`, `try_recv`) for plain
//!   loops such as the lock-step simulator.
//! - [`VirtualBus`]: the in-process bus. Any number of [`VirtualEndpoint`]s, one global
//!   frame order with sequence numbers, bounded queues whose overflows are counted, frames
//!   stamped by a given [`Clock`] (virtual time in lock-step runs), seeded loss for fault
//!   injection, injected error frames.
//! - [`SocketCanBus`]: a SocketCAN interface (`can0`, `vcan0`), classic and FD frames,
//!   kernel receive timestamps, id filters, error frames as typed errors.
//! - [`UdpMulticastBus`]: python-can's `udp_multicast` interface, wire-compatible both
//!   ways: a virtual bus across processes and machines without kernel CAN.
//! - [`AnyBus`]: any of them, chosen by configuration; [`BusSpec`] names one in a string
//!   (`vcan0`, `udp-multicast:239.74.163.2:43113`).
//! - [`stats`]: frames and worst-case bits per transport, and the bus load they make.
//!
//! Frames are `socketcan::CanAnyFrame` (re-exported as [`socketcan`]), which implements
//! `embedded_can::Frame`, the trait the protocol cores are generic over. Errors are one
//! enum, [`BusError`], whose messages say what to do.
#![cfg_attr(not(test), deny(clippy::unwrap_used))]

pub mod any_bus;
pub mod bus;
pub mod cia402;
pub mod clock;
pub mod error;
#[cfg(feature = "logging")]
pub mod logging;
pub mod probe;
pub mod socketcan_bus;
pub mod spec;
pub mod stats;
pub mod udp_multicast;
pub mod virtual_bus;

pub use any_bus::AnyBus;
pub use bus::{send_all_past_transient, BatchSent, CanBus, IdFilter, Received};
pub use clock::{Clock, ManualClock, MonotonicClock, SharedClock, TokioClock};
pub use error::BusError;
pub use socketcan;
pub use socketcan::CanAnyFrame;
pub use socketcan_bus::{SocketCanBus, SocketCanConfig};
pub use spec::{BusSpec, BusSpecError, UdpMulticastSpec};
pub use stats::{bus_load, frame_bits, BitCount, Bitrate, BusStats, StatsRecorder};
pub use udp_multicast::{UdpMulticastBus, UdpMulticastConfig};
pub use virtual_bus::{EndpointConfig, Loss, VirtualBus, VirtualBusBuilder, VirtualEndpoint};
