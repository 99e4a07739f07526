//! COB-IDs of the CiA 301 predefined connection set and the classification of a received
//! 11-bit id into the service it belongs to.
//!
//! | function            | COB-ID          |
//! |---------------------|-----------------|
//! | NMT                 | 0x000           |
//! | SYNC                | 0x080           |
//! | EMCY                | 0x080 + node    |
//! | TIME                | 0x100           |
//! | TPDO1..4            | 0x180/0x280/0x380/0x480 + node |
//! | RPDO1..4            | 0x200/0x300/0x400/0x500 + node |
//! | SDO server → client | 0x580 + node    |
//! | SDO client → server | 0x600 + node    |
//! | heartbeat / boot-up | 0x700 + node    |

use core::fmt;

/// COB-ID of NMT commands.
pub const NMT: u16 = 0x000;
/// COB-ID of SYNC.
pub const SYNC: u16 = 0x080;
/// COB-ID of the TIME stamp object.
pub const TIME: u16 = 0x100;

/// A CANopen node id, 1..=127.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Debug)]
pub struct NodeId(u8);

impl NodeId {
    /// `Some` for 1..=127.
    pub const fn new(raw: u8) -> Option<NodeId> {
        if raw >= 1 && raw <= 127 {
            Some(NodeId(raw))
        } else {
            None
        }
    }

    /// The raw id.
    pub const fn raw(self) -> u8 {
        self.0
    }
}

/// A node id outside 1..=127.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub struct InvalidNodeId(pub u8);

impl fmt::Display for InvalidNodeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "node id {} is outside 1..=127", self.0)
    }
}

impl core::error::Error for InvalidNodeId {}

impl TryFrom<u8> for NodeId {
    type Error = InvalidNodeId;
    fn try_from(raw: u8) -> Result<Self, Self::Error> {
        NodeId::new(raw).ok_or(InvalidNodeId(raw))
    }
}

impl fmt::Display for NodeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// PDO number 1..=4 (the predefined connection set's four PDOs per direction).
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Debug)]
pub struct PdoNum(u8);

impl PdoNum {
    /// PDO 1.
    pub const P1: PdoNum = PdoNum(1);
    /// PDO 2.
    pub const P2: PdoNum = PdoNum(2);
    /// PDO 3.
    pub const P3: PdoNum = PdoNum(3);
    /// PDO 4.
    pub const P4: PdoNum = PdoNum(4);
    /// All four, in order.
    pub const ALL: [PdoNum; 4] = [PdoNum(1), PdoNum(2), PdoNum(3), PdoNum(4)];

    /// `Some` for 1..=4.
    pub const fn new(n: u8) -> Option<PdoNum> {
        if n >= 1 && n <= 4 {
            Some(PdoNum(n))
        } else {
            None
        }
    }

    /// 1..=4.
    pub const fn get(self) -> u8 {
        self.0
    }

    /// 0..=3, for indexing tables.
    pub const fn index(self) -> usize {
        (self.0 - 1) as usize
    }
}

/// EMCY COB-ID of `node`.
pub const fn emcy(node: NodeId) -> u16 {
    0x080 + node.0 as u16
}

/// Default COB-ID of TPDO `n` (device → master) of `node`.
pub const fn tpdo(n: PdoNum, node: NodeId) -> u16 {
    0x080 + 0x100 * n.0 as u16 + node.0 as u16
}

/// Default COB-ID of RPDO `n` (master → device) of `node`.
pub const fn rpdo(n: PdoNum, node: NodeId) -> u16 {
    0x100 + 0x100 * n.0 as u16 + node.0 as u16
}

/// COB-ID of SDO responses from the server on `node` (server → client).
pub const fn sdo_tx(node: NodeId) -> u16 {
    0x580 + node.0 as u16
}

/// COB-ID of SDO requests to the server on `node` (client → server).
pub const fn sdo_rx(node: NodeId) -> u16 {
    0x600 + node.0 as u16
}

/// COB-ID of heartbeat and boot-up messages of `node`.
pub const fn heartbeat(node: NodeId) -> u16 {
    0x700 + node.0 as u16
}

/// What a received COB-ID is, by the predefined connection set.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Function {
    /// NMT command (0x000).
    Nmt,
    /// SYNC (0x080).
    Sync,
    /// TIME stamp (0x100).
    Time,
    /// Emergency from `node`.
    Emcy(NodeId),
    /// Transmit PDO `n` of `node`.
    Tpdo(PdoNum, NodeId),
    /// Receive PDO `n` of `node`.
    Rpdo(PdoNum, NodeId),
    /// SDO response from the server on `node`.
    SdoTx(NodeId),
    /// SDO request to the server on `node`.
    SdoRx(NodeId),
    /// Heartbeat or boot-up of `node`.
    Heartbeat(NodeId),
    /// Not in the predefined connection set (LSS, reserved, or a remapped PDO).
    Other(u16),
}

