//! The runners over an in-process bus, driven by a tiny scripted CANopen master: lock-step
//! determinism, the SYNC period from 0x1006 (and its fallback and absence), frame drops,
//! real time on tokio's clock.

mod support;

use std::time::Duration as StdDuration;

use tether_canopen::master::{Master, MasterEvent};
use tether_canopen::nmt::{NmtCommand, Target};
use tether_canopen::sdo::{ObjectAddr, SdoClientEvent};
use tether_drivers::{CanAnyFrame, CanBus, Clock, ManualClock, VirtualBus, VirtualEndpoint};
use tether_firmware_sim::sim::config::{BuiltRig, RigKind, SimRigConfig};
use tether_firmware_sim::sim::inprocess;
use tether_firmware_sim::sim::lockstep::{Events, LockStepOptions};
use tether_firmware_sim::sim::runner::{self, Mode, RunOptions, SimError, SimReport};
use tether_firmware_sim::sim::stepped::SteppedBus;
use tether_hal::can::{standard_raw, Frame};
use tether_hal::time::Duration;
use tether_hal::Instant;
use tether_models::stewart::LeaderPlant;

use support::{leader, node};

fn raw_id(f: &CanAnyFrame) -> u16 {
    standard_raw(f.id()).expect("standard ids only")
}

/// The scripted host: a CANopen master on an endpoint, logging what it receives.
struct Host<B: CanBus = VirtualEndpoint> {
    ep: B,
    master: Master<8>,
    clock: ManualClock,
    log: Vec<(u16, Vec<u8>)>,
    events: Vec<MasterEvent>,
}

impl<B: CanBus> Host<B> {
    fn new(ep: B, clock: ManualClock) -> Self {
        let mut master = Master::new();
        for id in 1..=6 {
            master.add_node(node(id), None).unwrap();
        }
        Host {
            ep,
            master,
            clock,
            log: Vec::new(),
            events: Vec::new(),
        }
    }

    async fn flush(&mut self) {
        while let Some(f) = self.master.poll_transmit::<CanAnyFrame>() {
            self.ep.send(&f).await.unwrap();
        }
    }

    async fn recv_one(&mut self) -> CanAnyFrame {
        let rx = tokio::time::timeout(StdDuration::from_secs(10), self.ep.recv())
            .await
            .expect("the simulator answers")
            .unwrap();
        self.log.push((raw_id(&rx.frame), rx.frame.data().to_vec()));
        self.master.handle_frame(self.clock.now(), &rx.frame);
        while let Some(e) = self.master.poll_event() {
            self.events.push(e);
        }
        rx.frame
    }

    async fn until(&mut self, mut done: impl FnMut(&CanAnyFrame) -> bool) {
        while !done(&self.recv_one().await) {}
    }

    async fn sdo_write(&mut self, id: u8, index: u16, sub: u8, data: &[u8]) {
        let now = self.clock.now();
        self.master
            .sdo_write(now, node(id), ObjectAddr::new(index, sub), data)
            .unwrap();
        self.flush().await;
        self.until(|f| raw_id(f) == 0x580 + u16::from(id)).await;
        match self.events.pop() {
            Some(MasterEvent::Sdo {
                event: SdoClientEvent::WriteDone { .. },
                ..
            }) => {}
            other => panic!("write 0x{index:04X}:{sub} to node {id}: {other:?}"),
        }
    }

    /// SYNC, then wait for the twelve synchronous TPDOs it triggers.
    async fn sync_cycle(&mut self) {
        self.master.sync_now();
        self.flush().await;
        let mut tpdos = 0;
        self.until(|f| {
            tpdos += usize::from(matches!(raw_id(f), 0x181..=0x186 | 0x281..=0x286));
            tpdos == 12
        })
        .await;
    }

    async fn boot_ups(&mut self) {
        let mut n = 0;
        self.until(|f| {
            n += usize::from((0x701..=0x706).contains(&raw_id(f)) && f.data() == [0]);
            n == 6
        })
        .await;
    }
}

struct Setup {
    host: Host,
    sim: inprocess::SimHandle<LeaderPlant>,
}

fn setup(opts: impl FnOnce(&mut RunOptions)) -> Setup {
    let clock = ManualClock::new(Instant::ZERO);
    let bus = VirtualBus::builder("leader").clock(clock.clone()).build();
    let sim_ep = bus.endpoint("sim");
    let host_ep = bus.endpoint("host");
    let mut o = RunOptions::new(Mode::LockStep);
    o.clock = Some(clock.clone());
    opts(&mut o);
    let sim = inprocess::spawn(leader(), sim_ep, o).unwrap();
    Setup {
        host: Host::new(host_ep, clock),
        sim,
    }
}

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_time()
        .build()
        .unwrap()
}

