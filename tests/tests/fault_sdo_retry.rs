//! Fault matrix, "frames dropped" at bring-up: a timed-out SDO transfer is sent again, up to
//! `sdo_retries` (2) times, and counted; a drive that stays silent fails bring-up after
//! exactly `sdo_retries + 1` attempts, naming bus, node, step and object; an abort is an
//! answer and is never retried; a lost boot-up or NMT start is sent again the same way.
//! Six real drive firmwares behind the lock-step stepper; the frames are lost or replaced
//! at the host's end ([`Tap`]), so each test says exactly which. The tap never says the
//! bus is settled, so each SDO time-out runs its course on tokio's (paused) clock.

mod fault_bench;

use std::future::Future;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tether_canopen::sdo::{ObjectAddr, SdoFailure};
use tether_canopen::CanMsg;
use tether_drivers::cia402::{bring_up, BringUpError, Cia402Rig, RigBusConfig, Step};
use tether_drivers::{BusError, BusStats, CanAnyFrame, CanBus, Received};
use tether_firmware_sim::sim::stepped::SteppedBus;
use tether_hal::axis::{DriveState, MotorDrive};
use tether_hal::cycle::ControlCycle;
use tether_models::stewart::LeaderPlant;
use tether_tests::sim::{leader_config, leader_sim, stepped, stepped_clock, with_rig};

/// The drive whose frames the tests touch (axis 2).
const NODE: u8 = 3;

/// What happens to the frames a [`Tap`] matches.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Fault {
    /// Nothing.
    None,
    /// The first `n` SDO answers of [`NODE`] about `addr` (any object: `None`) are lost.
    LoseAnswers { addr: Option<ObjectAddr>, n: u32 },
    /// The first SDO request to [`NODE`] about `addr` is lost on its way.
    LoseRequest { addr: ObjectAddr },
    /// The first SDO answer of [`NODE`] becomes an abort with this code.
    AbortFirst(u32),
    /// Every boot-up of [`NODE`] is lost until the host has sent `n` reset-communication
    /// commands (the boot-ups that answer the first `n - 1`, and any before).
    LoseBootUpsUntilReset(u32),
    /// The first NMT start to all nodes never reaches [`NODE`] (the tap sends it to each
    /// of the others instead).
    LoseFirstStart,
}

type Bus = Arc<SteppedBus<LeaderPlant>>;

/// The host's end with a fault, logging the SDO requests to [`NODE`].
struct Tap {
    inner: Bus,
    fault: Fault,
    hits: AtomicU32,
    /// Reset-communication commands sent that reach [`NODE`].
    resets: AtomicU32,
    /// (command specifier, object) of every SDO frame the host sent to [`NODE`].
    requests: Arc<Mutex<Vec<(u8, ObjectAddr)>>>,
}

fn msg_of(f: &CanAnyFrame) -> Option<CanMsg> {
    CanMsg::from_frame(f)
}

fn addr_of(m: &CanMsg) -> ObjectAddr {
    let d = m.padded();
    ObjectAddr::new(u16::from_le_bytes([d[1], d[2]]), d[3])
}

impl Tap {
    fn hit(&self, limit: u32) -> bool {
        self.hits.fetch_add(1, Ordering::Relaxed) < limit
    }

    /// What becomes of a received frame: `None` lost, or the frame to deliver.
    fn incoming(&self, rx: Received) -> Option<Received> {
        let Some(m) = msg_of(&rx.frame) else {
            return Some(rx);
        };
        let answer = m.id() == 0x580 + u16::from(NODE);
        match self.fault {
            Fault::LoseAnswers { addr, n }
                if answer && addr.is_none_or(|a| a == addr_of(&m)) && self.hit(n) =>
            {
                None
            }
            Fault::AbortFirst(code) if answer && self.hit(1) => {
                let mut d = m.padded();
                d[0] = 0x80;
                d[4..].copy_from_slice(&code.to_le_bytes());
                let frame = CanMsg::new(m.id(), &d)?.to_frame()?;
                Some(Received { frame, ..rx })
            }
            Fault::LoseBootUpsUntilReset(n)
                if m.id() == 0x700 + u16::from(NODE)
                    && m.data() == [0]
                    && self.resets.load(Ordering::Relaxed) < n =>
            {
                None
            }
            _ => Some(rx),
        }
    }

