//! The one error type of every CAN transport. Messages say what to do next.

use std::io;

use socketcan::CanError;
use tether_hal::Instant;

/// What can go wrong on a CAN transport.
///
/// Two families: *transient* errors ([`BusError::is_transient`]) leave the bus usable, so
/// a receive loop logs them and keeps going (a bus-error frame, a full transmit queue);
/// all others mean the transport cannot work as configured.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BusError {
    /// The named interface is not there (or is not a CAN interface).
    #[error(
        "CAN interface `{interface}` does not exist or is not a CAN interface ({source}); \
         create a virtual one with `sudo ip link add dev {interface} type vcan && \
         sudo ip link set up {interface}`, or run under tests/vcan/run.sh"
    )]
    NoSuchInterface {
        /// Interface name as given.
        interface: String,
        /// The operating system's answer.
        source: io::Error,
    },

    /// The running kernel has no SocketCAN (AF_CAN / CAN_RAW) support.
    #[error(
        "this kernel has no SocketCAN support (opening `{interface}`: {source}); load it with \
         `sudo modprobe can-raw vcan`, or run under tests/vcan/run.sh, which boots a VM that has it"
    )]
    NoKernelCan {
        /// Interface name as given.
        interface: String,
        /// The operating system's answer.
        source: io::Error,
    },

    /// The interface exists but is administratively down.
    #[error(
        "CAN interface `{interface}` is down; bring it up with `sudo ip link set up {interface}`"
    )]
    InterfaceDown {
        /// Interface name.
        interface: String,
    },

    /// A CAN FD frame was offered to a classic-only bus.
    #[error(
        "`{bus}` carries classic CAN only but a CAN FD frame was sent; send classic frames, or \
         enable FD on the bus (for vcan: `sudo ip link set {bus} mtu 72`)"
    )]
    FdNotSupported {
        /// Bus or interface name.
        bus: String,
    },

    /// The transmit queue is full (SocketCAN's `ENOBUFS`, or a would-block on `try_send`).
    #[error(
        "transmit queue of `{bus}` is full; slow down or retry later (for SocketCAN, raise the \
         queue with `sudo ip link set {bus} txqueuelen 1000`)"
    )]
    TxQueueFull {
        /// Bus or interface name.
        bus: String,
    },

    /// Error frames are reported by controllers; an application cannot send one.
    #[error(
        "an error frame cannot be sent on `{bus}`; to simulate a bus error on the in-process \
         bus use `VirtualBus::inject_error`"
    )]
    ErrorFrameNotSendable {
        /// Bus or interface name.
        bus: String,
    },

    /// The controller (or the simulated bus) reported a bus error. Transient: keep receiving.
    #[error(
        "bus error on `{bus}` at {timestamp}: {error}; the bus stays open, keep receiving \
         (a bus-off controller needs a restart, e.g. `sudo ip link set {bus} type can restart-ms 100`)"
    )]
    ErrorFrame {
        /// Bus or interface name.
        bus: String,
        /// The decoded error frame.
        error: CanError,
        /// When it was received, on the transport's clock.
        timestamp: Instant,
    },

    /// A transport was opened outside a tokio runtime with I/O enabled.
    #[error(
        "opening `{interface}` needs a tokio runtime with I/O enabled; call it from inside \
         `#[tokio::main]` or a runtime built with `enable_io()`"
    )]
    NoRuntime {
        /// Interface name.
        interface: String,
    },

    /// A UDP multicast bus found no route to its group: joining it or sending to it failed
    /// (`ENODEV`, `ENETUNREACH`).
    #[error(
        "no multicast route for group {group} on `{bus}` ({source}); on one machine route \
         multicast over loopback with `sudo ip link set lo multicast on && sudo ip route add \
         224.0.0.0/4 dev lo` (tests do that in a network namespace of their own), or name the \
         interface that reaches the other machines: `udp-multicast:GROUP:PORT@eth0`, \
         `interface = \"eth0\"` in a configuration"
    )]
    NoMulticastRoute {
        /// The bus (`udp-multicast:239.74.163.2:43113`).
        bus: String,
        /// The multicast group.
        group: std::net::IpAddr,
        /// The operating system's answer.
        source: io::Error,
    },

    /// A UDP multicast bus could not join its group (or bind its port) for a reason other
    /// than a missing route.
    #[error("cannot join multicast group {group} on `{bus}` ({source}); {hint}")]
    GroupNotJoinable {
        /// The bus.
        bus: String,
        /// The multicast group.
        group: std::net::IpAddr,
        /// What to do about it.
        hint: String,
        /// The operating system's answer.
        source: io::Error,
    },

    /// Any other operating-system error.
    #[error("I/O error on CAN interface `{interface}` while {action}: {source}")]
    Io {
        /// Interface name.
        interface: String,
        /// What the transport was doing.
        action: &'static str,
        /// The operating system's answer.
        source: io::Error,
    },
}

impl BusError {
    /// True when the bus is still usable after this error (log it, keep going).
    pub fn is_transient(&self) -> bool {
        matches!(
            self,
            BusError::ErrorFrame { .. } | BusError::TxQueueFull { .. }
        )
    }
}

impl embedded_can::Error for BusError {
    fn kind(&self) -> embedded_can::ErrorKind {
        match self {
            BusError::ErrorFrame { error, .. } => error.kind(),
            BusError::TxQueueFull { .. } => embedded_can::ErrorKind::Overrun,
            _ => embedded_can::ErrorKind::Other,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_interface_message_says_how_to_create_vcan() {
        let e = BusError::NoSuchInterface {
            interface: "vcan7".into(),
            source: io::Error::from_raw_os_error(libc::ENODEV),
        };
        let m = e.to_string();
        assert!(m.contains("`vcan7`"), "{m}");
        assert!(
            m.contains("sudo ip link add dev vcan7 type vcan && sudo ip link set up vcan7"),
            "{m}"
        );
        assert!(m.contains("tests/vcan/run.sh"), "{m}");
        assert!(!e.is_transient());
    }

    #[test]
    fn transient_errors_are_the_ones_a_loop_survives() {
        let full = BusError::TxQueueFull { bus: "can0".into() };
        assert!(full.is_transient());
        assert_eq!(
            embedded_can::Error::kind(&full),
            embedded_can::ErrorKind::Overrun
        );
        let fd = BusError::FdNotSupported { bus: "can0".into() };
        assert!(!fd.is_transient());
    }
}