/// Where a lock-step runner takes its period from.
#[derive(Clone, Copy)]
enum Period {
    /// The host writes it to every drive's 0x1006, µs (whole physics steps: the drives
    /// refuse others).
    Od(u32),
    /// 0x1006 stays 0; the runner's fallback period, µs (any).
    Fallback(u32),
}

/// Bring-up (0x1006 as `period` says), leg 2 in CSV at 700 rad/s, then `cycles` SYNCs.
async fn script<B: CanBus>(host: &mut Host<B>, period: Period, cycles: usize) {
    host.boot_ups().await;
    if let Period::Od(period_us) = period {
        for id in 1..=6 {
            host.sdo_write(id, 0x1006, 0, &period_us.to_le_bytes())
                .await;
        }
    }
    host.master.nmt(NmtCommand::Start, Target::All);
    host.flush().await;
    host.sdo_write(2, 0x6060, 0, &[9]).await;
    for cw in [0x06u16, 0x07, 0x0F] {
        host.sdo_write(2, 0x6040, 0, &cw.to_le_bytes()).await;
    }
    let v = (700.0 * 4096.0 / std::f64::consts::TAU) as i32;
    host.sdo_write(2, 0x60FF, 0, &v.to_le_bytes()).await;
    for _ in 0..cycles {
        host.sync_cycle().await;
    }
}

/// [`script`] against the runner on its own thread (default options).
fn scripted_run(period_us: u32, cycles: usize) -> (Vec<(u16, Vec<u8>)>, SimReport) {
    let Setup { mut host, sim } = setup(|_| {});
    rt().block_on(script(&mut host, Period::Od(period_us), cycles));
    let report = sim.stop().unwrap();
    (host.log, report)
}

/// Every frame on the bus, the host's too: id, data, time stamp in µs.
type BusLog = Vec<(u16, Vec<u8>, u64)>;

/// [`script`] with the physics' frames held until the next SYNC ([`Events::AtNextSync`]):
/// the runner a task on the host's thread, or the rig stepped by the host itself behind a
/// [`SteppedBus`] (as in `tether demo`). Also returns what a monitor on the bus saw.
fn scripted_run_deferred(
    stepped: bool,
    period: Period,
    cycles: usize,
) -> (Vec<(u16, Vec<u8>)>, BusLog, SimReport) {
    use std::sync::{Arc, Mutex};
    use tether_drivers::virtual_bus::EndpointConfig;
    let fallback_period = match period {
        Period::Fallback(us) => Some(std::time::Duration::from_micros(u64::from(us))),
        Period::Od(_) => None,
    };
    let stamp = |rx: &tether_drivers::Received| {
        (
            raw_id(&rx.frame),
            rx.frame.data().to_vec(),
            rx.timestamp.as_nanos() / 1000,
        )
    };
    if stepped {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let tap = {
            let seen = seen.clone();
            Box::new(move |rx: &tether_drivers::Received| seen.lock().unwrap().push(stamp(rx)))
        };
        let opts = LockStepOptions {
            events: Events::AtNextSync,
            fallback_period,
            drop_rate: 0.0,
            drop_seed: 1,
        };
        let bus = Arc::new(SteppedBus::new("leader", leader(), opts, Some(tap)));
        let mut host = Host::new(bus.clone(), bus.clock());
        rt().block_on(script(&mut host, period, cycles));
        let outcome = bus.finish();
        outcome.result.unwrap();
        let rig = outcome.rig.expect("the rig did not panic");
        let report = SimReport {
            rig: rig.stats(),
            runner: outcome.stats,
            sim_time: rig.time(),
        };
        let seen = seen.lock().unwrap().clone();
        return (host.log, seen, report);
    }
    let clock = ManualClock::new(Instant::ZERO);
    let bus = VirtualBus::builder("leader").clock(clock.clone()).build();
    let sim_ep = bus.endpoint("sim");
    let monitor = bus.endpoint_with(
        "monitor",
        EndpointConfig {
            queue_capacity: Some(1 << 16),
            ..EndpointConfig::default()
        },
    );
    let mut host = Host::new(bus.endpoint("host"), clock.clone());
    let report = rt().block_on(async {
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let sim = tokio::spawn(async move {
            let mut opts = RunOptions::new(Mode::LockStep);
            opts.clock = Some(clock);
            opts.lock_step_events = Events::AtNextSync;
            opts.fallback_period = fallback_period;
            let stop = async {
                let _ = stop_rx.await;
            };
            let mut rig = leader();
            let (stats, r) = runner::run_with_stats(&mut rig, &sim_ep, &mut opts, stop).await;
            r.unwrap();
            SimReport {
                rig: rig.stats(),
                runner: stats,
                sim_time: rig.time(),
            }
        });
        script(&mut host, period, cycles).await;
        stop_tx.send(()).unwrap();
        sim.await.unwrap()
    });
    let mut seen = Vec::new();
    while let Some(rx) = monitor.try_recv().unwrap() {
        seen.push(stamp(&rx));
    }
    assert_eq!(
        monitor.stats().rx_overflows,
        0,
        "the monitor saw every frame"
    );
    (host.log, seen, report)
}

