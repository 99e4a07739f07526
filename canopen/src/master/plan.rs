//! Sequences of SDO writes, e.g. the CiA 301 procedure that maps a node's PDO.

use core::fmt;

use crate::cob::PdoNum;
use crate::pdo::{Direction, MapEntry, COB_INVALID, MAX_ENTRIES};
use crate::sdo::ObjectAddr;

/// Longest sequence a [`WritePlan`] holds (a full PDO remap takes 4 + 8 + 1 = 13).
pub const PLAN_CAPACITY: usize = 24;

/// One SDO write of a value of 1–4 bytes.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub struct PlannedWrite {
    /// Where.
    pub addr: ObjectAddr,
    /// The value, little-endian in the low `len` bytes.
    pub value: u32,
    /// Size in bytes (1, 2 or 4).
    pub len: u8,
}

impl PlannedWrite {
    /// The bytes to send.
    pub fn bytes(&self) -> ([u8; 4], usize) {
        (self.value.to_le_bytes(), usize::from(self.len.clamp(1, 4)))
    }
}

/// The plan is full.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub struct PlanFull;

impl fmt::Display for PlanFull {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "SDO write plan holds at most {PLAN_CAPACITY} writes")
    }
}

impl core::error::Error for PlanFull {}

/// An ordered list of SDO writes, run by [`super::Master::run_plan`] one at a time; the
/// first failure stops it.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub struct WritePlan {
    writes: [Option<PlannedWrite>; PLAN_CAPACITY],
    len: usize,
}

impl Default for WritePlan {
    fn default() -> Self {
        Self::new()
    }
}

impl WritePlan {
    /// An empty plan.
    pub const fn new() -> Self {
        WritePlan {
            writes: [None; PLAN_CAPACITY],
            len: 0,
        }
    }

    /// Append a write of `len` bytes of `value`.
    pub fn push(&mut self, addr: ObjectAddr, value: u32, len: u8) -> Result<(), PlanFull> {
        let slot = self.writes.get_mut(self.len).ok_or(PlanFull)?;
        *slot = Some(PlannedWrite { addr, value, len });
        self.len += 1;
        Ok(())
    }

    /// Append a u8 write.
    pub fn u8(&mut self, index: u16, sub: u8, v: u8) -> Result<(), PlanFull> {
        self.push(ObjectAddr::new(index, sub), v.into(), 1)
    }

    /// Append a u16 write.
    pub fn u16(&mut self, index: u16, sub: u8, v: u16) -> Result<(), PlanFull> {
        self.push(ObjectAddr::new(index, sub), v.into(), 2)
    }

    /// Append a u32 write.
    pub fn u32(&mut self, index: u16, sub: u8, v: u32) -> Result<(), PlanFull> {
        self.push(ObjectAddr::new(index, sub), v, 4)
    }

    /// Number of writes.
    pub const fn len(&self) -> usize {
        self.len
    }

    /// True when empty.
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Write `k`.
    pub fn get(&self, k: usize) -> Option<PlannedWrite> {
        self.writes.get(k).copied().flatten()
    }

    /// The writes that map PDO `n` of a node (CiA 301 §7.5.2.35): disable it (COB-ID bit
    /// 31), set the transmission type, clear the mapping, write `entries`, set their count,
    /// and re-enable it on `cob_id` if `enable`.
    pub fn map_pdo(
        &mut self,
        dir: Direction,
        n: PdoNum,
        cob_id: u16,
        transmission_type: u8,
        entries: &[MapEntry],
        enable: bool,
    ) -> Result<(), PlanFull> {
        if entries.len() > MAX_ENTRIES {
            return Err(PlanFull);
        }
        let (ci, mi) = (dir.comm_index(n), dir.map_index(n));
        let cob = u32::from(cob_id & 0x7FF);
        self.u32(ci, 1, COB_INVALID | cob)?;
        self.u8(ci, 2, transmission_type)?;
        self.u8(mi, 0, 0)?;
        for (k, e) in entries.iter().enumerate() {
            self.u32(mi, k as u8 + 1, e.raw())?;
        }
        self.u8(mi, 0, entries.len() as u8)?;
        if enable {
            self.u32(ci, 1, cob)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_pdo_follows_the_cia_procedure() {
        let mut p = WritePlan::new();
        let e = [MapEntry::new(0x6041, 0, 16), MapEntry::new(0x6064, 0, 32)];
        p.map_pdo(Direction::Tx, PdoNum::P1, 0x181, 1, &e, true)
            .unwrap();
        let got: [(u16, u8, u32); 7] = core::array::from_fn(|k| {
            let w = p.get(k).unwrap();
            (w.addr.index, w.addr.sub, w.value)
        });
        assert_eq!(
            got,
            [
                (0x1800, 1, 0x8000_0181),
                (0x1800, 2, 1),
                (0x1A00, 0, 0),
                (0x1A00, 1, 0x6041_0010),
                (0x1A00, 2, 0x6064_0020),
                (0x1A00, 0, 2),
                (0x1800, 1, 0x181),
            ]
        );
        assert_eq!(p.len(), 7);
        assert_eq!(p.get(7), None);
    }

    #[test]
    fn plan_capacity_is_enforced() {
        let mut p = WritePlan::new();
        for k in 0..PLAN_CAPACITY {
            p.u8(0x2000, k as u8, 0).unwrap();
        }
        assert_eq!(p.u8(0x2000, 0, 0), Err(PlanFull));
    }
}