    /// Whether a frame the host sends is lost.
    fn outgoing_lost(&self, f: &CanAnyFrame) -> bool {
        let Some(m) = msg_of(f) else { return false };
        let to_node = [0, NODE].contains(&m.data().get(1).copied().unwrap_or(0xFF));
        if m.id() == 0 && m.data().first() == Some(&0x82) && to_node {
            self.resets.fetch_add(1, Ordering::Relaxed);
        }
        if m.id() == 0x600 + u16::from(NODE) {
            let d = m.padded();
            self.requests.lock().unwrap().push((d[0] >> 5, addr_of(&m)));
            if let Fault::LoseRequest { addr } = self.fault {
                return d[0] >> 5 != 4 && addr_of(&m) == addr && self.hit(1);
            }
        }
        false
    }

    /// The first NMT start to all nodes goes out to every node but [`NODE`] (as if that one
    /// missed it on the wire).
    fn start_without_node(&self, f: &CanAnyFrame) -> Option<Vec<CanAnyFrame>> {
        let m = msg_of(f)?;
        let is_start_all = m.id() == 0 && m.data() == [0x01, 0];
        if self.fault != Fault::LoseFirstStart || !is_start_all || !self.hit(1) {
            return None;
        }
        let each = (1..=6u8)
            .filter(|&n| n != NODE)
            .filter_map(|n| CanMsg::new(0, &[0x01, n])?.to_frame())
            .collect();
        Some(each)
    }
}

