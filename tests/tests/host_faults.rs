//! Faults through the HAL: a drive's over-current EMCY becomes a typed fault, the fault is
//! reset through the API, and set points that jump or leave the soft limits are refused.

use std::sync::Arc;

use tether_drivers::cia402::{bring_up, AxisError, Cia402Rig, RigError};
use tether_firmware_sim::sim::rig::AxisFaults;
use tether_firmware_sim::sim::stepped::SteppedBus;
use tether_hal::axis::{Command, DriveState, Encoder, Error, ErrorKind, FaultCause, MotorDrive};
use tether_hal::cycle::ControlCycle;
use tether_models::stewart::LeaderPlant;
use tether_tests::sim::{leader_config, leader_sim, stepped, stepped_clock, with_rig};

type Bus = Arc<SteppedBus<LeaderPlant>>;

async fn enabled_rig() -> (Cia402Rig<Bus>, Bus) {
    let sim_rig = leader_sim();
    let config = leader_config(sim_rig.plant());
    let bus = stepped(sim_rig);
    let mut rig = bring_up(bus.clone(), config, stepped_clock(&bus))
        .await
        .expect("bring-up");
    rig.enable_all().await.expect("enable");
    (rig, bus)
}

fn hold(rig: &mut Cia402Rig<Bus>, targets: &[f64]) {
    for (a, &x) in rig.axes().iter_mut().zip(targets) {
        if a.is_enabled() {
            a.set_command(Command::Position {
                position: x,
                velocity_ff: 0.0,
            })
            .expect("hold");
        }
    }
}

#[tokio::test(start_paused = true)]
async fn over_current_is_a_typed_fault_and_fault_reset_clears_it() {
    let (mut rig, sim) = enabled_rig().await;
    let targets: Vec<f64> = rig.axes().iter().map(|a| a.position().unwrap()).collect();
    with_rig(&sim, |r| {
        r.set_faults(
            3,
            AxisFaults {
                current_offset_a: 6.0,
                ..Default::default()
            },
        )
    });
    let mut seen = None;
    for k in 0..20 {
        hold(&mut rig, &targets);
        rig.cycle().await.unwrap();
        if let DriveState::Fault(cause) = rig.axis_list()[3].status().state {
            seen = Some((k, cause));
            break;
        }
    }
    let (k, cause) = seen.expect("axis 3 faulted within 20 cycles");
    eprintln!(
        "over-current on node 4 reported as {cause:?} after {} cycles",
        k + 1
    );
    assert_eq!(cause, FaultCause::OverCurrent);
    assert_eq!(rig.axis_list()[3].error_code(), 0x2310);
    for (i, a) in rig.axis_list().iter().enumerate() {
        if i != 3 {
            assert!(a.is_enabled(), "axis {i} unaffected");
        }
    }
    // A faulted axis refuses commands and enabling, with kind Fault.
    let a = &mut rig.axes()[3];
    let e = a
        .set_command(Command::Position {
            position: targets[3],
            velocity_ff: 0.0,
        })
        .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Fault);
    let e = rig.enable_all().await.unwrap_err();
    assert!(
        matches!(
            e,
            RigError::Axis(AxisError::Faulted {
                node: 4,
                cause: FaultCause::OverCurrent
            })
        ),
        "{e}"
    );
    // Reset while the cause persists: the drive faults again at once.
    let e = rig.fault_reset(3).await.unwrap_err();
    eprintln!("{e}");
    assert_eq!(e.kind(), ErrorKind::Timeout);
    assert!(e.to_string().contains("node 4"), "{e}");
    // Cause gone: the reset clears it, the drive ends disabled and can be enabled again.
    with_rig(&sim, |r| r.set_faults(3, AxisFaults::default()));
    rig.fault_reset(3).await.expect("fault reset");
    assert_eq!(rig.axis_list()[3].status().state, DriveState::Disabled);
    assert_eq!(rig.axis_list()[3].error_code(), 0);
    rig.enable_all().await.expect("enable again");
    assert!(rig.axis_list()[3].is_enabled());
}

#[tokio::test(start_paused = true)]
async fn jumps_and_out_of_limit_set_points_are_refused_and_not_sent() {
    let (mut rig, _sim) = enabled_rig().await;
    let targets: Vec<f64> = rig.axes().iter().map(|a| a.position().unwrap()).collect();
    let max_step = rig.config().axes[0].max_step;
    let a = &mut rig.axes()[0];
    let e = a
        .set_command(Command::Position {
            position: targets[0] + 2.0 * max_step,
            velocity_ff: 0.0,
        })
        .unwrap_err();
    eprintln!("{e}");
    assert_eq!(e.kind(), ErrorKind::Limit);
    assert!(matches!(e, AxisError::Step { node: 1, .. }), "{e:?}");
    let limit = rig.config().axes[1].soft_limits.max;
    let e = rig.axes()[1]
        .set_command(Command::Position {
            position: limit + 1e-4,
            velocity_ff: 0.0,
        })
        .unwrap_err();
    assert!(matches!(e, AxisError::SoftLimit { node: 2, .. }), "{e:?}");
    // Nothing moved: the drives kept the targets they had.
    for _ in 0..100 {
        rig.cycle().await.unwrap();
    }
    for (a, x) in rig.axis_list().iter().zip(&targets) {
        let drift = (a.position().unwrap() - x).abs();
        assert!(drift < 1e-6, "axis moved {drift} m");
    }
    // A ramp of small steps (10 mm/s, well within what the leg can do) gets there.
    let goal = targets[0] + 2.0 * max_step;
    let mut x = targets[0];
    while x < goal {
        x = (x + 20e-6).min(goal);
        let mut t = targets.clone();
        t[0] = x;
        hold(&mut rig, &t);
        rig.cycle().await.unwrap();
    }
    for _ in 0..250 {
        rig.cycle().await.unwrap();
    }
    let reached = rig.axis_list()[0].position().unwrap();
    assert!((reached - goal).abs() < 2e-6, "{reached} vs {goal}");
}
