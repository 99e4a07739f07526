//! The static half of a profile check: a rig configuration and its PDO layouts against
//! the profile, before anything is sent.

use std::collections::HashSet;

use tether_canopen::pdo::Direction;
use tether_canopen::sdo::ObjectAddr;
use tether_hal::axis::Mode;

use super::{
    mismatch, pdo_name, CyclePeriodObject, DriveProfile, ModeName, ProfileMismatch, VelocityUnit,
};
use crate::cia402::config::RigBusConfig;
use crate::cia402::layout::NodeLayout;

impl DriveProfile {
    // ---- before anything is sent ----

    /// Check a rig configuration and the PDO layouts it maps (`RigCore::layouts`) against
    /// the profile: mode, SYNC period, heartbeats, PDO limits, mapped objects and units.
    pub fn check_rig(
        &self,
        config: &RigBusConfig,
        layouts: &[NodeLayout],
    ) -> Result<(), ProfileMismatch> {
        let mode = ModeName::of(config.mode);
        if !self.modes.contains(&mode) {
            let have: Vec<_> = self.modes.iter().map(|m| m.label()).collect();
            return Err(mismatch(
                None,
                "modes",
                format!("the rig's mode among [{}]", have.join(", ")),
                format!("mode {} ({:?})", mode.label(), config.mode),
            ));
        }
        self.check_timing(config)?;
        for l in layouts {
            self.check_layout(l)?;
        }
        self.check_units(config, layouts)
    }

    fn check_timing(&self, config: &RigBusConfig) -> Result<(), ProfileMismatch> {
        let s = &self.sync;
        let period = config.cycle_period_us;
        if period < s.cycle_period_min_us || period > s.cycle_period_max_us {
            return Err(mismatch(
                None,
                "sync.cycle_period_min_us",
                format!(
                    "a SYNC period of {}..={} µs",
                    s.cycle_period_min_us, s.cycle_period_max_us
                ),
                format!("cycle_period_us = {period}"),
            ));
        }
        if let Some(step) = s.cycle_period_step_us.filter(|&st| st > 0) {
            if !period.is_multiple_of(step) {
                return Err(mismatch(
                    None,
                    "sync.cycle_period_step_us",
                    format!("a SYNC period that is a whole number of {step} µs"),
                    format!("cycle_period_us = {period}"),
                ));
            }
        }
        if s.cycle_period_object == CyclePeriodObject::InterpolationTimePeriod
            && (!period.is_multiple_of(1000) || period / 1000 > 255)
        {
            return Err(mismatch(
                None,
                "sync.cycle_period_object",
                "a whole number of ms up to 255 (0x60C2:1 is an UNSIGNED8 in ms)".into(),
                format!("cycle_period_us = {period}"),
            ));
        }
        let hb = &self.heartbeat;
        let drive = config.heartbeat.drive_period_ms;
        if drive < hb.producer_min_ms || drive > hb.producer_max_ms {
            return Err(mismatch(
                None,
                "heartbeat.producer_min_ms",
                format!(
                    "a drive heartbeat of {}..={} ms",
                    hb.producer_min_ms, hb.producer_max_ms
                ),
                format!("heartbeat.drive_period_ms = {drive}"),
            ));
        }
        if hb.consumer_slots == 0 {
            return Err(mismatch(
                None,
                "heartbeat.consumer_slots",
                "a consumer slot for the host's heartbeat (0x1016:1)".into(),
                "none".into(),
            ));
        }
        Ok(())
    }

    fn check_layout(&self, l: &NodeLayout) -> Result<(), ProfileMismatch> {
        let node = Some(l.node.raw());
        let lim = &self.pdo;
        let required: HashSet<ObjectAddr> = self.objects.required.iter().map(|o| o.0).collect();
        for p in l.pdos.iter().filter(|p| p.enabled) {
            let name = pdo_name(p.dir, p.num.get());
            let (count, key) = match p.dir {
                Direction::Rx => (lim.rpdos, "pdo.rpdos"),
                Direction::Tx => (lim.tpdos, "pdo.tpdos"),
            };
            if p.num.get() > count {
                return Err(mismatch(
                    node,
                    key,
                    format!("PDOs 1..={count}"),
                    format!("the layout uses {name}"),
                ));
            }
            if p.entries.len() > usize::from(lim.max_entries) {
                return Err(mismatch(
                    node,
                    "pdo.max_entries",
                    format!("at most {} entries per PDO", lim.max_entries),
                    format!("{name} maps {}", p.entries.len()),
                ));
            }
            if p.len_bytes() > usize::from(lim.max_bytes) {
                return Err(mismatch(
                    node,
                    "pdo.max_bytes",
                    format!("at most {} bytes per PDO", lim.max_bytes),
                    format!("{name} carries {}", p.len_bytes()),
                ));
            }
            if p.dir == Direction::Tx && p.event_timer_ms > 0 && !lim.tpdo_event_timer {
                return Err(mismatch(
                    node,
                    "pdo.tpdo_event_timer",
                    "no TPDO event timer (the drive has no sub 5)".into(),
                    format!("{name} with a {} ms event timer", p.event_timer_ms),
                ));
            }
            for (k, e) in p.entries.iter().enumerate() {
                let what = format!("{name} entry {} = 0x{:04X}:{}", k + 1, e.index, e.sub);
                if is_dummy(*e) {
                    if !lim.dummy_mapping {
                        return Err(mismatch(
                            node,
                            "pdo.dummy_mapping",
                            "no dummy entries (the drive cannot map 0x0002–0x0007)".into(),
                            format!("{what} ({} bits)", e.bits),
                        ));
                    }
                } else if !required.contains(&ObjectAddr::new(e.index, e.sub)) {
                    return Err(mismatch(
                        node,
                        "objects.required",
                        "every mapped object listed (the profile vouches it exists)".into(),
                        format!("{what}, not listed"),
                    ));
                }
            }
        }
        Ok(())
    }

    fn check_units(
        &self,
        config: &RigBusConfig,
        layouts: &[NodeLayout],
    ) -> Result<(), ProfileMismatch> {
        if self.units.velocity == VelocityUnit::CountsPerS {
            return Ok(());
        }
        // Tether's scaling (scale.rs) reads 0x606C and writes 0x60FF in counts/s.
        let mapped = layouts.iter().find_map(|l| {
            l.pdos.iter().filter(|p| p.enabled).find_map(|p| {
                p.entries
                    .iter()
                    .find(|e| matches!(e.index, 0x606C | 0x60FF))
                    .map(|e| (l.node.raw(), pdo_name(p.dir, p.num.get()), e.index))
            })
        });
        let found = match mapped {
            Some((node, pdo, index)) => format!(
                "{}, and the layout maps 0x{index:04X} in {pdo} of node {node}",
                self.units.velocity.label()
            ),
            None if config.mode == Mode::Velocity => {
                format!(
                    "{}, and the rig runs CSV (0x60FF)",
                    self.units.velocity.label()
                )
            }
            None => return Ok(()),
        };
        Err(mismatch(
            None,
            "units.velocity",
            "counts_per_s (Tether's unit scaling reads 0x606C and writes 0x60FF in encoder \
             counts per second; other units are refused rather than mis-scaled)"
                .into(),
            found,
        ))
    }
}

fn is_dummy(e: tether_canopen::pdo::MapEntry) -> bool {
    (0x0002..=0x0007).contains(&e.index)
}
