//! SDO while the rig cycles: transfers complete among the PDOs without costing a TPDO, and
//! a drive that goes silent is named by its SDO timeout, flagged missing every cycle, and
//! reported lost once its heartbeat is overdue.

use tether_canopen::sdo::SdoFailure;
use tether_drivers::cia402::{bring_up, AxisError, RigError};
use tether_firmware_sim::sim::rig::AxisFaults;
use tether_hal::axis::{DriveState, Encoder, Error, ErrorKind, FaultCause, MotorDrive};
use tether_hal::cycle::ControlCycle;
use tether_tests::sim::{leader_config, leader_sim, stepped, stepped_clock, with_rig};

#[tokio::test(start_paused = true)]
async fn sdo_reads_complete_during_cycling_without_losing_a_tpdo() {
    let sim_rig = leader_sim();
    let config = leader_config(sim_rig.plant());
    let bus = stepped(sim_rig);
    let mut rig = bring_up(&*bus, config, stepped_clock(&bus))
        .await
        .expect("bring-up");
    rig.enable_all().await.unwrap();
    let before = rig.stats().missing_feedback;
    // Six transfers at once, one per node, then cycle until all are in.
    let tickets: Vec<_> = (0..6)
        .map(|i| rig.start_sdo_read(i, 0x1018, 1).unwrap())
        .collect();
    assert!(
        rig.start_sdo_read(0, 0x1000, 0).is_err(),
        "one transfer per node at a time"
    );
    let mut results = [None; 6];
    let mut cycles = 0;
    while results.iter().any(Option::is_none) {
        let r = rig.cycle().await.unwrap();
        assert_eq!(r.missing_feedback, 0, "cycle {}", r.index);
        cycles += 1;
        for (res, t) in results.iter_mut().zip(&tickets) {
            if let Some(d) = rig.take_sdo(*t) {
                *res = Some(d.unwrap().as_u32().unwrap());
            }
        }
        assert!(cycles < 10, "SDO answers should come within a cycle or two");
    }
    eprintln!("6 concurrent SDO reads answered within {cycles} cycle(s)");
    assert!(results.iter().all(|v| *v == Some(0x5445_5448)));
    // And the convenience form, many in a row.
    for i in 0..6 {
        let d = rig.sdo_read(i, 0x6061, 0).await.unwrap();
        assert_eq!(d.as_slice(), [8]);
    }
    assert_eq!(rig.stats().missing_feedback, before);
    for a in rig.axis_list() {
        assert!(a.is_enabled());
    }
}

#[tokio::test(start_paused = true)]
async fn a_drive_that_goes_silent_times_out_named_and_is_reported_lost() {
    let sim_rig = leader_sim();
    let config = leader_config(sim_rig.plant());
    let bus = stepped(sim_rig);
    let mut rig = bring_up(&*bus, config, stepped_clock(&bus))
        .await
        .expect("bring-up");
    with_rig(&bus, |r| {
        r.set_faults(
            2,
            AxisFaults {
                silent: true,
                ..Default::default()
            },
        )
    });
    let start = rig.core().next_cycle_index();
    let e = rig.sdo_read(2, 0x1000, 0).await.unwrap_err();
    let took = rig.core().next_cycle_index() - start;
    eprintln!("{e} (after {took} cycles)");
    assert!(
        matches!(
            e,
            RigError::Sdo {
                node: 3,
                failure: SdoFailure::Timeout,
                ..
            }
        ),
        "{e:?}"
    );
    assert_eq!(e.kind(), ErrorKind::Timeout);
    // 200 ms SDO timeout at 2 ms per cycle.
    assert!((100..=102).contains(&took), "{took} cycles");
    // Only node 3's feedback went missing, and it is lost since its heartbeat (200 ms).
    let missing = &rig.stats().missing_per_axis;
    assert_eq!(missing[2], took.min(missing[2]));
    assert!(missing[2] >= 90, "{missing:?}");
    assert!(missing.iter().enumerate().all(|(i, m)| i == 2 || *m == 0));
    let a = &rig.axis_list()[2];
    assert_eq!(a.status().state, DriveState::Fault(FaultCause::DriveLost));
    assert!(matches!(
        a.sample(),
        Err(AxisError::Faulted {
            node: 3,
            cause: FaultCause::DriveLost
        })
    ));
    // A lost drive is no longer waited for: cycles complete with no missing bits.
    let r = rig.cycle().await.unwrap();
    assert_eq!(r.missing_feedback, 0);
}
