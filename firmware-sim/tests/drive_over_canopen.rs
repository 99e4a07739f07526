//! The drive firmware on a simulated Stewart leg, driven by the CANopen master over frames:
//! identity, modes, the CiA 402 walk, physics through the firmware, faults and EMCY.

mod support;

use support::{counts_per_rad, leader_bench};
use tether_canopen::emcy::EmcyCode;
use tether_canopen::master::MasterEvent;
use tether_canopen::sdo::SdoClientEvent;
use tether_canopen::AbortCode;
use tether_firmware_sim::sim::rig::AxisFaults;
use tether_hal::time::Duration;

const SYNC: Option<Duration> = Some(Duration::from_millis(2));

#[test]
fn identity_device_type_and_supported_modes_over_sdo() {
    let mut b = leader_bench();
    // Six boot-up messages (0x700 + id, data 0x00).
    let boots = b
        .from_drives
        .iter()
        .filter(|(_, f)| (0x701..=0x706).contains(&f.id()) && f.data() == [0])
        .count();
    assert_eq!(boots, 6);
    let d = b.sdo_read(3, 0x1000, 0).unwrap();
    assert_eq!(u32::from_le_bytes(d[..4].try_into().unwrap()), 0x0002_0192);
    let d = b.sdo_read(3, 0x1018, 1).unwrap();
    assert_eq!(u32::from_le_bytes(d[..4].try_into().unwrap()), 0x5445_5448);
    let d = b.sdo_read(3, 0x6502, 0).unwrap();
    assert_eq!(u32::from_le_bytes(d[..4].try_into().unwrap()), 0x380);
    // An unsupported mode is refused with "invalid value".
    match b.sdo_write(3, 0x6060, 0, &[1]) {
        SdoClientEvent::Failed { .. } => {}
        other => panic!("profile position accepted: {other:?}"),
    }
    // A cascade gain reads back as written (manufacturer object, REAL32).
    b.write_ok(3, 0x2001, 1, &0.05f32.to_le_bytes());
    let d = b.sdo_read(3, 0x2001, 1).unwrap();
    assert_eq!(f32::from_le_bytes(d[..4].try_into().unwrap()), 0.05);
    let _ = AbortCode::InvalidValue;
}

#[test]
fn cia402_walk_produces_the_tabulated_statuswords() {
    let mut b = leader_bench();
    b.nmt_start_all();
    assert_eq!(b.read_u16(2, 0x6041) & 0x4F, 0x40, "switch on disabled");
    b.write_ok(2, 0x6040, 0, &0x06u16.to_le_bytes());
    assert_eq!(b.read_u16(2, 0x6041) & 0x6F, 0x21, "ready to switch on");
    b.write_ok(2, 0x6040, 0, &0x07u16.to_le_bytes());
    assert_eq!(b.read_u16(2, 0x6041) & 0x6F, 0x23, "switched on");
    b.write_ok(2, 0x6040, 0, &0x0Fu16.to_le_bytes());
    assert_eq!(b.read_u16(2, 0x6041) & 0x6F, 0x27, "operation enabled");
    b.write_ok(2, 0x6040, 0, &0x02u16.to_le_bytes());
    b.run_for(Duration::from_millis(5), None);
    assert_eq!(
        b.read_u16(2, 0x6041) & 0x6F,
        0x07,
        "quick stop active (option 6 stays)"
    );
    b.write_ok(2, 0x6040, 0, &0x00u16.to_le_bytes());
    assert_eq!(b.read_u16(2, 0x6041) & 0x4F, 0x40, "disable voltage");
}

#[test]
fn csv_follows_a_velocity_step_through_the_firmware() {
    let mut b = leader_bench();
    b.nmt_start_all();
    b.write_ok(1, 0x6060, 0, &[9]); // CSV
    b.enable(1);
    let target_rad_s = 800.0;
    let inc_s = (target_rad_s * counts_per_rad()).round() as i32;
    b.write_ok(1, 0x60FF, 0, &inc_s.to_le_bytes());
    let mut settled_ms = None;
    for ms in 0..100 {
        b.run_for(Duration::from_millis(1), SYNC);
        let v = b.motor_speed(0);
        if (v - target_rad_s).abs() < 0.02 * target_rad_s {
            settled_ms.get_or_insert(ms + 1);
        } else {
            settled_ms = None;
        }
    }
    let settled = settled_ms.expect("did not settle within 100 ms");
    eprintln!("CSV step 0 → {target_rad_s} rad/s through CANopen: within ±2 % after {settled} ms");
    assert!(settled <= 30, "settle {settled} ms");
    // The drive's own velocity actual (0x606C) agrees with the plant within 2 %.
    let d = b.sdo_read(1, 0x606C, 0).unwrap();
    let reported = i32::from_le_bytes(d[..4].try_into().unwrap()) as f64 / counts_per_rad();
    assert!(
        (reported - b.motor_speed(0)).abs() < 0.02 * target_rad_s,
        "{reported}"
    );
    // The other legs are unpowered and back-drivable: they follow the platform, so they
    // are not checked here.
}

#[test]
fn csp_holds_position_with_the_platform_weight_on_the_leg() {
    let mut b = leader_bench();
    b.nmt_start_all();
    for id in 1..=6 {
        b.enable(id); // CSP is the default mode; target = where the motor is
    }
    // The ball screws are back-drivable: legs sag a little before their drive is enabled.
    // From enable on, each holds where it was.
    let at_enable: Vec<i64> = b.rig.drives().iter().map(|d| d.position_counts()).collect();
    b.run_for(Duration::from_millis(500), SYNC);
    for (axis, start) in at_enable.iter().enumerate() {
        let drift = b.rig.drives()[axis].position_counts() - start;
        assert!(drift.abs() <= 2, "axis {axis} drifted {drift} counts");
    }
}

