//! A bus named on a command line: a SocketCAN interface or a UDP multicast group, one
//! string for both ([`BusSpec::parse`]), opened as an [`AnyBus`](crate::AnyBus).
//!
//! ```text
//! vcan0, can_leader                         SocketCAN interface
//! udp-multicast                             python-can's IPv4 group 239.74.163.2, port 43113
//! udp-multicast:239.74.163.2:43114          a group and port (the port may be left out)
//! udp-multicast:[ff15::7]:43113             IPv6: the address in brackets
//! udp-multicast@eth0, …:43113@eth0          joined on and sent through one interface
//! ```
//!
//! `udp_multicast` (python-can's spelling) is accepted for `udp-multicast`.

use std::fmt;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::str::FromStr;

use crate::udp_multicast::{bus_name, DEFAULT_GROUP_V4, DEFAULT_HOP_LIMIT, DEFAULT_PORT};

/// What the examples say every error should end with.
const FORMS: &str = "a SocketCAN interface (`vcan0`), `udp-multicast`, \
                     `udp-multicast:GROUP[:PORT][@IFACE]` or `udp-multicast:[IPV6][:PORT][@IFACE]`";

/// A UDP multicast bus as named: group, port, and optionally an interface.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct UdpMulticastSpec {
    /// Multicast group and port.
    pub group: SocketAddr,
    /// Interface to join on and send through (`None`: the routing table decides).
    pub interface: Option<String>,
    /// TTL / hop limit of sent datagrams (python-can: 1). Not part of the string form; set
    /// from a configuration file.
    pub hop_limit: u32,
}

impl UdpMulticastSpec {
    /// `group`:`port`, checked to be a multicast group and a port other than 0.
    pub fn new(group: IpAddr, port: u16) -> Result<Self, BusSpecError> {
        if !group.is_multicast() {
            return Err(BusSpecError(format!(
                "{group} is not a multicast group: use one in 224.0.0.0/4 (python-can's \
                 239.74.163.2) or ff00::/8"
            )));
        }
        if port == 0 {
            return Err(BusSpecError(
                "UDP port 0 cannot be shared: use 1–65535 (python-can's default is 43113)".into(),
            ));
        }
        Ok(UdpMulticastSpec {
            group: SocketAddr::new(group, port),
            interface: None,
            hop_limit: DEFAULT_HOP_LIMIT,
        })
    }
}

impl Default for UdpMulticastSpec {
    fn default() -> Self {
        UdpMulticastSpec {
            group: SocketAddr::new(IpAddr::V4(DEFAULT_GROUP_V4), DEFAULT_PORT),
            interface: None,
            hop_limit: DEFAULT_HOP_LIMIT,
        }
    }
}

/// Which transport a name means.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum BusSpec {
    /// A SocketCAN interface.
    SocketCan {
        /// Interface name (`vcan0`, `can_leader`).
        interface: String,
    },
    /// A UDP multicast group, python-can's `udp_multicast`.
    UdpMulticast(UdpMulticastSpec),
}

/// A bus name that names no bus; the message lists the accepted forms.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct BusSpecError(String);

fn bad(s: &str, why: &str) -> BusSpecError {
    BusSpecError(format!("bus `{s}`: {why}; give {FORMS}"))
}

fn valid_interface(s: &str, name: &str) -> Result<(), BusSpecError> {
    if name.is_empty() {
        return Err(bad(s, "empty interface name"));
    }
    // IFNAMSIZ is 16 with the terminating NUL.
    if name.len() > 15 {
        return Err(bad(s, "interface names are at most 15 bytes"));
    }
    if name
        .chars()
        .any(|c| c.is_whitespace() || c == '/' || c == ':' || c == '@')
    {
        return Err(bad(
            s,
            "an interface name has no whitespace, `/`, `:` or `@`",
        ));
    }
    Ok(())
}

fn parse_port(s: &str, p: &str) -> Result<u16, BusSpecError> {
    p.parse::<u16>()
        .map_err(|_| bad(s, &format!("`{p}` is not a UDP port (1–65535)")))
}

