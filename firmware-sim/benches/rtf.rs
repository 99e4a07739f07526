//! Real-time factor of tether-sim: both rigs (12 drive firmwares, physics at 10 kHz) in
//! lock-step on one core, with every drive enabled in CSP holding its axis (cascade,
//! protection, PDOs all running), SYNC every 1 ms.
//!
//! `cargo bench -p tether-firmware-sim --bench rtf` prints:
//! - the sans-I/O figure (rigs stepped directly: the simulator's own cost);
//! - the same through the lock-step runners on in-process buses, one current-thread
//!   runtime for both rigs and the host (what `tether demo` does);
//! - where the time goes, measured in one more sans-I/O run of the same work: every plant
//!   step is timed where the rig calls it, so the plants' share and the rest (drive
//!   firmware ticks, protocol, coupling: the run's time outside the plant steps) come from
//!   the same run. (It was the sans-I/O total minus plant steps timed in a separate loop,
//!   from another state and input: a difference of two runs, which once came out at
//!   1.9 ms against 9–31 ms in others.) Each timed step costs two clock reads; their cost
//!   is measured and taken off the plants' share, and the run's state fingerprint must
//!   equal the plain run's (the timing changes no arithmetic). The shares are wall time
//!   (a thread CPU-time read is a system call, dearer than a plant step's share of it):
//!   the bench prints the run's CPU time beside its wall time, and says so when other
//!   processes took the CPU for more than a tenth of the run.
//!
//! Target: ≥ 50× real time. Set `RTF_SECONDS` for a longer run (default 2 s simulated).
//! Each figure is given against wall time and against this thread's CPU time (Linux
//! `/proc/thread-self/schedstat`): on a shared, loaded machine the CPU figure is the one
//! that says what one core can do.

use std::time::Instant as WallInstant;

use tether_canopen::CanMsg;
use tether_drivers::{CanAnyFrame, CanBus, VirtualBus};
use tether_firmware_sim::sim::config::{BuiltRig, PlantDesc, RigKind, SimRigConfig};
use tether_firmware_sim::sim::rig::SimRig;
use tether_firmware_sim::sim::runner::{self, Mode, RunOptions};
use tether_hal::can::{standard_raw, Frame};
use tether_hal::time::Duration;
use tether_models::plant::{Plant, StepReport};
use tether_models::puma::FollowerPlant;
use tether_models::stewart::LeaderPlant;

const PERIOD: Duration = Duration::from_millis(1);

/// CPU time this thread has run, ns (0 where the kernel does not say).
fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(0)
}

/// Wall and CPU stopwatch.
struct Watch(WallInstant, u64);

impl Watch {
    fn start() -> Self {
        Watch(WallInstant::now(), cpu_ns())
    }
    /// (wall s, cpu s)
    fn stop(&self) -> (f64, f64) {
        (
            self.0.elapsed().as_secs_f64(),
            cpu_ns().saturating_sub(self.1) as f64 * 1e-9,
        )
    }
}

fn rigs() -> (SimRig<LeaderPlant>, SimRig<FollowerPlant>) {
    let BuiltRig::Leader(l) = SimRigConfig::builtin(RigKind::Leader)
        .and_then(|c| c.build())
        .expect("leader builds")
    else {
        unreachable!()
    };
    let BuiltRig::Follower(f) = SimRigConfig::builtin(RigKind::Follower)
        .and_then(|c| c.build())
        .expect("follower builds")
    else {
        unreachable!()
    };
    (l, f)
}

/// A plant whose every step is timed (wall clock: a CPU-time read is a system call).
#[derive(Clone)]
struct Timed<P> {
    plant: P,
    step_ns: u64,
    steps: u64,
}

