//! The plant rig files (`rigs/leader.toml`: `LeaderRig`, `rigs/follower.toml`:
//! `FollowerRig`) from arbitrary text; the first byte picks which.
//!
//! Invariants: a typed `ConfigError` naming the origin, or a rig that builds its plant
//! model without panicking.

use std::path::Path;

use tether_models::config::{from_toml_str, ConfigError};
use tether_models::puma::FollowerRig;
use tether_models::stewart::LeaderRig;

fn check_error(e: &ConfigError, origin: &Path) {
    let msg = e.to_string();
    assert!(
        msg.starts_with(&origin.display().to_string()),
        "error does not name the file: {msg}"
    );
}

/// One fuzz input through the target (panics on a broken invariant).
pub fn run(data: &[u8]) {
    let Some((&which, rest)) = data.split_first() else {
        return;
    };
    let Ok(text) = std::str::from_utf8(rest) else {
        return;
    };
    if which & 1 == 0 {
        let origin = Path::new("fuzzed/leader.toml");
        match LeaderRig::from_toml(text, origin) {
            Ok(r) => {
                let _ = r.leg_m_per_motor_rad();
                let _ = tether_models::stewart::LeaderPlant::new(&r);
            }
            Err(e) => check_error(&e, origin),
        }
    } else {
        let origin = Path::new("fuzzed/follower.toml");
        match from_toml_str::<FollowerRig>(text, origin) {
            Ok(r) => {
                let _ = r.warnings();
                let _ = r.rest_pose_rad();
                let _ = tether_models::puma::FollowerPlant::new(&r);
            }
            Err(e) => check_error(&e, origin),
        }
    }
}
