//! Drive profiles at bring-up, against six real drive firmwares on the in-process bus: the
//! simulated drive passes its own profile (`profiles/tether-sim.toml`); the maxon EPOS4
//! profile is refused before any frame for what Tether cannot drive, and, with those parts
//! set aside, against the simulated drive for its identity; a required object the drive
//! lacks, a PDO layout beyond the profile's limits and a mapping entry the drive refuses
//! each stop bring-up with an error that names the key, the node and the values. Nothing
//! is enabled in any case.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use tether_canopen::sdo::ObjectAddr;
use tether_canopen::CanMsg;
use tether_drivers::cia402::profile::{ObjectRef, VelocityUnit};
use tether_drivers::cia402::{
    bring_up, BringUpError, Cia402Rig, DriveProfile, PdoLayout, RigBusConfig, Step,
};
use tether_drivers::{BusError, BusStats, CanAnyFrame, CanBus, Received};
use tether_firmware_sim::sim::stepped::SteppedBus;
use tether_hal::axis::{DriveState, MotorDrive};
use tether_hal::cycle::ControlCycle;
use tether_models::stewart::LeaderPlant;
use tether_tests::sim::{leader_config, leader_sim, stepped, stepped_clock, with_rig};

fn profile(file: &str) -> DriveProfile {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../profiles")
        .join(file);
    DriveProfile::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

type Bus = Arc<SteppedBus<LeaderPlant>>;

struct Setup {
    /// The host's end, and the simulator behind it.
    bus: Bus,
    config: RigBusConfig,
}

/// The leader rig with `profile`.
fn setup(profile: DriveProfile) -> Setup {
    let rig = leader_sim();
    let mut config = leader_config(rig.plant());
    config.profile = Some(profile);
    Setup {
        bus: stepped(rig),
        config,
    }
}

async fn refused_over<B: CanBus>(s: &Setup, host: B) -> BringUpError {
    match bring_up(host, s.config.clone(), stepped_clock(&s.bus)).await {
        Err(e) => e,
        Ok(_) => panic!("bring-up accepted a drive or configuration the profile refuses"),
    }
}

async fn refused(s: &Setup) -> BringUpError {
    refused_over(s, s.bus.clone()).await
}

/// The drives still hold their own default mapping (RPDO1 = controlword + target).
fn untouched(s: &Setup) {
    with_rig(&s.bus, |r| {
        for d in r.drives() {
            assert_eq!(d.node().od().read_u32(0x1600, 1).unwrap(), 0x6040_0010);
            assert_eq!(
                d.node().od().read_u32(0x1006, 0).unwrap(),
                0,
                "no cycle period"
            );
        }
    });
}

/// The host's end with a drive that cannot map dummies on the bus: it sees each request
/// before the simulated drive and answers node 2's write of RPDO1 entry 1 (its dummy)
/// with abort 0x06040041 "object cannot be mapped"; the simulated drive's own answer
/// comes after.
struct Refuser {
    inner: Bus,
    /// Its aborts, ahead of whatever the simulator answers.
    answers: Mutex<VecDeque<Received>>,
}

impl Refuser {
    fn sees(&self, f: &CanAnyFrame) {
        let Some(m) = CanMsg::from_frame(f) else {
            return;
        };
        let d = m.data();
        if m.id() == 0x602 && d.len() == 8 && d[0] == 0x23 && d[1..4] == [0x00, 0x16, 1] {
            let abort = 0x0604_0041u32.to_le_bytes();
            let mut out = [0x80, 0x00, 0x16, 1, 0, 0, 0, 0];
            out[4..].copy_from_slice(&abort);
            let frame: CanAnyFrame = CanMsg::new(0x582, &out).unwrap().to_frame().unwrap();
            let rx = Received {
                frame,
                timestamp: tether_drivers::Clock::now(&self.inner.clock()),
                seq: 0,
                kernel_time: None,
            };
            self.answers.lock().unwrap().push_back(rx);
        }
    }

    fn answer(&self) -> Option<Received> {
        self.answers.lock().unwrap().pop_front()
    }
}

impl CanBus for Refuser {
    async fn send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        self.sees(frame);
        self.inner.send(frame).await
    }
    fn try_send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        self.sees(frame);
        self.inner.try_send(frame)
    }
    async fn recv(&self) -> Result<Received, BusError> {
        match self.answer() {
            Some(rx) => Ok(rx),
            None => self.inner.recv().await,
        }
    }
    fn try_recv(&self) -> Result<Option<Received>, BusError> {
        match self.answer() {
            Some(rx) => Ok(Some(rx)),
            None => self.inner.try_recv(),
        }
    }
    fn stats(&self) -> BusStats {
        self.inner.stats()
    }
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn supports_fd(&self) -> bool {
        self.inner.supports_fd()
    }
    fn settled(&self) -> bool {
        self.answers.lock().unwrap().is_empty() && self.inner.settled()
    }
}

