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
        // SYNC COB-ID: this node only consumes (bit 30 "generate" refused), 11-bit ids.
        (0x1005, 0, Value::U32(raw)) if raw & 0x7FFF_F800 != 0 => Err(AbortCode::InvalidValue),
        // EMCY COB-ID: 11-bit ids, bit 31 disables.
        (0x1014, 0, Value::U32(raw)) if raw & 0x7FFF_F800 != 0 => Err(AbortCode::InvalidValue),
        _ => Ok(()),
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
                self.od.set(index, sub, v)?;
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
