//! The simulator's rig files (`SimRigConfig`, `rigs/*-sim.toml`) from arbitrary text.
//!
//! Invariants: parsing returns a typed error or a configuration, never panics; a
//! configuration that loads also builds its rig (plant and six drives) or says why.
//! The plant file is taken from the committed `rigs/` folder; a `plant` naming any other
//! file is only parsed, not read (the fuzzer must not read arbitrary files).

use std::path::{Path, PathBuf};

use tether_firmware_sim::sim::config::{SimRigConfig, SimRigFile};
use tether_models::config::from_toml_str;

fn origin() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../rigs/fuzzed-sim.toml")
}

/// One fuzz input through the target (panics on a broken invariant).
pub fn run(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let origin = origin();
    let file = match from_toml_str::<SimRigFile>(text, &origin) {
        Ok(f) => f,
        Err(e) => {
            let _ = e.to_string();
            return;
        }
    };
    let _ = file.axis_params();
    let _ = file.settings();
    let plant = file.plant.to_str().unwrap_or("");
    if !matches!(plant, "leader.toml" | "follower.toml") {
        return;
    }
    match SimRigConfig::parse(text, &origin) {
        Ok(c) => {
            assert_eq!(c.file, file);
            // Builds are slow (six drives, a plant): only for texts that got this far.
            if let Err(e) = c.build() {
                let _ = e.to_string();
            }
        }
        Err(e) => {
            let _ = e.to_string();
        }
    }
}
