//! # tether-canopen
//!
//! Sans-I/O CANopen cores: the CiA 301 communication services and the CiA 402 drive
//! state machine, shared by the drive firmware (slave) and the host (master).
//!
//! ## Contract
//!
//! This crate is `#![no_std]`, allocates nothing and is fully deterministic: it contains
//! no I/O and never reads a clock. Every time-dependent entry point takes
//! `now: tether_hal::Instant`, and time must never go backwards between calls.
//! Frames are `embedded_can::Frame`s of the caller's type, chosen per method call;
//! internally every service works on the small [`CanMsg`] copy.
//!
//! Composites ([`slave::SlaveNode`], and the services that stand alone) have four
//! families of methods:
//!
//! - getters;
//! - `handle_frame(now, &frame)` and `handle_timeout(now)` for input from the bus and the
//!   clock (a spurious `handle_timeout` is harmless);
//! - mutators for application commands;
//! - `poll_transmit()`, `poll_event()` and `poll_timeout()` for output. After any input or
//!   command, drain `poll_transmit` until `None` (frames in the order they must go on the
//!   bus), then `poll_event` until `None`, then arm one timer at `poll_timeout()`.
//!
//! ## Modules
//!
//! | module | what |
//! |---|---|
//! | [`cob`] | node ids, COB-IDs of the predefined connection set, [`cob::classify`] |
//! | [`nmt`] | NMT commands/states, [`nmt::NmtSlave`] with boot-up |
//! | [`sync`] | [`sync::SyncProducer`] (period, counter), [`sync::SyncConsumer`] |
//! | [`heartbeat`] | producer (0x1017), consumer for N nodes (0x1016) |
//! | [`emcy`] | EMCY codes, error register, message codec, inhibit-time producer |
//! | [`od`] | object dictionary: static descriptors + fixed value store, EDS iteration |
//! | [`sdo`] | SDO server and client, expedited and segmented |
//! | [`pdo`] | PDO parameters, mapping rules, packing, descriptor builders |
//! | [`cia402`] | drive state machine, statusword, modes of operation |
//! | [`slave`] | [`slave::SlaveNode`]: everything a drive runs, over one OD |
//! | [`master`] | [`master::Master`]: NMT, SYNC, heartbeat/EMCY consumer, SDO clients, write plans |
//!
//! Wire formats follow CiA 301 exactly (COB-IDs of the predefined connection set in
//! [`cob`], SDO aborts in [`AbortCode`], EMCY in [`emcy`], NMT in [`nmt`]).
#![no_std]
#![cfg_attr(not(test), deny(clippy::unwrap_used))]

pub mod abort;
pub mod cia402;
pub mod cob;
pub mod emcy;
pub mod frame;
pub mod heartbeat;
pub mod master;
pub mod nmt;
pub mod od;
pub mod pdo;
pub mod queue;
pub mod sdo;
pub mod slave;
pub mod sync;
pub mod timer;

pub use abort::AbortCode;
pub use cob::NodeId;
pub use frame::CanMsg;
pub use tether_hal::Instant;
