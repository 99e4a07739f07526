//! One module per fuzz target: `run(data)` feeds one input and panics on a broken
//! invariant. `cargo fuzz` drives them through `fuzz/fuzz_targets/`; `tests/replay.rs`
//! replays every corpus seed and kept regression on stable.

pub mod config_plant;
pub mod config_rig_bus;
pub mod config_sim_rig;
pub mod drive_firmware;
pub mod emcy;
pub mod frame;
pub mod heartbeat_sync;
pub mod nmt;
pub mod pdo_mapping;
pub mod sdo_client;
pub mod sdo_server;
pub mod trajectory_file;

/// A target's entry point.
pub type Run = fn(&[u8]);

/// Every target, by name.
pub const ALL: &[(&str, Run)] = &[
    ("config_plant", config_plant::run),
    ("config_rig_bus", config_rig_bus::run),
    ("config_sim_rig", config_sim_rig::run),
    ("drive_firmware", drive_firmware::run),
    ("emcy", emcy::run),
    ("frame", frame::run),
    ("heartbeat_sync", heartbeat_sync::run),
    ("nmt", nmt::run),
    ("pdo_mapping", pdo_mapping::run),
    ("sdo_client", sdo_client::run),
    ("sdo_server", sdo_server::run),
    ("trajectory_file", trajectory_file::run),
];
