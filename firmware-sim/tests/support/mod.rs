//! Test bench for the firmware-sim tests: a [`SimRig`] of either plant and a CANopen master
//! wired frame-to-frame on virtual time (quinn's `Pair::step`, for a master and six drives).
#![allow(dead_code)]

use tether_canopen::master::{Master, MasterEvent};
use tether_canopen::nmt::{NmtCommand, Target};
use tether_canopen::sdo::{ObjectAddr, SdoClientEvent};
use tether_canopen::{CanMsg, NodeId};
use tether_firmware_sim::drive::DriveParams;
use tether_firmware_sim::sim::config::{BuiltRig, RigKind, SimRigConfig};
use tether_firmware_sim::sim::rig::{RigSettings, SimRig};
use tether_hal::time::Duration;
use tether_hal::Instant;
use tether_models::plant::Plant;
use tether_models::puma::FollowerPlant;
use tether_models::stewart::{LeaderPlant, LeaderRig};

pub const COUNTS_PER_REV: u32 = 4096;

pub fn counts_per_rad() -> f64 {
    COUNTS_PER_REV as f64 / std::f64::consts::TAU
}

/// Stewart leg drive tuning, from `rigs/leader-sim.toml` (the figures
/// `tests/cascade_motor.rs` checks on one motor).
pub fn leader_params() -> DriveParams {
    // The committed rig description is the one source of this tuning.
    leader_description()
        .file
        .axis_params()
        .expect("rigs/leader-sim.toml has one [drive] table")[0]
}

/// Rig settings of the committed leader description: nodes 1–6, 100 µs physics, 24 V.
pub fn settings() -> RigSettings {
    leader_description().file.settings()
}

fn leader_description() -> SimRigConfig {
    SimRigConfig::builtin(RigKind::Leader).expect("rigs/leader-sim.toml is valid")
}

pub fn node(id: u8) -> NodeId {
    NodeId::new(id).unwrap()
}

/// The paper's leader plant with the committed leader drive tuning, on a bench.
pub fn leader_bench() -> Bench<LeaderPlant> {
    let plant = LeaderPlant::new(&LeaderRig::paper());
    Bench::new(SimRig::new(plant, leader_params(), settings()).unwrap())
}

/// The built-in follower rig.
pub fn follower() -> SimRig<FollowerPlant> {
    match SimRigConfig::builtin(RigKind::Follower)
        .unwrap()
        .build()
        .unwrap()
    {
        BuiltRig::Follower(r) => r,
        BuiltRig::Leader(_) => unreachable!(),
    }
}

/// The built-in leader rig.
pub fn leader() -> SimRig<LeaderPlant> {
    match SimRigConfig::builtin(RigKind::Leader)
        .unwrap()
        .build()
        .unwrap()
    {
        BuiltRig::Leader(r) => r,
        BuiltRig::Follower(_) => unreachable!(),
    }
}

pub struct Bench<P: Plant> {
    pub rig: SimRig<P>,
    pub master: Master<8>,
    pub events: Vec<(Instant, MasterEvent)>,
    /// Every frame the drives sent, with time.
    pub from_drives: Vec<(Instant, CanMsg)>,
}

impl<P: Plant> Bench<P> {
    /// `rig` booted, with a master that knows its nodes.
    pub fn new(mut rig: SimRig<P>) -> Self {
        let mut master = Master::new();
        for &id in &rig.settings().node_ids {
            master.add_node(node(id), None).unwrap();
        }
        rig.boot();
        let mut b = Bench {
            rig,
            master,
            events: Vec::new(),
            from_drives: Vec::new(),
        };
        b.shuttle();
        b
    }

    pub fn now(&self) -> Instant {
        self.rig.time()
    }