impl<P: Plant> Plant for Timed<P> {
    fn step(&mut self, terminal_voltage_v: &[f64; 6], dt_s: f64) -> StepReport {
        let t = WallInstant::now();
        let r = self.plant.step(terminal_voltage_v, dt_s);
        self.step_ns += t.elapsed().as_nanos() as u64;
        self.steps += 1;
        r
    }
    fn set_open_circuit(&mut self, i: usize, open: bool) {
        self.plant.set_open_circuit(i, open)
    }
    fn set_brake(&mut self, i: usize, engaged: bool) {
        self.plant.set_brake(i, engaged)
    }
    fn brake_engaged(&self, i: usize) -> bool {
        self.plant.brake_engaged(i)
    }
    fn time_s(&self) -> f64 {
        self.plant.time_s()
    }
    fn motor_angle_rad(&self, i: usize) -> f64 {
        self.plant.motor_angle_rad(i)
    }
    fn motor_speed_rad_s(&self, i: usize) -> f64 {
        self.plant.motor_speed_rad_s(i)
    }
    fn current_a(&self, i: usize) -> f64 {
        self.plant.current_a(i)
    }
    fn axis_position(&self, i: usize) -> f64 {
        self.plant.axis_position(i)
    }
    fn axis_velocity(&self, i: usize) -> f64 {
        self.plant.axis_velocity(i)
    }
    fn axis_per_motor_rad(&self, i: usize) -> f64 {
        self.plant.axis_per_motor_rad(i)
    }
    fn energy_j(&self) -> f64 {
        self.plant.energy_j()
    }
}

fn timed<P>(plant: P) -> Timed<P> {
    Timed {
        plant,
        step_ns: 0,
        steps: 0,
    }
}

/// The built-in rigs with every plant step timed (the same plants `rigs` builds).
fn timed_rigs() -> (SimRig<Timed<LeaderPlant>>, SimRig<Timed<FollowerPlant>>) {
    let lc = SimRigConfig::builtin(RigKind::Leader).expect("leader description");
    let PlantDesc::Leader(lr) = &lc.plant else {
        unreachable!()
    };
    let l = lc
        .build_with(timed(LeaderPlant::new(lr)))
        .expect("leader builds");
    let fc = SimRigConfig::builtin(RigKind::Follower).expect("follower description");
    let PlantDesc::Follower(fr) = &fc.plant else {
        unreachable!()
    };
    let f = fc
        .build_with(timed(FollowerPlant::new(fr)))
        .expect("follower builds");
    (l, f)
}

/// Wall ns of one clock read (what timing a step adds to it).
fn clock_read_ns() -> f64 {
    let n = 1_000_000;
    let t = WallInstant::now();
    for _ in 0..n {
        std::hint::black_box(WallInstant::now());
    }
    t.elapsed().as_nanos() as f64 / f64::from(n)
}

/// Where the time of the sans-I/O run goes, per simulated second, ms of wall time.
struct Breakdown {
    total_ms: f64,
    /// The same run's CPU time of this thread (the rest are wall figures).
    total_cpu_ms: f64,
    leader_ms: f64,
    follower_ms: f64,
    leader_step_ns: f64,
    follower_step_ns: f64,
    clock_ns: f64,
    fingerprint: u64,
}

/// The sans-I/O run again, every plant step timed in place.
fn breakdown(seconds: f64) -> Breakdown {
    let (mut l, mut f) = timed_rigs();
    enable(&mut l);
    enable(&mut f);
    let sync = msg(0x080, &[]);
    let cycles = (seconds / PERIOD.as_secs_f64()).round() as usize;
    let clock_ns = clock_read_ns();
    let (l0, f0) = (
        (l.plant().step_ns, l.plant().steps),
        (f.plant().step_ns, f.plant().steps),
    );
    let watch = Watch::start();
    for _ in 0..cycles {
        sync_cycle(&mut l, &sync);
        sync_cycle(&mut f, &sync);
    }
    let (wall, cpu) = watch.stop();
    // A timed interval holds about one clock read besides the step.
    let share = |p: (u64, u64), p0: (u64, u64)| {
        let steps = (p.1 - p0.1) as f64;
        let ns = (p.0 - p0.0) as f64 - clock_ns * steps;
        (ns * 1e-6 / seconds, ns / steps.max(1.0))
    };
    let (leader_ms, leader_step_ns) = share((l.plant().step_ns, l.plant().steps), l0);
    let (follower_ms, follower_step_ns) = share((f.plant().step_ns, f.plant().steps), f0);
    Breakdown {
        total_ms: wall * 1e3 / seconds,
        total_cpu_ms: cpu * 1e3 / seconds,
        leader_ms,
        follower_ms,
        leader_step_ns,
        follower_step_ns,
        clock_ns,
        fingerprint: fingerprint(l.plant(), f.plant()),
    }
}

