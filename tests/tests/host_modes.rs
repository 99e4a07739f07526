//! The other layout and modes against the drive firmware: the per-node layout in CSP, CSV
//! and CST through the packed layout, and the quick-stop and disable walks.

use std::sync::Arc;

use tether_drivers::cia402::{bring_up, Cia402Rig, PdoLayout, RigBusConfig};
use tether_firmware_sim::sim::stepped::SteppedBus;
use tether_hal::axis::{Command, DriveState, Encoder, Mode, MotorDrive};
use tether_hal::cycle::ControlCycle;
use tether_models::stewart::LeaderPlant;
use tether_tests::sim::{leader_config, leader_sim, stepped, stepped_clock};

type Bus = Arc<SteppedBus<LeaderPlant>>;

async fn rig_with(edit: impl FnOnce(&mut RigBusConfig)) -> (Cia402Rig<Bus>, Bus) {
    let sim_rig = leader_sim();
    let mut config = leader_config(sim_rig.plant());
    edit(&mut config);
    let bus = stepped(sim_rig);
    let rig = bring_up(bus.clone(), config, stepped_clock(&bus))
        .await
        .expect("bring-up");
    (rig, bus)
}

#[tokio::test(start_paused = true)]
async fn the_per_node_layout_drives_csp_with_both_tpdos() {
    let (mut rig, _sim) = rig_with(|c| c.layout = PdoLayout::PerNode).await;
    let d = rig.sdo_read(4, 0x1600, 1).await.unwrap();
    assert_eq!(d.as_u32(), Some(0x6040_0010), "controlword first in RPDO1");
    let d = rig.sdo_read(4, 0x1A01, 1).await.unwrap();
    assert_eq!(d.as_u32(), Some(0x606C_0020), "velocity first in TPDO2");
    rig.enable_all().await.unwrap();
    let start: Vec<f64> = rig.axes().iter().map(|a| a.position().unwrap()).collect();
    // 1 mm in 0.5 s, all legs.
    for k in 1..=250 {
        for (a, x0) in rig.axes().iter_mut().zip(&start) {
            a.set_command(Command::Position {
                position: x0 + 4e-6 * k as f64,
                velocity_ff: 0.0,
            })
            .unwrap();
        }
        let r = rig.cycle().await.unwrap();
        assert_eq!(r.missing_feedback, 0);
    }
    for _ in 0..100 {
        rig.cycle().await.unwrap();
    }
    for (a, x0) in rig.axis_list().iter().zip(&start) {
        let moved = a.position().unwrap() - x0;
        assert!((moved - 1e-3).abs() < 2e-6, "moved {moved}");
        assert!(a.velocity().unwrap().abs() < 1e-4, "velocity from TPDO2");
    }
}

#[tokio::test(start_paused = true)]
async fn csv_moves_at_the_commanded_leg_speed() {
    let (mut rig, _sim) = rig_with(|c| c.mode = Mode::Velocity).await;
    rig.enable_all().await.unwrap();
    let start: Vec<f64> = rig.axes().iter().map(|a| a.position().unwrap()).collect();
    let v = 5e-3; // m/s
    for _ in 0..150 {
        for a in rig.axes() {
            a.set_command(Command::Velocity(v)).unwrap();
        }
        rig.cycle().await.unwrap();
    }
    for a in rig.axes() {
        let got = a.velocity().unwrap();
        assert!((got - v).abs() < 0.05 * v, "leg speed {got} m/s");
        a.set_command(Command::Velocity(0.0)).unwrap();
    }
    for _ in 0..50 {
        rig.cycle().await.unwrap();
    }
    for (a, x0) in rig.axis_list().iter().zip(&start) {
        let moved = a.position().unwrap() - x0;
        // 0.3 s at 5 mm/s, less the acceleration and stop.
        assert!((1.2e-3..1.6e-3).contains(&moved), "moved {moved}");
    }
}

#[tokio::test(start_paused = true)]
async fn cst_current_follows_the_commanded_effort() {
    let (mut rig, _sim) = rig_with(|c| c.mode = Mode::Torque).await;
    rig.enable_all().await.unwrap();
    // 20 N per leg (about the platform's weight share): I = F r / Kt.
    let f = 20.0;
    for _ in 0..10 {
        for a in rig.axes() {
            a.set_command(Command::Effort(f)).unwrap();
        }
        rig.cycle().await.unwrap();
    }
    for a in rig.axis_list() {
        let s = a.status();
        let want_a = f * a.config().load_per_motor_rad / 0.0117;
        assert!(
            (s.current_a - want_a).abs() < 0.05 * want_a + 0.01,
            "current {} A, want {want_a} A",
            s.current_a
        );
        assert!((s.effort - f).abs() < 0.05 * f + 0.5, "effort {}", s.effort);
    }
}

#[tokio::test(start_paused = true)]
async fn quick_stop_then_disable_walk_every_drive() {
    let (mut rig, _sim) = rig_with(|_| {}).await;
    rig.enable_all().await.unwrap();
    rig.quick_stop_all().await.unwrap();
    for a in rig.axis_list() {
        // Quick stop option 6: decelerate and stay in Quick stop active.
        assert_eq!(a.status().state, DriveState::QuickStop);
    }
    rig.disable_all().await.unwrap();
    for a in rig.axis_list() {
        assert_eq!(a.status().state, DriveState::Disabled);
    }
    // And back: a quick-stopped drive is walked out through Switch on disabled.
    rig.enable_all().await.unwrap();
    rig.quick_stop_all().await.unwrap();
    rig.enable_all().await.unwrap();
    assert!(rig.axis_list().iter().all(|a| a.is_enabled()));
}