impl CanBus for Tap {
    fn send(&self, frame: &CanAnyFrame) -> impl Future<Output = Result<(), BusError>> + Send {
        let lost = self.outgoing_lost(frame);
        let split = self.start_without_node(frame);
        let frame = *frame;
        async move {
            match (lost, split) {
                (true, _) => Ok(()),
                (false, Some(each)) => {
                    for f in each {
                        self.inner.send(&f).await?;
                    }
                    Ok(())
                }
                (false, None) => self.inner.send(&frame).await,
            }
        }
    }
    fn try_send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        if self.outgoing_lost(frame) {
            return Ok(());
        }
        match self.start_without_node(frame) {
            Some(each) => each.iter().try_for_each(|f| self.inner.try_send(f)),
            None => self.inner.try_send(frame),
        }
    }
    async fn recv(&self) -> Result<Received, BusError> {
        loop {
            if let Some(rx) = self.incoming(self.inner.recv().await?) {
                return Ok(rx);
            }
        }
    }
    fn try_recv(&self) -> Result<Option<Received>, BusError> {
        loop {
            match self.inner.try_recv()? {
                Some(rx) => {
                    if let Some(rx) = self.incoming(rx) {
                        return Ok(Some(rx));
                    }
                }
                None => return Ok(None),
            }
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
    // Not `settled`: bring-up's SDO retry counts a time-out only once its deadline has
    // passed on tokio's clock, which a wait cut short by a settled bus never moves.
}

struct Setup {
    bus: Bus,
    config: RigBusConfig,
    tap: Tap,
    requests: Arc<Mutex<Vec<(u8, ObjectAddr)>>>,
}

fn setup(fault: Fault) -> Setup {
    let rig = leader_sim();
    let config = leader_config(rig.plant());
    let bus = stepped(rig);
    let requests = Arc::new(Mutex::new(Vec::new()));
    let tap = Tap {
        inner: bus.clone(),
        fault,
        hits: AtomicU32::new(0),
        resets: AtomicU32::new(0),
        requests: requests.clone(),
    };
    Setup {
        bus,
        config,
        tap,
        requests,
    }
}

/// Bring the rig up; the outcome, how long it took (on tokio's paused clock), and the
/// bus with its simulator.
async fn up(s: Setup) -> (Result<Cia402Rig<Tap>, BringUpError>, Duration, Bus) {
    let t0 = tokio::time::Instant::now();
    let r = bring_up(s.tap, s.config, stepped_clock(&s.bus)).await;
    (r, t0.elapsed(), s.bus)
}

/// How many SDO requests (not aborts) the host sent to [`NODE`] about `addr`.
fn requests_for(log: &Mutex<Vec<(u8, ObjectAddr)>>, addr: ObjectAddr) -> usize {
    let log = log.lock().unwrap();
    log.iter().filter(|(cs, a)| *cs != 4 && *a == addr).count()
}

/// Client aborts "SDO protocol timed out" the host sent to [`NODE`].
fn timeout_aborts(log: &Mutex<Vec<(u8, ObjectAddr)>>) -> usize {
    log.lock()
        .unwrap()
        .iter()
        .filter(|(cs, _)| *cs == 4)
        .count()
}

fn retries_of(rig: &Cia402Rig<Tap>) -> (u64, Vec<u64>) {
    let s = rig.stats();
    (s.sdo_retries, s.sdo_retries_per_axis.clone())
}

#[tokio::test(start_paused = true)]
async fn a_lost_first_answer_is_retried_counted_and_bring_up_succeeds() {
    let device_type = ObjectAddr::new(0x1000, 0);
    let s = setup(Fault::LoseAnswers { addr: None, n: 1 });
    let log = s.requests.clone();
    let timeout = s.config.sdo_timeout();
    let (r, took, _sim) = up(s).await;
    let mut rig = r.expect("one lost answer is retried");
    let (total, per_axis) = retries_of(&rig);
    eprintln!("first SDO answer of node {NODE} lost: {total} retry, bring-up took {took:?}");
    assert_eq!(total, 1);
    assert_eq!(per_axis, [0, 0, 1, 0, 0, 0]);
    assert_eq!(requests_for(&log, device_type), 2, "0x1000 asked twice");
    assert_eq!(
        timeout_aborts(&log),
        1,
        "the drive is told (CiA 301 client abort)"
    );
    assert!(took >= timeout, "waited one SDO timeout: {took:?}");
    // The rig is whole: every axis disabled, and it cycles.
    for a in rig.axes() {
        assert_eq!(a.status().state, DriveState::Disabled);
    }
    let report = rig.cycle().await.expect("a cycle");
    assert_eq!(report.missing_feedback, 0);
}

#[tokio::test(start_paused = true)]
async fn a_write_whose_answer_is_lost_is_written_again_and_holds() {
    // The drive applied the heartbeat producer time; only its confirmation was lost.
    let producer = ObjectAddr::new(0x1017, 0);
    let s = setup(Fault::LoseAnswers {
        addr: Some(producer),
        n: 1,
    });
    let log = s.requests.clone();
    let want = s.config.heartbeat.drive_period_ms;
    let (r, _, sim) = up(s).await;
    let rig = r.expect("the write is retried");
    assert_eq!(retries_of(&rig).0, 1);
    assert_eq!(requests_for(&log, producer), 2);
    let held = with_rig(&sim, |r| r.drives()[2].node().od().read_u16(0x1017, 0));
    assert_eq!(held.unwrap(), want);
}

#[tokio::test(start_paused = true)]
async fn a_lost_request_is_sent_again() {
    let mode = ObjectAddr::new(0x6060, 0);
    let s = setup(Fault::LoseRequest { addr: mode });
    let log = s.requests.clone();
    let (r, _, _sim) = up(s).await;
    let rig = r.expect("the lost request is sent again");
    assert_eq!(retries_of(&rig).0, 1);
    assert_eq!(requests_for(&log, mode), 2);
}

#[tokio::test(start_paused = true)]
async fn a_silent_node_fails_after_exactly_retries_plus_one_attempts_naming_it() {
    let device_type = ObjectAddr::new(0x1000, 0);
    let s = setup(Fault::LoseAnswers {
        addr: None,
        n: u32::MAX,
    });
    let log = s.requests.clone();
    let (retries, timeout) = (s.config.sdo_retries, s.config.sdo_timeout());
    assert_eq!(retries, 2, "the default");
    let (r, took, _sim) = up(s).await;
    let Err(e) = r else {
        panic!("a node that never answers was accepted");
    };
    let text = e.to_string();
    eprintln!("{text} (after {took:?})");
    assert!(
        matches!(
            e,
            BringUpError::Sdo {
                node: NODE,
                step: Step::DeviceType,
                failure: SdoFailure::Timeout,
                retries: 2,
                ..
            }
        ),
        "{e:?}"
    );
    for part in [
        "rig bus `leader`",
        "node 3",
        "device type",
        "0x1000:0",
        "after 2 retries",
    ] {
        assert!(text.contains(part), "{part}: {text}");
    }
    let attempts = requests_for(&log, device_type);
    assert_eq!(attempts, usize::from(retries) + 1);
    // Each attempt waited its whole timeout, no more.
    let each = timeout * (u32::from(retries) + 1);
    assert!(
        took >= each && took < each + Duration::from_millis(50),
        "{took:?}"
    );
}

#[tokio::test(start_paused = true)]
async fn no_retries_configured_means_one_attempt() {
    let device_type = ObjectAddr::new(0x1000, 0);
    let mut s = setup(Fault::LoseAnswers { addr: None, n: 1 });
    s.config.sdo_retries = 0;
    let log = s.requests.clone();
    let (r, _, _sim) = up(s).await;
    let e = r.err().expect("nothing is retried");
    assert!(matches!(e, BringUpError::Sdo { retries: 0, .. }), "{e:?}");
    assert_eq!(requests_for(&log, device_type), 1);
}

#[tokio::test(start_paused = true)]
async fn an_abort_is_an_answer_and_is_not_retried() {
    let device_type = ObjectAddr::new(0x1000, 0);
    let s = setup(Fault::AbortFirst(0x0602_0000)); // object does not exist
    let log = s.requests.clone();
    let (r, took, _sim) = up(s).await;
    let Err(e) = r else {
        panic!("an aborted read was accepted");
    };
    let text = e.to_string();
    eprintln!("{text}");
    assert!(
        matches!(
            e,
            BringUpError::Sdo {
                node: NODE,
                failure: SdoFailure::ServerAbort(0x0602_0000),
                retries: 0,
                ..
            }
        ),
        "{e:?}"
    );
    assert!(
        text.contains("0x1000:0") && !text.contains("retr"),
        "{text}"
    );
    assert_eq!(requests_for(&log, device_type), 1, "asked once");
    assert_eq!(timeout_aborts(&log), 0);
    assert!(
        took < Duration::from_millis(50),
        "no timeout waited: {took:?}"
    );
}

#[tokio::test(start_paused = true)]
async fn a_lost_boot_up_resets_that_node_again() {
    let (r, took, _sim) = up(setup(Fault::LoseBootUpsUntilReset(2))).await;
    let rig = r.expect("the node is reset again");
    assert_eq!(rig.stats().nmt_retries, 1);
    assert_eq!(rig.stats().sdo_retries, 0);
    eprintln!("a lost boot-up: bring-up took {took:?}");
}

#[tokio::test(start_paused = true)]
async fn a_node_that_keeps_missing_its_boot_up_is_named_after_the_retries() {
    let (r, _, _sim) = up(setup(Fault::LoseBootUpsUntilReset(u32::MAX))).await;
    let e = r.err().expect("a node without boot-up was accepted");
    let text = e.to_string();
    eprintln!("{text}");
    assert!(
        matches!(&e, BringUpError::Silent { nodes, step: Step::ResetCommunication, retries: 2, .. }
            if nodes == &[NODE]),
        "{e:?}"
    );
    assert!(text.contains("after 2 retries"), "{text}");
}

#[tokio::test(start_paused = true)]
async fn a_lost_nmt_start_is_sent_again_to_that_node() {
    let (r, _, _sim) = up(setup(Fault::LoseFirstStart)).await;
    let mut rig = r.expect("NMT start is sent again");
    assert_eq!(rig.stats().nmt_retries, 1);
    let report = rig.cycle().await.expect("a cycle");
    assert_eq!(report.missing_feedback, 0, "node {NODE} is Operational");
}

#[tokio::test(start_paused = true)]
async fn a_clean_bus_needs_no_retry() {
    let (r, _, _sim) = up(setup(Fault::None)).await;
    let rig = r.expect("bring-up");
    assert_eq!((rig.stats().sdo_retries, rig.stats().nmt_retries), (0, 0));
}

/// Both rigs brought up while the simulators (tether-sim's runner, real time) lose `rate`
/// of the frames each way from boot on; the retries each rig needed.
async fn bring_up_through_loss(rate: f64) -> Vec<(&'static str, u64, u64, Vec<u64>)> {
    let b = fault_bench::Bench::try_new(fault_bench::Options {
        pacing: tether_drivers::cia402::Pacing::RealTime,
        sim: fault_bench::SimKind::RealTime { drop_rate: rate },
        ..fault_bench::Options::default()
    })
    .await
    .unwrap_or_else(|(rig, e)| panic!("{:.0} % loss: {rig} bring-up: {e}", rate * 100.0));
    [
        ("leader", b.leader.stats()),
        ("follower", b.follower.stats()),
    ]
    .into_iter()
    .map(|(name, s)| {
        (
            name,
            s.sdo_retries,
            s.nmt_retries,
            s.sdo_retries_per_axis.clone(),
        )
    })
    .collect()
}

#[tokio::test(start_paused = true)]
async fn bring_up_survives_one_percent_loss_from_boot_counting_its_retries() {
    let r = bring_up_through_loss(0.01).await;
    eprintln!("1 % loss from boot: (rig, SDO retries, NMT retries, per axis) {r:?}");
    // The loss is seeded: some frame of the ~150 SDO exchanges per rig is lost.
    assert!(r.iter().map(|x| x.1 + x.2).sum::<u64>() > 0, "{r:?}");
    for (name, sdo, _, per_axis) in &r {
        assert_eq!(per_axis.iter().sum::<u64>(), *sdo, "{name}");
    }
}

#[tokio::test(start_paused = true)]
async fn bring_up_survives_five_percent_loss_from_boot_counting_its_retries() {
    let r = bring_up_through_loss(0.05).await;
    eprintln!("5 % loss from boot: (rig, SDO retries, NMT retries, per axis) {r:?}");
    assert!(r.iter().all(|x| x.1 > 0), "{r:?}");
}
