//! Drive protection: the faults the firmware detects itself, how each is reported on the
//! bus (EMCY code, manufacturer bytes) and whether the fault reaction may still ramp the
//! motor down (it may not when the current or the encoder cannot be trusted).

use tether_canopen::emcy::EmcyCode;
use tether_hal::Instant;

use super::params::DriveParams;
use crate::control::{Measurement, Stage};

/// A fault the drive detected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fault {
    /// Current above the trip level.
    OverCurrent,
    /// Supply outside its window.
    Supply,
    /// CSP position error above the window for longer than the time-out.
    FollowingError,
    /// The encoder stopped counting while the motor was driven hard.
    Encoder,
    /// A sensor read failed.
    Sensor,
}

impl Fault {
    /// The CiA 301/402 emergency code.
    pub fn emcy_code(self) -> EmcyCode {
        match self {
            Fault::OverCurrent => EmcyCode::OverCurrentContinuous,
            Fault::Supply => EmcyCode::DcLinkUnderVoltage,
            Fault::FollowingError => EmcyCode::FollowingError,
            Fault::Encoder | Fault::Sensor => EmcyCode::IncrementalEncoder,
        }
    }

    /// Manufacturer bytes of the EMCY: an ASCII tag a person can read in candump.
    pub fn manufacturer_bytes(self) -> [u8; 5] {
        *match self {
            Fault::OverCurrent => b"OVERI",
            Fault::Supply => b"SUPPL",
            Fault::FollowingError => b"FOLLW",
            Fault::Encoder => b"ENCOD",
            Fault::Sensor => b"SENSR",
        }
    }

    /// Whether the fault reaction may decelerate on the speed loop before disabling.
    pub fn allows_ramp(self) -> bool {
        matches!(self, Fault::FollowingError | Fault::Supply)
    }
}

/// Watches the measurements every tick.
#[derive(Clone, Copy, Debug, Default)]
pub struct FaultMonitor {
    following_since: Option<Instant>,
    stuck_since: Option<(Instant, i64)>,
    // The following-error window in counts, computed at the first check.
    window_counts: Option<f32>,
}

/// How long a driven motor may show no encoder movement before it is an encoder fault.
const ENCODER_STUCK_MS: u64 = 50;

impl FaultMonitor {
    /// Whether the following error is above its window right now (statusword bit 13).
    pub fn following_error_active(&self) -> bool {
        self.following_since.is_some()
    }

    /// Check one tick; returns the first fault found.
    #[allow(clippy::too_many_arguments)] // one call site, every argument a distinct signal
    pub fn check(
        &mut self,
        now: Instant,
        params: &DriveParams,
        stage: Stage,
        m: &Measurement,
        position_target_counts: i64,
        speed_ref_rad_s: f32,
        speed_estimate_rad_s: f32,
    ) -> Option<Fault> {
        let p = &params.protection;
        if p.over_current_trip_a > 0.0 && m.current_a.abs() > p.over_current_trip_a {
            return Some(Fault::OverCurrent);
        }
        if (p.supply_min_v > 0.0 && m.supply_v < p.supply_min_v)
            || (p.supply_max_v > 0.0 && m.supply_v > p.supply_max_v)
        {
            return Some(Fault::Supply);
        }
        if stage == Stage::Off {
            self.following_since = None;
            self.stuck_since = None;
            return None;
        }

        // The window and the resolution are fixed at build: divide once.
        let window_counts = *self
            .window_counts
            .get_or_insert_with(|| p.following_error_window_rad / params.cascade.rad_per_count());
        if stage == Stage::Position && window_counts > 0.0 {
            let err = (position_target_counts - m.position_counts).abs() as f32;
            if err > window_counts {
                let since = *self.following_since.get_or_insert(now);
                let limit =
                    core::time::Duration::from_millis(u64::from(p.following_error_timeout_ms));
                if now - since >= limit {
                    return Some(Fault::FollowingError);
                }
            } else {
                self.following_since = None;
            }
        }

        // Encoder plausibility: asked to move fast, driven with current, yet not one count
        // of movement for 50 ms.
        let driven =
            speed_ref_rad_s.abs() > 50.0 && m.current_a.abs() > 0.1 * params.motor.rated_current_a;
        match self.stuck_since {
            Some((since, count)) if driven && count == m.position_counts => {
                if now - since >= core::time::Duration::from_millis(ENCODER_STUCK_MS) {
                    let _ = speed_estimate_rad_s;
                    return Some(Fault::Encoder);
                }
            }
            _ if driven => self.stuck_since = Some((now, m.position_counts)),
            _ => self.stuck_since = None,
        }
        None
    }
}
