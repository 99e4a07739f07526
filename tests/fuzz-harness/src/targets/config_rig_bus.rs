//! The host's rig-bus configuration (`tether_drivers::cia402::RigBusConfig` with its
//! `AxisConfig`s) from arbitrary TOML text, as a rig file's `[bus]` table would carry it.
//!
//! Invariants: deserialisation gives a typed error or a value; `validate` gives a typed
//! error naming a field or Ok; a validated configuration has 1..=8 axes with distinct
//! node ids in 1..=127, and its derived values (period, timeout, node ids) are total.

use tether_drivers::cia402::RigBusConfig;

/// One fuzz input through the target (panics on a broken invariant).
pub fn run(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let c: RigBusConfig = match toml::from_str(text) {
        Ok(c) => c,
        Err(e) => {
            let _ = e.to_string();
            return;
        }
    };
    match c.validate() {
        Ok(()) => {
            let ids = c.node_ids();
            assert_eq!(ids.len(), c.axes.len(), "every axis has a node id");
            assert!((1..=8).contains(&ids.len()));
            let mut sorted = ids.clone();
            sorted.sort();
            sorted.dedup();
            assert_eq!(sorted.len(), ids.len(), "node ids distinct");
            assert!(!c.cycle_period().is_zero());
            assert!(!c.sdo_timeout().is_zero());
            // A validated configuration serialises and reads back the same.
            let again = toml::to_string(&c).expect("serialises");
            let back: RigBusConfig = toml::from_str(&again).expect("reads back");
            assert_eq!(back, c);
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(!msg.is_empty());
        }
    }
}