#[test]
fn lock_step_runs_give_identical_frame_logs() {
    let (log_a, report_a) = scripted_run(1000, 300);
    let (log_b, report_b) = scripted_run(1000, 300);
    assert!(log_a.len() > 300 * 12, "{} frames", log_a.len());
    let heartbeats = log_a
        .iter()
        .filter(|(id, d)| *id == 0x702 && d == &[0x05])
        .count();
    // At 100 and 200 ms; the one at 300 ms goes out after the last TPDOs the script
    // waits for.
    assert_eq!(heartbeats, 2, "operational heartbeats of node 2");
    assert_eq!(log_a, log_b, "same frames in, same frames out");
    assert_eq!(report_a, report_b, "same physics, bit for bit");
    assert!(
        report_a.rig.peak_motor_speed_rad_s > 600.0,
        "{:?}",
        report_a.rig
    );
}

#[test]
fn events_at_the_next_sync_keep_what_the_host_reads_and_fix_the_bus_order() {
    let (host_default, report_default) = scripted_run(1000, 300);
    let (host_inline, bus_inline, report_inline) =
        scripted_run_deferred(false, Period::Od(1000), 300);
    let (host_stepped, bus_stepped, report_stepped) =
        scripted_run_deferred(true, Period::Od(1000), 300);
    // The host reads the same frames in the same order: it stops reading once a cycle's
    // TPDOs are in, so the physics' frames waited for the next cycle anyway.
    assert_eq!(host_inline, host_default);
    assert_eq!(
        report_inline.rig, report_default.rig,
        "same physics, bit for bit"
    );
    // A runner task or stepped by the host: the same bus, frame for frame and stamp for
    // stamp.
    assert_eq!(host_stepped, host_inline);
    assert_eq!(bus_stepped, bus_inline);
    assert_eq!(report_stepped, report_inline);
    // Every heartbeat and EMCY is sent just after a SYNC (behind the held frames before
    // it), stamped with the SYNC's time, before that SYNC's TPDOs: never between the
    // host's RPDOs and its SYNC, which is where the race was.
    let mut checked = 0;
    // Bring-up (SDO requests, no SYNC yet) is over once the first SYNC is out.
    let first_sync_us = bus_inline.iter().find(|f| f.0 == 0x080).expect("SYNCs").2;
    let in_bring_up = |t: u64| t <= first_sync_us;
    let is_event = |id: u16| matches!(id, 0x081..=0x0FF | 0x701..=0x77F);
    let stop_flush_from = bus_inline
        .iter()
        .rposition(|f| !is_event(f.0))
        .expect("frames")
        + 1;
    for (i, (id, _, t)) in bus_inline.iter().enumerate() {
        if !is_event(*id) {
            continue;
        }
        let before = bus_inline[..i].iter().rev().find(|f| !is_event(f.0));
        match before {
            // Boot-ups, before anything else; answers to SDO requests in bring-up.
            None => {}
            Some((0x080, _, sync_t)) => {
                assert_eq!(sync_t, t, "stamped with the SYNC's time");
                checked += 1;
            }
            Some((0x600..=0x67F, _, _)) if in_bring_up(*t) => {}
            // What the last physics run queued goes out when the run stops.
            Some(_) if i >= stop_flush_from => {}
            Some(other) => panic!("frame {i} ({id:03X} at {t} µs) follows {other:?}"),
        }
    }
    let operational_heartbeats = bus_inline
        .iter()
        .filter(|(id, d, _)| (0x701..=0x706).contains(id) && d == &[0x05])
        .count();
    assert_eq!(
        operational_heartbeats,
        6 * 3,
        "at 100, 200 and 300 ms (at the stop)"
    );
    assert!(
        checked >= 6 * 2,
        "{checked} heartbeats right after their SYNC"
    );
    let stamps_monotonic = bus_inline.windows(2).all(|w| w[0].2 <= w[1].2);
    assert!(stamps_monotonic, "time stamps never go back");
}

