//! The firmware's CANopen face after NMT commands and at power-on, frame by frame (the
//! python `canopen` regression tests of the same defects are in
//! `tests/python/test_canopen_defects.py`).

use tether_canopen::cia402::State402;
use tether_canopen::nmt::{self, NmtCommand, Target};
use tether_canopen::od::{DefaultValue, Value};
use tether_canopen::pdo::COB_NO_RTR;
use tether_canopen::{CanMsg, NodeId};
use tether_hal::Instant;

use super::board::{Board, SensorFault};
use super::objects::{power_on_values, DRIVE_OBJECTS};
use super::{DriveFirmware, DriveParams};
use crate::sim::config::{RigKind, SimRigConfig};

/// A motor at rest on a healthy supply.
struct Still;

impl Board for Still {
    fn set_duty(&mut self, duty: f32) -> f32 {
        duty
    }
    fn enable_bridge(&mut self, _on: bool) {}
    fn encoder_count(&mut self) -> Result<u32, SensorFault> {
        Ok(0)
    }
    fn counts_per_revolution(&self) -> u32 {
        4096
    }
    fn current_a(&mut self) -> Result<f32, SensorFault> {
        Ok(0.0)
    }
    fn supply_v(&mut self) -> Result<f32, SensorFault> {
        Ok(24.0)
    }
}

fn ms(n: u64) -> Instant {
    Instant::from_micros(1000 * n)
}

fn leader_params() -> DriveParams {
    SimRigConfig::builtin(RigKind::Leader)
        .expect("rigs/leader-sim.toml is valid")
        .file
        .axis_params()
        .expect("one [drive] table")[0]
}

fn drive() -> DriveFirmware<Still> {
    let mut fw = DriveFirmware::new(NodeId::new(1).unwrap(), leader_params(), Still).unwrap();
    fw.boot(Instant::ZERO);
    while fw.poll_transmit::<CanMsg>().is_some() {}
    fw
}

fn nmt_command(fw: &mut DriveFirmware<Still>, now: Instant, cmd: NmtCommand) -> Vec<CanMsg> {
    fw.handle_frame(now, &nmt::encode_command(cmd, Target::All));
    std::iter::from_fn(|| fw.poll_transmit::<CanMsg>()).collect()
}

fn od_statusword(fw: &DriveFirmware<Still>) -> u16 {
    fw.node().od().read_u16(0x6041, 0).unwrap()
}

/// SDO download of a controlword (expedited, 2 bytes), as a master sends it.
fn controlword(fw: &mut DriveFirmware<Still>, now: Instant, cw: u16) {
    let [lo, hi] = cw.to_le_bytes();
    let req = CanMsg::new(0x601, &[0x2B, 0x40, 0x60, 0x00, lo, hi, 0, 0]).unwrap();
    fw.handle_frame(now, &req);
    while fw.poll_transmit::<CanMsg>().is_some() {}
}

#[test]
fn after_reset_node_the_drive_is_switch_on_disabled_and_says_so() {
    let mut fw = drive();
    let booted = od_statusword(&fw);
    assert_eq!(
        booted & 0x4F,
        0x40,
        "Switch on disabled after boot: {booted:#06x}"
    );
    for (step, now_ms) in [(0, 10), (1, 20)] {
        let now = ms(now_ms);
        // From Switch on disabled (the statusword the reset must restore is the same one)
        // and, the second time, from Operation enabled.
        if step == 1 {
            for cw in [0x06, 0x07, 0x0F] {
                controlword(&mut fw, now, cw);
            }
            assert_eq!(fw.state(), State402::OperationEnabled);
        }
        let out = nmt_command(&mut fw, now, NmtCommand::ResetNode);
        assert!(
            out.iter().any(|f| f.id() == 0x701 && f.data() == [0]),
            "boot-up after reset node: {out:?}"
        );
        assert_eq!(fw.state(), State402::SwitchOnDisabled);
        assert_eq!(
            od_statusword(&fw),
            booted,
            "0x6041 after reset node (step {step})"
        );
        assert_eq!(fw.statusword(), booted);
        assert_eq!(fw.node().od().read_i8(0x6061, 0), Ok(8), "CSP displayed");
    }
    // And the CiA 402 walk works from there.
    let now = ms(30);
    controlword(&mut fw, now, 0x06);
    assert_eq!(od_statusword(&fw) & 0x6F, 0x21, "Ready to switch on");
}

#[test]
fn after_reset_node_the_stored_parameters_are_back() {
    let mut fw = drive();
    let params = *fw.params();
    // Overwrite one of them by SDO (0x6066, following error time out, 2 bytes).
    let req = CanMsg::new(0x601, &[0x2B, 0x66, 0x60, 0x00, 0x07, 0x00, 0, 0]).unwrap();
    fw.handle_frame(ms(1), &req);
    while fw.poll_transmit::<CanMsg>().is_some() {}
    assert_eq!(fw.node().od().read_u16(0x6066, 0), Ok(7));
    nmt_command(&mut fw, ms(2), NmtCommand::ResetNode);
    for (index, sub, v) in power_on_values(&params) {
        let got = fw.node().od().get(index, sub).unwrap();
        assert_eq!(got, v, "0x{index:04X}:{sub}");
    }
}

#[test]
fn every_tpdo_cob_id_says_no_rtr_at_power_on_and_after_a_write() {
    for d in DRIVE_OBJECTS
        .iter()
        .filter(|d| (0x1800..=0x1803).contains(&d.index) && d.sub == 1)
    {
        let DefaultValue::NodeIdPlus(base) = d.default else {
            panic!("0x{:04X}:1 is $NODEID-relative", d.index)
        };
        assert_ne!(base & COB_NO_RTR, 0, "0x{:04X}:1 default", d.index);
    }
    let mut fw = drive();
    // A master that disables TPDO1 with bit 30 clear: stored with bit 30 set.
    let raw = 0x8000_0181u32.to_le_bytes();
    let req = CanMsg::new(
        0x601,
        &[0x23, 0x00, 0x18, 0x01, raw[0], raw[1], raw[2], raw[3]],
    );
    fw.handle_frame(ms(1), &req.unwrap());
    let answer: Vec<CanMsg> = std::iter::from_fn(|| fw.poll_transmit::<CanMsg>()).collect();
    assert_eq!(answer.len(), 1);
    assert_eq!(answer[0].data()[0], 0x60, "download confirmed: {answer:?}");
    assert_eq!(
        fw.node().od().get(0x1800, 1),
        Ok(Value::U32(0xC000_0181)),
        "bit 30 stays set"
    );
}
