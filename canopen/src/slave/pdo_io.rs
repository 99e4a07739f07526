//! The PDO side of [`SlaveNode`]: SYNC processing, RPDO reception, TPDO triggers and
//! their inhibit and event timers.

use tether_hal::time::Duration;
use tether_hal::Instant;

use crate::cob::PdoNum;
use crate::emcy::EmcyCode;
use crate::frame::CanMsg;
use crate::pdo::{self, PdoConfig, TransmissionType};

use super::{Event, SlaveNode, Timer};

impl<const N: usize, const B: usize> SlaveNode<N, B> {
    /// Application event for TPDO `n`: an event-driven TPDO (254/255) goes now or when its
    /// inhibit time ends; a synchronous acyclic one (type 0) goes at the next SYNC.
    pub fn trigger_tpdo(&mut self, now: Instant, n: PdoNum) {
        let Some(cfg) = self.tx_cfg[n.index()] else {
            return;
        };
        if !self.nmt.state().allows_pdo() || !cfg.active() {
            return;
        }
        if cfg.ttype == TransmissionType::SyncAcyclic {
            self.tx[n.index()].pending = true;
        } else if cfg.ttype.is_event() {
            self.send_event_tpdo(now, &cfg);
        }
    }

    pub(super) fn send_event_tpdo(&mut self, now: Instant, cfg: &PdoConfig) {
        let i = cfg.num.index();
        if let Some(until) = self.tx[i].inhibit_until.filter(|&t| now < t) {
            self.tx[i].pending = true;
            self.timers.set(Timer::TpdoInhibit(cfg.num).index(), until);
            return;
        }
        self.send_tpdo(cfg);
        self.tx[i].pending = false;
        if cfg.inhibit_100us > 0 {
            let d = Duration::from_micros(100 * u64::from(cfg.inhibit_100us));
            self.tx[i].inhibit_until = Some(now + d);
        }
        self.arm_event_timer(now, cfg);
    }

    pub(super) fn arm_event_timer(&mut self, now: Instant, cfg: &PdoConfig) {
        let t = Timer::TpdoEvent(cfg.num).index();
        if cfg.ttype.is_event() && cfg.event_ms > 0 {
            self.timers
                .set(t, now + Duration::from_millis(cfg.event_ms.into()));
        } else {
            self.timers.stop(t);
        }
    }

    fn send_tpdo(&mut self, cfg: &PdoConfig) {
        // A mapping the application broke by direct OD writes sends nothing.
        let at = &self.tx_at[cfg.num.index()];
        if let Ok((data, len)) = pdo::pack_located(&self.od, cfg, at) {
            self.out.push(CanMsg::from_parts(cfg.cob_id, data, len));
        }
    }

    pub(super) fn on_sync(&mut self) {
        for n in PdoNum::ALL {
            let i = n.index();
            if let (Some(cfg), Some(m)) = (self.rx_cfg[i], self.rx_latch[i].take()) {
                self.apply_rpdo(&cfg, &m);
            }
        }
        for n in PdoNum::ALL {
            let i = n.index();
            let Some(cfg) = self.tx_cfg[i].filter(|c| c.active()) else {
                continue;
            };
            let due = match cfg.ttype {
                TransmissionType::SyncEvery(k) => {
                    self.tx[i].sync_count += 1;
                    if self.tx[i].sync_count >= k {
                        self.tx[i].sync_count = 0;
                        true
                    } else {
                        false
                    }
                }
                TransmissionType::SyncAcyclic => core::mem::take(&mut self.tx[i].pending),
                _ => false,
            };
            if due {
                self.send_tpdo(&cfg);
            }
        }
    }

    /// Whether some RPDO of this node has the message's COB-ID.
    pub(super) fn on_rpdo(&mut self, m: &CanMsg) -> bool {
        let mut mine = false;
        for n in PdoNum::ALL {
            let i = n.index();
            let Some(cfg) = self.rx_cfg[i].filter(|c| c.active() && c.cob_id == m.id()) else {
                continue;
            };
            mine = true;
            if cfg.ttype.is_synchronous() {
                if m.len() < cfg.len_bytes() {
                    self.rpdo_length_error(n);
                } else {
                    self.rx_latch[i] = Some(*m);
                }
            } else {
                self.apply_rpdo(&cfg, m);
            }
        }
        mine
    }

    fn apply_rpdo(&mut self, cfg: &PdoConfig, m: &CanMsg) {
        let at = &self.rx_at[cfg.num.index()];
        match pdo::unpack_located(&mut self.od, cfg, at, m.data()) {
            Ok(()) => {
                self.events.push(Event::RpdoApplied { pdo: cfg.num });
            }
            Err(pdo::PdoError::TooShort { .. }) => self.rpdo_length_error(cfg.num),
            Err(_) => {}
        }
    }

    fn rpdo_length_error(&mut self, n: PdoNum) {
        self.events.push(Event::RpdoLengthError { pdo: n });
        let code = EmcyCode::PdoLengthError as u16;
        self.error_register = self.error_register.union(crate::emcy::class_bits(code));
        self.queue_emcy(code, [n.get(), 0, 0, 0, 0]);
    }
}