#[test]
fn a_period_off_the_physics_step_stamps_frames_where_the_rig_is() {
    // 1.05 ms is ten and a half 100 µs steps: each SYNC's physics ends on a step, short
    // of the period, and the frames sent meanwhile carry that time, never a later one.
    // The drives refuse such a 0x1006 (and tether-sim such a --period-ms), but the
    // library's fallback period can still be one.
    let step_us = (support::settings().physics_step_s * 1e6).round() as u64;
    let (_, bus_inline, report_inline) = scripted_run_deferred(false, Period::Fallback(1050), 100);
    let (_, bus_stepped, report_stepped) = scripted_run_deferred(true, Period::Fallback(1050), 100);
    assert_eq!(bus_stepped, bus_inline);
    assert_eq!(report_stepped, report_inline);
    assert!(bus_inline.windows(2).all(|w| w[0].2 <= w[1].2), "monotonic");
    let syncs: Vec<u64> = bus_inline
        .iter()
        .filter(|f| f.0 == 0x080)
        .map(|f| f.2)
        .collect();
    assert_eq!(syncs.len(), 100);
    assert!(
        bus_inline.iter().all(|f| f.2 % step_us == 0),
        "every stamp on a physics step"
    );
    // Each SYNC comes when the rig has run its whole steps since the last one: ten, so a
    // period off the step runs short (the rig does not carry the half step over).
    assert!(
        syncs.windows(2).all(|w| w[1] - w[0] == 10 * step_us),
        "{:?}",
        &syncs[..8]
    );
}

#[test]
fn lock_step_advances_one_0x1006_period_per_sync() {
    let (_, report) = scripted_run(2000, 50);
    assert_eq!(report.sim_time, Instant::from_micros(100_000));
    assert_eq!(
        report.rig.steps, 1000,
        "20 physics steps of 100 µs per SYNC"
    );
    assert_eq!(report.runner.syncs, 50);
}

