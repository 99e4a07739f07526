//! The SDO transfers of a bring-up step: one in flight per node, all nodes at once, each
//! with a timeout on tokio's clock, a timed-out one sent again up to `sdo_retries` times.

use tether_canopen::abort::AbortCode;
use tether_canopen::sdo::{ObjectAddr, SdoData, SdoFailure};
use tether_canopen::CanMsg;
use tokio::time::Instant as TokioInstant;

use super::{Op, Session};
use crate::bus::CanBus;
use crate::cia402::core::SdoTicket;
use crate::cia402::error::{BringUpError, RigError, Step};

/// One SDO transfer of a step in flight.
#[derive(Clone, Copy, Debug)]
struct InFlight {
    ticket: SdoTicket,
    /// When bring-up stops waiting for its answer (tokio's clock).
    deadline: TokioInstant,
    op: Op,
    /// How many times it was sent again after a timeout.
    retries: u8,
}

impl<B: CanBus> Session<'_, B> {
    /// Send `op` to the drive of `axis`; the transfer's ticket.
    fn start_op(&mut self, axis: usize, step: Step, op: Op) -> Result<SdoTicket, BringUpError> {
        let now = self.rig.protocol_now();
        let (addr, started) = match op {
            Op::Read(a) => (a, self.rig.core.start_sdo_read(now, axis, a)),
            Op::Write(a, v, len) => {
                let bytes = v.to_le_bytes();
                let len = usize::from(len.clamp(1, 4));
                (
                    a,
                    self.rig.core.start_sdo_write(now, axis, a, &bytes[..len]),
                )
            }
        };
        started.map_err(|e| self.sdo_start_error(axis, step, addr, e))
    }

    /// Give up the transfer `ticket` of `axis` that bring-up timed out, so the same request
    /// can go again. The master's SDO client times out on protocol time, which does not move
    /// during a lock-step bring-up, so it may still wait: the session tells the drive, as
    /// CiA 301 has a client do on a timeout (abort 0x05040000), and ends the client's
    /// transfer with the same abort fed back as its answer; that outcome is dropped.
    fn abandon(&mut self, axis: usize, ticket: SdoTicket, addr: ObjectAddr) {
        let node = u16::from(self.node(axis));
        let mut d = [0u8; 8];
        d[0] = 0x80; // abort transfer
        d[1..3].copy_from_slice(&addr.index.to_le_bytes());
        d[3] = addr.sub;
        d[4..].copy_from_slice(&(AbortCode::Timeout as u32).to_le_bytes());
        let now = self.rig.protocol_now();
        if let Some(to_drive) = CanMsg::new(0x600 + node, &d) {
            self.rig.core.master_mut().send(to_drive);
        }
        if let Some(back) = CanMsg::new(0x580 + node, &d) {
            self.rig.core.handle_frame(now, &back);
        }
        let _ = self.rig.core.take_sdo_done(ticket);
    }

    /// Run each axis' ops in order, all axes at once; the results of the reads.
    ///
    /// A transfer that times out is sent again, up to `sdo_retries` times, counted in the
    /// rig's [`crate::cia402::TimingStats::sdo_retries`]. That is safe because every op here is an
    /// upload or an expedited download of one value: reading again changes nothing, and
    /// writing the same value again leaves the drive as one write would, whether the lost
    /// frame was the request (never applied) or the answer (applied once, now again). An
    /// abort is the drive's answer and is never retried.
    pub(super) async fn run(
        &mut self,
        step: Step,
        ops: Vec<Vec<Op>>,
    ) -> Result<Vec<Vec<SdoData>>, BringUpError> {
        let n = ops.len();
        let timeout = self.rig.config().sdo_timeout();
        let max_retries = self.rig.config().sdo_retries;
        let mut next = vec![0usize; n];
        let mut inflight: Vec<Option<InFlight>> = vec![None; n];
        let mut reads: Vec<Vec<SdoData>> = vec![Vec::new(); n];
        loop {
            for i in 0..n {
                if inflight[i].is_some() || next[i] >= ops[i].len() {
                    continue;
                }
                let op = ops[i][next[i]];
                next[i] += 1;
                let ticket = self.start_op(i, step, op)?;
                inflight[i] = Some(InFlight {
                    ticket,
                    deadline: self.rig.wait_clock() + timeout,
                    op,
                    retries: 0,
                });
            }
            let Some(until) = inflight.iter().flatten().map(|f| f.deadline).min() else {
                return Ok(reads);
            };
            let got = self.pump(step, until).await?;
            for i in 0..n {
                let Some(f) = inflight[i] else {
                    continue;
                };
                // Whether the master's client is still open after a timeout.
                let still_open = match self.rig.core.take_sdo_done(f.ticket) {
                    Some(done) => match done.result {
                        Ok(d) => {
                            if matches!(f.op, Op::Read(_)) {
                                reads[i].push(d);
                            }
                            inflight[i] = None;
                            continue;
                        }
                        // Real time: the client timed out by itself and told the drive.
                        Err(SdoFailure::Timeout) => false,
                        Err(failure) => {
                            self.failed = Some((i, f.op));
                            return Err(self.sdo_error(i, step, f.op.addr(), failure, f.retries));
                        }
                    },
                    None if !got && self.rig.wait_clock() >= f.deadline => true,
                    None => continue,
                };
                if f.retries >= max_retries {
                    self.failed = Some((i, f.op));
                    return Err(self.sdo_error(
                        i,
                        step,
                        f.op.addr(),
                        SdoFailure::Timeout,
                        f.retries,
                    ));
                }
                if still_open {
                    self.abandon(i, f.ticket, f.op.addr());
                }
                tracing::debug!(
                    node = self.node(i),
                    object = %f.op.addr(),
                    retry = f.retries + 1,
                    "SDO timed out: sent again"
                );
                let stats = self.rig.stats_mut();
                stats.sdo_retries += 1;
                if let Some(c) = stats.sdo_retries_per_axis.get_mut(i) {
                    *c += 1;
                }
                let ticket = self.start_op(i, step, f.op)?;
                inflight[i] = Some(InFlight {
                    ticket,
                    deadline: self.rig.wait_clock() + timeout,
                    retries: f.retries + 1,
                    ..f
                });
            }
        }
    }

    fn sdo_error(
        &self,
        axis: usize,
        step: Step,
        addr: ObjectAddr,
        failure: SdoFailure,
        retries: u8,
    ) -> BringUpError {
        BringUpError::Sdo {
            bus: self.bus(),
            node: self.node(axis),
            step,
            addr,
            failure,
            retries,
        }
    }

    fn sdo_start_error(
        &self,
        axis: usize,
        step: Step,
        addr: ObjectAddr,
        e: RigError,
    ) -> BringUpError {
        self.mismatch(
            axis,
            step,
            format!("an idle SDO client for {addr}"),
            e.to_string(),
        )
    }
}