#[tokio::test(start_paused = true)]
async fn the_simulated_drive_passes_its_own_profile() {
    let s = setup(profile("tether-sim.toml"));
    let mut rig: Cia402Rig<Bus> = bring_up(s.bus.clone(), s.config.clone(), stepped_clock(&s.bus))
        .await
        .unwrap_or_else(|e| panic!("{e}"));
    for a in rig.axes() {
        assert_eq!(a.status().state, DriveState::Disabled, "nothing enabled");
    }
    // Configured as without a profile: 0x1006 written, packed mapping in place.
    let d = rig.sdo_read(1, 0x1006, 0).await.unwrap();
    assert_eq!(d.as_u32(), Some(2000));
    let d = rig.sdo_read(1, 0x1600, 1).await.unwrap();
    assert_eq!(d.as_u32(), Some(0x0004_0020), "node 2 maps [dummy, target]");
}

#[tokio::test(start_paused = true)]
async fn the_epos4_profile_is_refused_before_any_frame_for_what_tether_cannot_drive() {
    let epos = profile("maxon-epos4.toml");
    // The packed layout pairs targets with dummy entries, which EPOS4 cannot map.
    let mut s = setup(epos.clone());
    let before = s.bus.wire_stats().tx_frames;
    let e = refused(&s).await;
    let msg = e.to_string();
    eprintln!("{msg}");
    assert!(
        matches!(&e, BringUpError::Profile { step: Step::ProfileCheck, key, node: Some(1), .. }
            if key == "pdo.dummy_mapping"),
        "{e:?}"
    );
    assert!(msg.contains("RPDO1 entry 2 = 0x0004:0"), "{msg}");
    assert!(msg.contains("drive profile `maxon-epos4`"), "{msg}");
    // Per node, TPDO2 maps the current 0x6078, which EPOS4 does not have.
    s.config.layout = PdoLayout::PerNode;
    let e = refused(&s).await;
    eprintln!("{e}");
    assert!(
        matches!(&e, BringUpError::Profile { key, .. } if key == "objects.required"),
        "{e:?}"
    );
    assert!(e.to_string().contains("TPDO2 entry 2 = 0x6078:0"), "{e}");
    // And its velocities are rpm: refused rather than mis-scaled.
    let mut p = epos;
    p.objects.required.push("0x6078:0".parse().unwrap());
    s.config.profile = Some(p);
    let e = refused(&s).await;
    let msg = e.to_string();
    eprintln!("{msg}");
    assert!(
        matches!(&e, BringUpError::Profile { key, node: None, .. } if key == "units.velocity"),
        "{e:?}"
    );
    assert!(
        msg.contains("expected counts_per_s") && msg.contains("found rpm"),
        "{msg}"
    );
    assert_eq!(
        s.bus.wire_stats().tx_frames,
        before,
        "not one frame was sent"
    );
    untouched(&s);
}

#[tokio::test(start_paused = true)]
async fn the_epos4_profile_against_the_simulated_drive_is_refused_naming_the_identity() {
    // EPOS4 as if Tether could scale its rpm and had its current object: what is left to
    // tell it from the simulated drive is what the drive reports.
    let mut p = profile("maxon-epos4.toml");
    p.units.velocity = VelocityUnit::CountsPerS;
    p.objects
        .required
        .push(ObjectRef(ObjectAddr::new(0x6078, 0)));
    let mut s = setup(p);
    s.config.layout = PdoLayout::PerNode;
    let e = refused(&s).await;
    let msg = e.to_string();
    eprintln!("{msg}");
    assert!(
        matches!(&e, BringUpError::Profile { step: Step::Identity, node: Some(1), key, .. }
            if key == "identity.vendor_id"),
        "{e:?}"
    );
    assert!(msg.contains("rig bus `leader`, node 1"), "{msg}");
    assert!(
        msg.contains("expected vendor id 0x000000FB, product code 0x60500000 or"),
        "{msg}"
    );
    assert!(
        msg.contains("found vendor id 0x54455448, product code 0x00000402"),
        "{msg}"
    );
    untouched(&s);
}