#[test]
fn lock_step_without_a_period_falls_back_or_stops_with_a_clear_error() {
    // No 0x1006, a fallback of 1.5 ms: 10 SYNCs are 15 ms.
    let Setup { mut host, sim } = setup(|o| o.fallback_period = Some(Duration::from_micros(1500)));
    rt().block_on(async {
        host.boot_ups().await;
        for _ in 0..10 {
            host.master.sync_now();
            host.flush().await;
        }
        host.sdo_write(1, 0x1017, 0, &100u16.to_le_bytes()).await; // a round trip: done
    });
    assert_eq!(sim.stop().unwrap().sim_time, Instant::from_micros(15_000));

    // Neither: the first SYNC ends the run.
    let Setup { mut host, sim } = setup(|_| {});
    rt().block_on(async {
        host.boot_ups().await;
        host.master.sync_now();
        host.flush().await;
        for _ in 0..1000 {
            if sim.is_finished() {
                break;
            }
            tokio::time::sleep(StdDuration::from_millis(5)).await;
        }
    });
    assert!(sim.is_finished(), "the run ended by itself");
    let err = sim.stop().unwrap_err();
    assert!(matches!(err, SimError::NoPeriod { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("0x1006") && msg.contains("--period-ms"),
        "{msg}"
    );
}

#[test]
fn the_drop_rate_drops_about_that_fraction_each_way() {
    let Setup { mut host, sim } = setup(|o| {
        o.drop_rate = 0.2;
        o.fallback_period = Some(Duration::from_millis(1));
    });
    rt().block_on(async {
        // Boot-ups may be dropped: wait for silence instead of counting. Three NMT starts:
        // one is enough to get the TPDOs going.
        for _ in 0..3 {
            host.master.nmt(NmtCommand::Start, Target::All);
            host.flush().await;
        }
        for _ in 0..1000 {
            host.master.sync_now();
            host.flush().await;
        }
        while tokio::time::timeout(StdDuration::from_millis(300), host.ep.recv())
            .await
            .is_ok()
        {}
    });
    let r = sim.stop().unwrap().runner;
    let total_in = r.frames_in + r.dropped_in;
    assert_eq!(total_in, 1003, "every frame counted: {r:?}");
    let frac_in = r.dropped_in as f64 / total_in as f64;
    let frac_out = r.dropped_out as f64 / (r.dropped_out + r.frames_out) as f64;
    eprintln!(
        "drop rate 0.2: in {frac_in:.3} of {total_in}, out {frac_out:.3} of {}",
        r.frames_out + r.dropped_out
    );
    assert!((0.17..0.23).contains(&frac_in), "{frac_in}");
    assert!((0.18..0.22).contains(&frac_out), "{frac_out}");
    assert!(r.frames_out > 5000, "TPDOs flowed: {r:?}");
    assert!(r.syncs + 3 >= r.frames_in && r.syncs < r.frames_in, "{r:?}");
}

#[test]
fn real_time_follows_tokio_time_and_reports_lag() {
    let bus = VirtualBus::new("leader");
    let sim_ep = bus.endpoint("sim");
    let host_ep = bus.endpoint("host");
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_time()
        .start_paused(true)
        .build()
        .unwrap();
    let mut rig = leader();
    let (stats, heartbeats) = rt.block_on(async {
        let mut opts = RunOptions::new(Mode::RealTime);
        opts.max_lag = Some(Duration::from_millis(50));
        let stop = tokio::time::sleep(StdDuration::from_millis(350));
        let host = async {
            let mut hb = Vec::new();
            let start = tokio::time::Instant::now();
            while let Ok(Ok(rx)) =
                tokio::time::timeout(StdDuration::from_millis(400), host_ep.recv()).await
            {
                if raw_id(&rx.frame) == 0x701 && rx.frame.data() == [0x7F] {
                    hb.push(start.elapsed());
                }
            }
            hb
        };
        let (stats, hb) = tokio::join!(runner::run(&mut rig, &sim_ep, &mut opts, stop), host);
        (stats.unwrap(), hb)
    });
    // 350 ms of tokio time is 350 ms of simulated time, to within a slice.
    let t = rig.time().as_secs_f64();
    assert!((0.349..=0.3505).contains(&t), "sim time {t}");
    // Pre-operational heartbeats of node 1 every 100 ms.
    let ms: Vec<u128> = heartbeats.iter().map(|d| d.as_millis()).collect();
    assert_eq!(ms, [100, 200, 300], "{ms:?}");
    assert!(stats.lag.samples >= 600, "{:?}", stats.lag);
    assert!(stats.lag.max < Duration::from_millis(1), "{:?}", stats.lag);
}

#[test]
fn the_follower_runs_in_process_too() {
    let BuiltRig::Follower(rig) = SimRigConfig::builtin(RigKind::Follower)
        .unwrap()
        .build()
        .unwrap()
    else {
        unreachable!()
    };
    let bus = VirtualBus::new("follower");
    let sim_ep = bus.endpoint("sim");
    let host_ep = bus.endpoint("host");
    let mut opts = RunOptions::new(Mode::LockStep);
    opts.fallback_period = Some(Duration::from_millis(2));
    let sim = inprocess::spawn(rig, sim_ep, opts).unwrap();
    let sync = CanAnyFrame::new(tether_hal::can::StandardId::new(0x080).unwrap(), &[]).unwrap();
    rt().block_on(async {
        for _ in 0..25 {
            host_ep.send(&sync).await.unwrap();
        }
        // Heartbeats are every 100 ms: none yet at 50 ms. Use an SDO round trip as the
        // barrier instead (frames are handled in order).
        let upload = CanAnyFrame::new(
            tether_hal::can::StandardId::new(0x601).unwrap(),
            &[0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0],
        )
        .unwrap();
        host_ep.send(&upload).await.unwrap();
        loop {
            let rx = tokio::time::timeout(StdDuration::from_secs(10), host_ep.recv())
                .await
                .expect("an SDO answer")
                .unwrap();
            if raw_id(&rx.frame) == 0x581 {
                break;
            }
        }
    });
    let (rig, report) = sim.stop_with_rig().unwrap();
    assert_eq!(report.sim_time, Instant::from_micros(50_000));
    assert_eq!(report.runner.syncs, 25);
    assert_eq!(rig.brakes(), 0x3F, "disabled drives keep the arm braked");
    let rest = tether_models::puma::FollowerRig::standard().rest_pose_rad();
    assert_eq!(*rig.plant().joint_angles(), rest, "held exactly");
}