fn msg(id: u16, data: &[u8]) -> CanMsg {
    CanMsg::new(id, data).expect("valid frame")
}

/// Expedited SDO download frames: 0x1006 = 1 ms, then the controlword walk to Operation
/// enabled, and NMT start for all.
fn bring_up_frames() -> Vec<CanMsg> {
    let mut v = Vec::new();
    for id in 1..=6u16 {
        let mut d = [0x23, 0x06, 0x10, 0x00, 0, 0, 0, 0];
        d[4..].copy_from_slice(&1000u32.to_le_bytes());
        v.push(msg(0x600 + id, &d));
    }
    v.push(msg(0x000, &[0x01, 0x00]));
    for cw in [0x06u16, 0x07, 0x0F] {
        for id in 1..=6u16 {
            let [lo, hi] = cw.to_le_bytes();
            v.push(msg(0x600 + id, &[0x2B, 0x40, 0x60, 0x00, lo, hi, 0, 0]));
        }
    }
    v
}

fn enable<P: Plant>(rig: &mut SimRig<P>) {
    rig.boot();
    for f in bring_up_frames() {
        rig.handle_frame(&f);
        while rig.poll_transmit::<CanMsg>().is_some() {}
    }
    let t = rig.time() + Duration::from_millis(5);
    rig.advance_to(t);
    while rig.poll_transmit::<CanMsg>().is_some() {}
    assert_eq!(rig.brakes(), 0, "all drives enabled");
}

fn sync_cycle<P: Plant>(rig: &mut SimRig<P>, sync: &CanMsg) -> usize {
    rig.handle_frame(sync);
    let mut n = 0;
    while rig.poll_transmit::<CanMsg>().is_some() {
        n += 1;
    }
    let t = rig.time() + PERIOD;
    rig.advance_to(t);
    while rig.poll_transmit::<CanMsg>().is_some() {
        n += 1;
    }
    n
}

/// FNV-1a over the bits of every axis' motor angle, speed and current of both plants: the
/// same figure before and after an optimisation says it changed no arithmetic.
fn fingerprint<A: Plant, B: Plant>(l: &A, f: &B) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |x: f64| {
        for b in x.to_bits().to_le_bytes() {
            h = (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3);
        }
    };
    for i in 0..6 {
        for x in [l.motor_angle_rad(i), l.motor_speed_rad_s(i), l.current_a(i)] {
            eat(x);
        }
        for x in [f.motor_angle_rad(i), f.motor_speed_rad_s(i), f.current_a(i)] {
            eat(x);
        }
    }
    h
}

fn sans_io(seconds: f64) -> (f64, f64, u64) {
    let (mut l, mut f) = rigs();
    enable(&mut l);
    enable(&mut f);
    let sync = msg(0x080, &[]);
    let cycles = (seconds / PERIOD.as_secs_f64()).round() as usize;
    let watch = Watch::start();
    let mut frames = 0;
    for _ in 0..cycles {
        frames += sync_cycle(&mut l, &sync);
        frames += sync_cycle(&mut f, &sync);
    }
    let (wall, cpu) = watch.stop();
    assert!(frames >= cycles * 24, "TPDOs flowed: {frames}");
    assert_eq!(l.stats().voltage_clipped_steps, 0);
    (
        seconds / wall,
        seconds / cpu,
        fingerprint(l.plant(), f.plant()),
    )
}