impl BusSpec {
    /// Reads a bus name (see the module docs for the forms).
    pub fn parse(s: &str) -> Result<BusSpec, BusSpecError> {
        let t = s.trim();
        let rest = t
            .strip_prefix("udp-multicast")
            .or_else(|| t.strip_prefix("udp_multicast"));
        let Some(rest) = rest else {
            valid_interface(s, t)?;
            return Ok(BusSpec::SocketCan {
                interface: t.to_owned(),
            });
        };
        let (addr, interface) = match rest.rsplit_once('@') {
            Some((a, i)) => {
                valid_interface(s, i)?;
                (a, Some(i.to_owned()))
            }
            None => (rest, None),
        };
        let (group, port) = if addr.is_empty() {
            (IpAddr::V4(DEFAULT_GROUP_V4), DEFAULT_PORT)
        } else if let Some(a) = addr.strip_prefix(':') {
            if let Some(v6) = a.strip_prefix('[') {
                let (ip, after) = v6
                    .split_once(']')
                    .ok_or_else(|| bad(s, "an IPv6 group needs its closing `]`"))?;
                let ip: IpAddr = ip
                    .parse::<std::net::Ipv6Addr>()
                    .map(IpAddr::V6)
                    .map_err(|_| bad(s, &format!("`{ip}` is not an IPv6 address")))?;
                let port = match after {
                    "" => DEFAULT_PORT,
                    p => match p.strip_prefix(':') {
                        Some(p) => parse_port(s, p)?,
                        None => return Err(bad(s, "after `]` comes `:PORT` or nothing")),
                    },
                };
                (ip, port)
            } else if a.matches(':').count() > 1 {
                return Err(bad(
                    s,
                    "an IPv6 group goes in brackets: `udp-multicast:[ff15::1]:43113`",
                ));
            } else {
                let (ip, port) = match a.split_once(':') {
                    Some((ip, p)) => (ip, parse_port(s, p)?),
                    None => (a, DEFAULT_PORT),
                };
                let ip = ip.parse::<Ipv4Addr>().map_err(|_| {
                    bad(
                        s,
                        &format!(
                            "`{ip}` is not an IPv4 address (an IPv6 group goes in brackets: \
                             `udp-multicast:[ff15::1]:43113`)"
                        ),
                    )
                })?;
                (IpAddr::V4(ip), port)
            }
        } else {
            return Err(bad(
                s,
                "`udp-multicast` is followed by `:GROUP`, `@IFACE` or nothing",
            ));
        };
        let mut spec = UdpMulticastSpec::new(group, port).map_err(|e| bad(s, &e.0))?;
        spec.interface = interface;
        Ok(BusSpec::UdpMulticast(spec))
    }
}

impl FromStr for BusSpec {
    type Err = BusSpecError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        BusSpec::parse(s)
    }
}

impl fmt::Display for BusSpec {
    /// The canonical name (parses back to the same spec, hop limit aside).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BusSpec::SocketCan { interface } => f.write_str(interface),
            BusSpec::UdpMulticast(u) => f.write_str(&bus_name(u.group, u.interface.as_deref())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn udp(s: &str) -> UdpMulticastSpec {
        match BusSpec::parse(s).unwrap() {
            BusSpec::UdpMulticast(u) => u,
            other => panic!("{s}: {other:?}"),
        }
    }

    #[test]
    fn interface_names_are_socketcan() {
        assert_eq!(
            BusSpec::parse("vcan0").unwrap(),
            BusSpec::SocketCan {
                interface: "vcan0".into()
            }
        );
        assert_eq!(
            BusSpec::parse("can_leader").unwrap().to_string(),
            "can_leader"
        );
        for bad in ["", "  ", "a b", "x/y", "sixteen-chars-xx", "eth0:1"] {
            let e = BusSpec::parse(bad).unwrap_err().to_string();
            assert!(e.contains("udp-multicast:GROUP"), "{bad}: {e}");
        }
    }

    #[test]
    fn udp_multicast_forms() {
        assert_eq!(udp("udp-multicast"), UdpMulticastSpec::default());
        assert_eq!(udp("udp_multicast"), UdpMulticastSpec::default());
        assert_eq!(
            udp("udp-multicast:239.74.163.2:43114").group,
            "239.74.163.2:43114".parse().unwrap()
        );
        assert_eq!(udp("udp-multicast:239.1.2.3").group.port(), 43113);
        let v6 = udp("udp-multicast:[ff15:7079:7468:6f6e:6465:6d6f:6d63:6173]:43113");
        assert_eq!(
            v6.group.ip(),
            IpAddr::V6(crate::udp_multicast::DEFAULT_GROUP_V6)
        );
        assert_eq!(udp("udp-multicast:[ff02::1]").group.port(), 43113);
        let i = udp("udp-multicast:239.74.163.2:43113@eth0");
        assert_eq!(i.interface.as_deref(), Some("eth0"));
        assert_eq!(udp("udp-multicast@lo").interface.as_deref(), Some("lo"));
        for s in [
            "udp-multicast",
            "udp-multicast:239.74.163.2:43114@lo",
            "udp-multicast:[ff15::1]:9@eth0",
        ] {
            let spec = BusSpec::parse(s).unwrap();
            let canonical = spec.to_string();
            assert_eq!(
                BusSpec::parse(&canonical).unwrap(),
                spec,
                "{s} → {canonical}"
            );
        }
    }

    #[test]
    fn wrong_udp_forms_say_what_is_wrong() {
        let e = |s: &str| BusSpec::parse(s).unwrap_err().to_string();
        assert!(e("udp-multicast:10.0.0.1").contains("not a multicast group"));
        assert!(e("udp-multicast:[::1]").contains("not a multicast group"));
        assert!(e("udp-multicast:239.1.1.1:0").contains("port 0"));
        assert!(e("udp-multicast:239.1.1.1:99999").contains("not a UDP port"));
        assert!(e("udp-multicast:ff15::1").contains("brackets"));
        assert!(e("udp-multicast:[ff15::1").contains("closing"));
        assert!(e("udp-multicast239").contains("followed by"));
        assert!(e("udp-multicast@").contains("empty interface"));
    }
}
