//! The leader's rig file: the committed one loads and says what the paper says; bad files
//! are refused with the key named.

use std::path::{Path, PathBuf};

use tether_models::config::ConfigError;
use tether_models::stewart::LeaderRig;

fn committed() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../rigs/leader.toml")
}

#[test]
fn committed_rig_file_loads_with_the_papers_numbers() {
    let rig = LeaderRig::load(&committed()).unwrap();
    assert_eq!(rig, LeaderRig::paper());
    let g = &rig.geometry;
    assert_eq!(
        (
            g.platform_joint_radius_m,
            g.base_joint_radius_m,
            g.neutral_height_m
        ),
        (0.110, 0.1725, 0.227)
    );
    assert_eq!(
        (g.platform_pair_spacing_deg, g.base_pair_spacing_deg),
        (37.0, 16.0)
    );
    assert_eq!(rig.platform.mass_kg, 1.4235);
    let a = &rig.actuator;
    assert_eq!(
        (a.actuating_mass_kg, a.actuating_inertia_kg_m2),
        (0.37, 0.00055)
    );
    assert_eq!(
        (a.rotating_mass_kg, a.rotating_inertia_kg_m2),
        (0.06, 0.00009)
    );
    assert_eq!((a.belt_reduction, a.screw_lead_m), (16.0, 0.002));
    let m = &rig.motor;
    assert_eq!(m.torque_constant_n_m_per_a, 0.0117);
    assert_eq!(m.back_emf_v_s_per_rad, 0.011746);
    assert_eq!((m.resistance_ohm, m.inductance_h), (3.6, 0.00022));
    assert_eq!((m.max_current_a, m.rotor_inertia_kg_m2), (3.4, 1.85e-7));
    assert_eq!(rig.supply_v, 24.0);
    assert_eq!(rig.gravity_m_s2, 9.81);
    let w = &rig.workspace;
    assert_eq!((w.max_x_m, w.max_y_m, w.max_z_m), (0.020, 0.020, 0.017));
    assert_eq!(
        (w.max_roll_deg, w.max_pitch_deg, w.max_yaw_deg),
        (10.0, 10.0, 20.0)
    );
    // Ke in V/rpm as Table III prints it.
    let ke_v_per_rpm = m.back_emf_v_s_per_rad * 2.0 * std::f64::consts::PI / 60.0;
    assert!((ke_v_per_rpm - 0.00123).abs() < 1e-6);
    // The disc assumption for the platform inertia.
    let disc = 0.25 * 1.4235 * 0.110f64.powi(2);
    assert!((rig.platform.inertia_kg_m2[0] - disc).abs() < 1e-6);
    assert!((rig.platform.inertia_kg_m2[2] - 2.0 * disc).abs() < 1e-6);
    // Transmission: lead / (2π γ).
    assert!(
        (rig.leg_m_per_motor_rad() - 0.002 / (2.0 * std::f64::consts::PI * 16.0)).abs() < 1e-18
    );
}

fn committed_text() -> String {
    std::fs::read_to_string(committed()).unwrap()
}

fn parse(text: &str) -> Result<LeaderRig, ConfigError> {
    LeaderRig::from_toml(text, Path::new("bad/leader.toml"))
}

#[test]
fn a_bad_value_is_refused_naming_its_dotted_key() {
    let text = committed_text().replace("screw_lead_m = 0.002", "screw_lead_m = -0.002");
    let err = parse(&text).unwrap_err().to_string();
    assert_eq!(
        err,
        "bad/leader.toml: key `actuator.screw_lead_m`: a finite value > 0, found -0.002"
    );
    let text = committed_text().replace("resistance_ohm = 3.6", "resistance_ohm = 0.0");
    let err = parse(&text).unwrap_err().to_string();
    assert!(err.contains("key `motor.resistance_ohm`"), "{err}");
    let text = committed_text().replace("max_length_m = 0.324", "max_length_m = 0.18");
    let err = parse(&text).unwrap_err().to_string();
    assert!(err.contains("key `actuator.max_length_m`"), "{err}");
}

#[test]
fn unknown_missing_and_mistyped_keys_are_named() {
    let text = committed_text().replace("screw_lead_m", "scew_lead_m");
    let err = parse(&text).unwrap_err().to_string();
    assert!(err.starts_with("bad/leader.toml: "), "{err}");
    assert!(err.contains("unknown field `scew_lead_m`"), "{err}");
    let text = committed_text().replace("mass_kg = 1.4235\n", "");
    let err = parse(&text).unwrap_err().to_string();
    assert!(err.contains("missing field `mass_kg`"), "{err}");
    let text = committed_text().replace("supply_v = 24.0", "supply_v = \"24 V\"");
    let err = parse(&text).unwrap_err().to_string();
    assert!(err.contains("supply_v") && err.contains("line"), "{err}");
}