    /// Move frames both ways until nothing moves.
    pub fn shuttle(&mut self) {
        loop {
            let mut moved = false;
            while let Some(f) = self.master.poll_transmit::<CanMsg>() {
                self.rig.handle_frame(&f);
                moved = true;
            }
            let now = self.now();
            while let Some(f) = self.rig.poll_transmit::<CanMsg>() {
                self.from_drives.push((now, f));
                self.master.handle_frame(now, &f);
                moved = true;
            }
            while let Some(e) = self.master.poll_event() {
                self.events.push((now, e));
            }
            if !moved {
                break;
            }
        }
    }

    pub fn nmt_start_all(&mut self) {
        self.master.nmt(NmtCommand::Start, Target::All);
        self.shuttle();
    }

    fn sdo_outcome(&mut self, id: u8) -> SdoClientEvent {
        self.shuttle();
        let pos = self
            .events
            .iter()
            .rposition(|(_, e)| matches!(e, MasterEvent::Sdo { node: n, .. } if *n == node(id)))
            .expect("SDO answered");
        match self.events.remove(pos).1 {
            MasterEvent::Sdo { event, .. } => event,
            _ => unreachable!(),
        }
    }

    pub fn sdo_write(&mut self, id: u8, index: u16, sub: u8, data: &[u8]) -> SdoClientEvent {
        let now = self.now();
        self.master
            .sdo_write(now, node(id), ObjectAddr::new(index, sub), data)
            .unwrap();
        self.sdo_outcome(id)
    }

    pub fn sdo_read(&mut self, id: u8, index: u16, sub: u8) -> Result<Vec<u8>, SdoClientEvent> {
        let now = self.now();
        self.master
            .sdo_read(now, node(id), ObjectAddr::new(index, sub))
            .unwrap();
        match self.sdo_outcome(id) {
            SdoClientEvent::ReadDone { data, .. } => Ok(data.as_slice().to_vec()),
            other => Err(other),
        }
    }

    pub fn read_u16(&mut self, id: u8, index: u16) -> u16 {
        match self.sdo_read(id, index, 0) {
            Ok(d) => u16::from_le_bytes([d[0], d[1]]),
            Err(e) => panic!("read 0x{index:04X} of node {id}: {e:?}"),
        }
    }

    pub fn write_ok(&mut self, id: u8, index: u16, sub: u8, data: &[u8]) {
        match self.sdo_write(id, index, sub, data) {
            SdoClientEvent::WriteDone { .. } => {}
            other => panic!("write 0x{index:04X}:{sub} to node {id}: {other:?}"),
        }
    }

    /// Walk one drive to Operation enabled by SDO controlword writes (transitions 2, 3, 4).
    pub fn enable(&mut self, id: u8) {
        for cw in [0x06u16, 0x07, 0x0F] {
            self.write_ok(id, 0x6040, 0, &cw.to_le_bytes());
            self.run_for(Duration::from_millis(1), None);
        }
    }

    /// Simulate `d` with a SYNC every `sync_period` (or none).
    pub fn run_for(&mut self, d: Duration, sync_period: Option<Duration>) {
        let end = self.now() + d;
        match sync_period {
            None => {
                self.rig.advance_to(end);
                self.shuttle();
            }
            Some(p) => {
                while self.now() < end {
                    self.master.sync_now();
                    self.shuttle();
                    let t = (self.now() + p).min(end);
                    self.rig.advance_to(t);
                    self.shuttle();
                }
            }
        }
    }

    pub fn motor_speed(&self, axis: usize) -> f64 {
        self.rig.plant().motor_speed_rad_s(axis)
    }

    /// One SYNC cycle: RPDO1 (controlword 0x0F + target) to each listed node, SYNC, run
    /// one period.
    pub fn csp_cycle(&mut self, targets: &[(u8, i32)], period: Duration) {
        for &(id, target) in targets {
            let mut data = [0u8; 6];
            data[..2].copy_from_slice(&0x0Fu16.to_le_bytes());
            data[2..].copy_from_slice(&target.to_le_bytes());
            self.master
                .send(CanMsg::new(0x200 + u16::from(id), &data).unwrap());
        }
        self.master.sync_now();
        self.shuttle();
        let t = self.now() + period;
        self.rig.advance_to(t);
        self.shuttle();
    }
}