/// Classify an 11-bit id by the predefined connection set. PDOs moved to other COB-IDs
/// through 0x1400/0x1800 are `Other`; the PDO layer matches those against its own table.
pub const fn classify(id: u16) -> Function {
    let base = id & 0x780;
    let node = NodeId::new((id & 0x7F) as u8);
    match (base, node) {
        (0x000, None) if id == NMT => Function::Nmt,
        (0x080, None) => Function::Sync,
        (0x080, Some(n)) => Function::Emcy(n),
        (0x100, None) => Function::Time,
        (0x180, Some(n)) => Function::Tpdo(PdoNum(1), n),
        (0x200, Some(n)) => Function::Rpdo(PdoNum(1), n),
        (0x280, Some(n)) => Function::Tpdo(PdoNum(2), n),
        (0x300, Some(n)) => Function::Rpdo(PdoNum(2), n),
        (0x380, Some(n)) => Function::Tpdo(PdoNum(3), n),
        (0x400, Some(n)) => Function::Rpdo(PdoNum(3), n),
        (0x480, Some(n)) => Function::Tpdo(PdoNum(4), n),
        (0x500, Some(n)) => Function::Rpdo(PdoNum(4), n),
        (0x580, Some(n)) => Function::SdoTx(n),
        (0x600, Some(n)) => Function::SdoRx(n),
        (0x700, Some(n)) => Function::Heartbeat(n),
        _ => Function::Other(id),
    }
}

/// CiA 301 §7.3.5 restricted CAN-IDs: no PDO, EMCY or SYNC may be configured onto these.
pub const fn is_restricted(id: u16) -> bool {
    matches!(id,
        0x000..=0x07F | 0x101..=0x180 | 0x581..=0x5FF | 0x601..=0x67F
        | 0x6E0..=0x6FF | 0x701..=0x77F | 0x780..=0x7FF)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn n(raw: u8) -> NodeId {
        NodeId::new(raw).unwrap()
    }

    #[test]
    fn node_ids_are_1_to_127() {
        assert!(NodeId::new(0).is_none());
        assert!(NodeId::new(128).is_none());
        assert_eq!(NodeId::try_from(127).unwrap().raw(), 127);
        assert_eq!(NodeId::try_from(0), Err(InvalidNodeId(0)));
    }

    #[test]
    fn default_cob_ids_match_design() {
        let id = n(5);
        assert_eq!(emcy(id), 0x085);
        let t: [u16; 4] = PdoNum::ALL.map(|p| tpdo(p, id));
        let r: [u16; 4] = PdoNum::ALL.map(|p| rpdo(p, id));
        assert_eq!(t, [0x185, 0x285, 0x385, 0x485]);
        assert_eq!(r, [0x205, 0x305, 0x405, 0x505]);
        assert_eq!(sdo_tx(id), 0x585);
        assert_eq!(sdo_rx(id), 0x605);
        assert_eq!(heartbeat(id), 0x705);
    }

    #[test]
    fn classify_inverts_every_constructor_for_every_node() {
        for raw in 1..=127 {
            let id = n(raw);
            assert_eq!(classify(emcy(id)), Function::Emcy(id));
            for p in PdoNum::ALL {
                assert_eq!(classify(tpdo(p, id)), Function::Tpdo(p, id));
                assert_eq!(classify(rpdo(p, id)), Function::Rpdo(p, id));
            }
            assert_eq!(classify(sdo_tx(id)), Function::SdoTx(id));
            assert_eq!(classify(sdo_rx(id)), Function::SdoRx(id));
            assert_eq!(classify(heartbeat(id)), Function::Heartbeat(id));
        }
        assert_eq!(classify(NMT), Function::Nmt);
        assert_eq!(classify(SYNC), Function::Sync);
        assert_eq!(classify(TIME), Function::Time);
        assert_eq!(classify(0x001), Function::Other(0x001));
        assert_eq!(classify(0x180), Function::Other(0x180));
        assert_eq!(classify(0x7E5), Function::Other(0x7E5)); // LSS
    }

    #[test]
    fn restricted_ids_cover_the_fixed_services() {
        assert!(is_restricted(0x000));
        assert!(is_restricted(0x701));
        assert!(is_restricted(0x605));
        assert!(!is_restricted(0x181));
        assert!(
            !is_restricted(0x080),
            "SYNC itself is configurable via 0x1005"
        );
        assert!(!is_restricted(0x201));
    }
}
