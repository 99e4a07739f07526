//! The committed follower rig file loads, equals the built-in preset, and bad files are
//! refused with the offending key named.

use std::path::{Path, PathBuf};

use tether_models::config::{from_toml_str, load_toml};
use tether_models::puma::FollowerRig;

fn rig_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../rigs/follower.toml")
}

#[test]
fn the_committed_rig_file_is_the_built_in_preset() {
    let rig: FollowerRig = load_toml(&rig_path()).unwrap();
    assert_eq!(rig, FollowerRig::standard());
    // Link 3's published inertia is warned about, not refused.
    let w = rig.warnings();
    assert!(w.iter().any(|w| w.link == 2), "{w:?}");
}

#[test]
fn a_bad_value_is_refused_naming_the_nested_key() {
    let text = std::fs::read_to_string(rig_path()).unwrap();
    // Make joint 4's (index 3) armature resistance negative.
    let bad = text.replacen("resistance_ohm = 3.9", "resistance_ohm = -3.9", 1);
    let err = from_toml_str::<FollowerRig>(&bad, Path::new("rigs/bad.toml"))
        .unwrap_err()
        .to_string();
    assert!(err.starts_with("rigs/bad.toml: "), "{err}");
    assert!(err.contains("joints[3].motor.resistance_ohm"), "{err}");
}

#[test]
fn a_misspelt_or_missing_key_is_refused_naming_it() {
    let text = std::fs::read_to_string(rig_path()).unwrap();
    let bad = text.replacen("gear_ratio = 107.815", "gear_ration = 107.815", 1);
    let err = from_toml_str::<FollowerRig>(&bad, Path::new("bad.toml"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("unknown field `gear_ration`"), "{err}");
    let bad = text.replacen("supply_v = 48.0\n", "", 1);
    let err = from_toml_str::<FollowerRig>(&bad, Path::new("bad.toml"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("supply_v"), "{err}");
}

#[test]
fn a_rest_pose_beyond_a_stop_is_refused() {
    let text = std::fs::read_to_string(rig_path()).unwrap();
    let bad = text.replacen(
        "rest_pose_deg = [0.0, 45.0, -150.0, 0.0, -60.0, 0.0]",
        "rest_pose_deg = [0.0, 45.0, -150.0, 0.0, -160.0, 0.0]",
        1,
    );
    let err = from_toml_str::<FollowerRig>(&bad, Path::new("bad.toml"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("rest_pose_deg[4]"), "{err}");
}