fn through_runners(seconds: f64) -> (f64, f64) {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_time()
        .build()
        .expect("runtime");
    let (mut l, mut f) = rigs();
    let (bl, bf) = (VirtualBus::new("leader"), VirtualBus::new("follower"));
    let (sl, sf) = (bl.endpoint("sim"), bf.endpoint("sim"));
    let (hl, hf) = (bl.endpoint("host"), bf.endpoint("host"));
    let cycles = (seconds / PERIOD.as_secs_f64()).round() as usize;
    rt.block_on(async {
        let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
        let mut ol = RunOptions::new(Mode::LockStep);
        let mut of = RunOptions::new(Mode::LockStep);
        let stop = |mut rx: tokio::sync::watch::Receiver<bool>| async move {
            let _ = rx.wait_for(|s| *s).await;
        };
        let host = async {
            for ep in [&hl, &hf] {
                for m in bring_up_frames() {
                    ep.send(&to_any(&m)).await.expect("send");
                }
            }
            // Let the enable walk settle in simulated time: a few SYNCs.
            let sync = to_any(&msg(0x080, &[]));
            let watch = Watch::start();
            for _ in 0..cycles {
                for ep in [&hl, &hf] {
                    ep.send(&sync).await.expect("send");
                }
                for ep in [&hl, &hf] {
                    let mut tpdos = 0;
                    while tpdos < 12 {
                        let rx = ep.recv().await.expect("recv");
                        let id = standard_raw(rx.frame.id()).unwrap_or(0);
                        tpdos += usize::from(matches!(id, 0x181..=0x186 | 0x281..=0x286));
                    }
                }
            }
            let times = watch.stop();
            let _ = stop_tx.send(true);
            times
        };
        let (rl, rf, (wall, cpu)) = tokio::join!(
            runner::run(&mut l, &sl, &mut ol, stop(stop_rx.clone())),
            runner::run(&mut f, &sf, &mut of, stop(stop_rx.clone())),
            host
        );
        rl.expect("leader ran");
        rf.expect("follower ran");
        (seconds / wall, seconds / cpu)
    })
}

fn to_any(m: &CanMsg) -> CanAnyFrame {
    CanAnyFrame::new(Frame::id(m), m.data()).expect("classic frame")
}

fn main() {
    // `cargo test --benches` runs this with `--bench`-less args: keep it short then.
    let quick = !std::env::args().any(|a| a == "--bench");
    let seconds: f64 = std::env::var("RTF_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(if quick { 0.05 } else { 2.0 });

    let (wall, rtf, print) = sans_io(seconds);
    println!(
        "rtf/sans-io: both rigs (12 drives, 10 kHz physics, 1 kHz SYNC, CSP hold): \
         {rtf:.1}x real time per CPU second ({wall:.1}x wall); state fingerprint {print:016x}"
    );
    let (wall_r, cpu_r) = through_runners(seconds);
    println!(
        "rtf/runners: the same through lock-step runners on in-process buses, one thread: \
         {cpu_r:.1}x per CPU second ({wall_r:.1}x wall)"
    );

    let b = breakdown(seconds);
    assert_eq!(
        b.fingerprint, print,
        "timing the plant steps changed the run"
    );
    let rest_ms = b.total_ms - b.leader_ms - b.follower_ms;
    println!(
        "rtf/breakdown per simulated second of one sans-I/O run, every plant step timed in \
         place (wall; {:.0} ns per clock read taken off): total {:.1} ms ({:.1} ms CPU time of \
         the thread) = leader plant \
         {:.1} ms ({:.0} ns/step) + follower plant {:.1} ms ({:.0} ns/step) + drives, \
         protocol and coupling {rest_ms:.1} ms ({:.0} ns per drive tick)",
        b.clock_ns,
        b.total_ms,
        b.total_cpu_ms,
        b.leader_ms,
        b.leader_step_ns,
        b.follower_ms,
        b.follower_step_ns,
        rest_ms * 1e6 / (12.0 * 10_000.0)
    );
    let preempted = 1.0 - b.total_cpu_ms / b.total_ms;
    if preempted > 0.1 {
        println!(
            "rtf/breakdown: the thread was off the CPU for {:.0} % of that run (other \
             processes): the shares are of wall time and that time lands in whichever share \
             was running; measure on a quiet machine",
            preempted * 100.0
        );
    }
    if !quick && rtf < 50.0 {
        println!("rtf: below the 50x target");
    }
}
