//! The slave's SDO backend: the object dictionary plus the CiA 301 rules of the
//! communication objects it runs (PDOs, heartbeat consumer, SYNC/EMCY COB-IDs).

use crate::abort::AbortCode;
use crate::heartbeat::{HeartbeatConsumer, HeartbeatError};
use crate::nmt::NmtState;
use crate::od::{ObjectDictionary, Value};
use crate::pdo;
use crate::sdo::{begin_download_checks, ObjectAddr, SdoBackend};

use super::HB_CONSUMER_SLOTS;

pub(super) struct Backend<'a, const N: usize, const B: usize> {
    pub od: &'a mut ObjectDictionary<N, B>,
    pub state: NmtState,
    pub hb: &'a HeartbeatConsumer<HB_CONSUMER_SLOTS>,
    /// The object a completed download changed, for the node's side effects.
    pub written: Option<ObjectAddr>,
}

fn restricted(cob_id: u32) -> bool {
    crate::cob::is_restricted((cob_id & 0x7FF) as u16)
}

/// Rules for communication objects other than PDOs.
fn check_comm(
    hb: &HeartbeatConsumer<HB_CONSUMER_SLOTS>,
    index: u16,
    sub: u8,
    value: Value,
) -> Result<(), AbortCode> {
    match (index, sub, value) {
        (0x1016, 1.., Value::U32(raw)) => {
            hb.check_raw(usize::from(sub - 1), raw)
                .map_err(|e| match e {
                    HeartbeatError::DuplicateNode(_) => AbortCode::ParameterIncompatible,
                    HeartbeatError::BadNode(_) => AbortCode::InvalidValue,
                    HeartbeatError::NoSuchSlot(_) => AbortCode::NoSuchSubIndex,
                })
        }
        // SYNC COB-ID: this node only consumes (bit 30 "generate" refused), 11-bit ids, and
        // none CiA 301 restricts (on 0x600 + node a short SDO request would be a SYNC).
        (0x1005, 0, Value::U32(raw)) if raw & 0x7FFF_F800 != 0 || restricted(raw) => {
            Err(AbortCode::InvalidValue)
        }
        // EMCY COB-ID: 11-bit ids, bit 31 disables; a valid one not restricted (on
        // 0x580 + node an EMCY would pass for an SDO response).
        (0x1014, 0, Value::U32(raw))
            if raw & 0x7FFF_F800 != 0 || (raw & pdo::COB_INVALID == 0 && restricted(raw)) =>
        {
            Err(AbortCode::InvalidValue)
        }
        _ => Ok(()),
    }
}

/// The node answers no remote frames (CiA 301 makes RTR optional and CiA advises against
/// it; CAN FD has none), so bit 30 of a TPDO COB-ID ("no RTR allowed") is read-only 1: a
/// write with it clear is stored with it set, the way devices with read-only COB-ID bits
/// ignore them. Every other value is stored as written.
fn keep_no_rtr(index: u16, sub: u8, v: Value) -> Value {
    match (pdo::PdoObject::of(index), sub, v) {
        (Some(pdo::PdoObject::Comm(pdo::Direction::Tx, _)), 1, Value::U32(raw)) => {
            Value::U32(raw | pdo::COB_NO_RTR)
        }
        _ => v,
    }
}

impl<const N: usize, const B: usize> SdoBackend for Backend<'_, N, B> {
    fn upload(&mut self, addr: ObjectAddr, out: &mut [u8]) -> Result<usize, AbortCode> {
        self.od.sdo_read(addr.index, addr.sub, out)
    }

    fn begin_download(&mut self, addr: ObjectAddr, size: Option<usize>) -> Result<(), AbortCode> {
        begin_download_checks(self.od, addr, size)
    }

    fn download(&mut self, addr: ObjectAddr, data: &[u8]) -> Result<(), AbortCode> {
        let (index, sub) = (addr.index, addr.sub);
        match self.od.check_sdo_write(index, sub, data)? {
            Some(v) => {
                pdo::check_write(self.od, self.state, index, sub, v)?;
                check_comm(self.hb, index, sub, v)?;
                self.od.set(index, sub, keep_no_rtr(index, sub, v))?;
            }
            None => self.od.set_bytes(index, sub, data)?,
        }
        self.written = Some(addr);
        Ok(())
    }

    fn size(&self, addr: ObjectAddr) -> Option<usize> {
        self.od.desc(addr.index, addr.sub).ok()?.data_type.size()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tpdo_cob_ids_keep_no_rtr_and_nothing_else_changes() {
        use pdo::{COB_INVALID, COB_NO_RTR};
        for index in [0x1800, 0x1801, 0x1802, 0x1803] {
            for raw in [0x183, COB_INVALID | 0x183, COB_NO_RTR | 0x183] {
                assert_eq!(
                    keep_no_rtr(index, 1, Value::U32(raw)),
                    Value::U32(raw | COB_NO_RTR),
                    "0x{index:04X} 0x{raw:08X}"
                );
            }
        }
        // RPDOs (bit 30 reserved there), other sub-indices and objects: as written.
        assert_eq!(keep_no_rtr(0x1400, 1, Value::U32(0x203)), Value::U32(0x203));
        assert_eq!(keep_no_rtr(0x1800, 2, Value::U8(1)), Value::U8(1));
        assert_eq!(keep_no_rtr(0x1A00, 1, Value::U32(0x183)), Value::U32(0x183));
        assert_eq!(keep_no_rtr(0x1014, 0, Value::U32(0x83)), Value::U32(0x83));
    }

    #[test]
    fn sync_and_emcy_cob_ids_refuse_restricted_ids() {
        // Found with fuzz/sdo_server (fuzz/regressions/sdo_server-*-cob-*): SYNC moved
        // to 0x603 swallowed short SDO requests; EMCY moved to 0x583 posed as responses.
        let hb = HeartbeatConsumer::new();
        let check = |index, raw| check_comm(&hb, index, 0, Value::U32(raw));
        assert_eq!(check(0x1005, 0x603), Err(AbortCode::InvalidValue));
        assert_eq!(check(0x1005, 0x000), Err(AbortCode::InvalidValue));
        assert_eq!(check(0x1005, 0x4000_0080), Err(AbortCode::InvalidValue));
        assert_eq!(check(0x1005, 0x080), Ok(()));
        assert_eq!(check(0x1005, 0x8000_0081), Ok(()), "bit 31 is don't-care");
        assert_eq!(check(0x1014, 0x583), Err(AbortCode::InvalidValue));
        assert_eq!(check(0x1014, 0x703), Err(AbortCode::InvalidValue));
        assert_eq!(check(0x1014, 0x083), Ok(()));
        assert_eq!(
            check(0x1014, 0x8000_0583),
            Ok(()),
            "a disabled EMCY may keep any id"
        );
    }
}