#[tokio::test(start_paused = true)]
async fn a_required_object_the_drive_lacks_is_refused_naming_the_object() {
    let mut p = profile("tether-sim.toml");
    // EPOS4's interpolation time period: the simulated drive has 0x1006 instead.
    p.objects.required.push("0x60C2:1".parse().unwrap());
    let s = setup(p);
    let e = refused(&s).await;
    let msg = e.to_string();
    eprintln!("{msg}");
    assert!(
        matches!(&e, BringUpError::Profile { step: Step::RequiredObjects, key, node: Some(1), .. }
            if key == "objects.required"),
        "{e:?}"
    );
    assert!(msg.contains("expected object 0x60C2:1 to exist"), "{msg}");
    assert!(msg.contains("found abort 0x06020000"), "{msg}");
    untouched(&s);
}

#[tokio::test(start_paused = true)]
async fn a_layout_beyond_the_profile_limits_is_refused_before_any_frame() {
    for (limit, key, found) in [
        (1u8, "pdo.max_entries", "RPDO1 maps 2"),
        (4, "pdo.max_bytes", "RPDO1 carries 8"),
    ] {
        let mut p = profile("tether-sim.toml");
        if key == "pdo.max_entries" {
            p.pdo.max_entries = limit;
        } else {
            p.pdo.max_bytes = limit;
        }
        let s = setup(p);
        let before = s.bus.wire_stats().tx_frames;
        let e = refused(&s).await;
        let msg = e.to_string();
        eprintln!("{msg}");
        assert!(
            matches!(&e, BringUpError::Profile { step: Step::ProfileCheck, key: k, .. } if k == key),
            "{e:?}"
        );
        assert!(msg.contains(found), "{msg}");
        assert_eq!(
            s.bus.wire_stats().tx_frames,
            before,
            "refused before any frame"
        );
    }
}

#[tokio::test(start_paused = true)]
async fn a_mapping_entry_the_drive_refuses_is_a_profile_mismatch_naming_pdo_entry_and_code() {
    // A stand-in for a drive without dummy mapping ([`Refuser`]).
    let s = setup(profile("tether-sim.toml"));
    let refuser = Refuser {
        inner: s.bus.clone(),
        answers: Mutex::default(),
    };
    let e = refused_over(&s, refuser).await;
    let msg = e.to_string();
    eprintln!("{msg}");
    assert!(
        matches!(&e, BringUpError::Profile { step: Step::PdoMapping, key, node: Some(2), .. }
            if key == "pdo"),
        "{e:?}"
    );
    assert!(
        msg.contains("expected the drive to accept RPDO1 entry 1 = 0x0004:0 (32 bits)"),
        "{msg}"
    );
    assert!(
        msg.contains("found abort 0x06040041 (object cannot be mapped to the PDO)"),
        "{msg}"
    );
    // The CiA 301 procedure cleared the count first: the refused PDO stays unmapped.
    let count = with_rig(&s.bus, |r| r.drives()[1].node().od().read_u8(0x1600, 0)).unwrap();
    assert_eq!(count, 0);
}

#[tokio::test(start_paused = true)]
async fn a_sync_period_between_two_loop_steps_is_refused_before_any_frame() {
    // The simulated drive's profile says its loops step at 100 µs; the drive itself would
    // refuse 0x1006 = 2050 at bring-up, the profile does so before anything is sent.
    let p = profile("tether-sim.toml");
    assert_eq!(p.sync.cycle_period_step_us, Some(100));
    let mut s = setup(p);
    s.config.cycle_period_us = 2050;
    let before = s.bus.wire_stats().tx_frames;
    let e = refused(&s).await;
    let msg = e.to_string();
    eprintln!("{msg}");
    assert!(
        matches!(&e, BringUpError::Profile { step: Step::ProfileCheck, key, node: None, .. }
            if key == "sync.cycle_period_step_us"),
        "{e:?}"
    );
    assert!(
        msg.contains("whole number of 100 µs") && msg.contains("cycle_period_us = 2050"),
        "{msg}"
    );
    assert_eq!(
        s.bus.wire_stats().tx_frames,
        before,
        "refused before any frame"
    );
    untouched(&s);
}