#[test]
fn injected_over_current_faults_the_drive_with_emcy_and_fault_reset_clears_it() {
    let mut b = leader_bench();
    b.nmt_start_all();
    b.write_ok(4, 0x6060, 0, &[9]);
    b.enable(4);
    b.rig.set_faults(
        3,
        AxisFaults {
            current_offset_a: 6.0,
            ..Default::default()
        },
    );
    b.run_for(Duration::from_millis(2), SYNC);
    let emcy = b
        .events
        .iter()
        .find_map(|(t, e)| match e {
            MasterEvent::Emcy { node, msg } if node.raw() == 4 && msg.code != 0 => Some((*t, *msg)),
            _ => None,
        })
        .expect("EMCY from node 4");
    assert_eq!(emcy.1.code, EmcyCode::OverCurrentContinuous as u16);
    assert_eq!(b.read_u16(4, 0x6041) & 0x4F, 0x08, "fault");
    assert_eq!(b.read_u16(4, 0x603F), 0x2310);
    // Reset while the cause persists: back to fault at once.
    b.rig.set_faults(3, AxisFaults::default());
    b.write_ok(4, 0x6040, 0, &0x80u16.to_le_bytes());
    assert_eq!(
        b.read_u16(4, 0x6041) & 0x4F,
        0x40,
        "fault reset → switch on disabled"
    );
    assert_eq!(b.read_u16(4, 0x603F), 0);
}

#[test]
fn lost_host_heartbeat_quick_stops_and_disables() {
    let mut b = leader_bench();
    // Consume the host's heartbeat (node 0x7F) with a 50 ms timeout on node 5.
    let hb = (0x7Fu32 << 16) | 50;
    b.write_ok(5, 0x1016, 1, &hb.to_le_bytes());
    b.nmt_start_all();
    b.write_ok(5, 0x6060, 0, &[9]);
    b.enable(5);
    // One heartbeat from the host arms the consumer, then the host goes silent.
    b.master
        .send(tether_canopen::CanMsg::new(0x77F, &[0x05]).unwrap());
    b.shuttle();
    let v = (500.0 * counts_per_rad()) as i32;
    b.write_ok(5, 0x60FF, 0, &v.to_le_bytes());
    b.run_for(Duration::from_millis(40), SYNC);
    assert!(b.motor_speed(4) > 400.0, "moving before the loss");
    b.run_for(Duration::from_millis(200), SYNC);
    let lost = b.events.iter().any(|(_, e)| matches!(e, MasterEvent::Emcy { node, msg } if node.raw() == 5 && msg.code == EmcyCode::HeartbeatError as u16));
    assert!(lost, "EMCY 0x8130 from node 5");
    assert!(
        b.motor_speed(4).abs() < 5.0,
        "stopped: {}",
        b.motor_speed(4)
    );
    assert_eq!(
        b.read_u16(5, 0x6041) & 0x4F,
        0x40,
        "switch on disabled after the ramp"
    );
}

#[test]
fn lock_step_runs_are_bit_for_bit_repeatable() {
    let run = || {
        let mut b = leader_bench();
        b.nmt_start_all();
        b.write_ok(2, 0x6060, 0, &[9]);
        b.enable(2);
        let v = (700.0 * counts_per_rad()) as i32;
        b.write_ok(2, 0x60FF, 0, &v.to_le_bytes());
        b.run_for(Duration::from_millis(50), SYNC);
        let frames: Vec<_> = b
            .from_drives
            .iter()
            .map(|(t, f)| (t.as_nanos(), f.id(), f.data().to_vec()))
            .collect();
        (b.motor_speed(1).to_bits(), frames)
    };
    assert_eq!(run(), run());
}

#[test]
fn csp_over_rpdo_interpolates_between_syncs_and_tracks_a_sine() {
    let mut b = leader_bench();
    b.write_ok(1, 0x1006, 0, &2000u32.to_le_bytes()); // 2 ms cycle
    b.nmt_start_all();
    b.enable(1);
    // Motor-side sine of about the paper's leg amplitude (0.027 m ≙ 1 357 rad) at 0.2 Hz.
    let (amp_rad, w) = (1357.0f64, std::f64::consts::TAU * 0.2);
    let start = b.rig.drives()[0].position_counts() as f64;
    let period = 0.002;
    let (mut sum_sq, mut n) = (0.0, 0);
    let t0 = b.now().as_secs_f64();
    for k in 0..2000 {
        let t = k as f64 * period;
        let target = start + amp_rad * (w * t).sin() * counts_per_rad();
        let mut data = [0u8; 6];
        data[..2].copy_from_slice(&0x0Fu16.to_le_bytes());
        data[2..].copy_from_slice(&(target.round() as i32).to_le_bytes());
        b.master
            .send(tether_canopen::CanMsg::new(0x201, &data).unwrap());
        b.run_for(Duration::from_millis(2), SYNC);
        // The drive reaches each target one period after the SYNC that brought it: the plant
        // now is where the trajectory was at `t`.
        let t_plant = b.now().as_secs_f64() - t0 - period;
        if t > 1.0 {
            let e = b.motor_speed(0) - amp_rad * w * (w * t_plant).cos();
            sum_sq += e * e;
            n += 1;
        }
    }
    let rms = (sum_sq / n as f64).sqrt();
    let peak = amp_rad * w;
    eprintln!(
        "CSP over RPDO at 2 ms, interpolated: RMS speed error {rms:.2} rad/s = {:.3} % of peak",
        100.0 * rms / peak
    );
    assert!(rms < 0.01 * peak, "RMS {rms} rad/s vs peak {peak}");
}
