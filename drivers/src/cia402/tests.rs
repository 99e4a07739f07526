//! Unit tests of the sans-I/O parts: layouts, their budget, the bring-up write lists, and
//! the core against scripted drive frames.

use std::f64::consts::TAU;

use tether_canopen::cob::PdoNum;
use tether_canopen::pdo::{Direction, MapEntry};
use tether_canopen::CanMsg;
use tether_hal::axis::{
    AxisKind, Command, DriveState, Encoder, ErrorKind, FaultCause, Mode, MotorDrive, StateRequest,
};
use tether_hal::can::classic_frame_bits_worst_case;
use tether_hal::Instant;

use super::bringup::{pdo_writes, Op};
use super::error::AxisError;
use super::*;
use tether_hal::axis::Error as _;

fn axis(node: u8) -> AxisConfig {
    AxisConfig {
        node_id: node,
        kind: AxisKind::Linear,
        counts_per_revolution: 4096,
        load_per_motor_rad: 0.002 / (16.0 * TAU),
        load_at_zero_count: 0.25,
        soft_limits: SoftLimits {
            min: 0.23,
            max: 0.27,
        },
        max_step: 1e-3,
        max_effort: Some(50.0),
    }
}

fn config(n: u8, mode: Mode, layout: PdoLayout) -> RigBusConfig {
    let mut c = RigBusConfig::new("test", (1..=n).map(axis).collect(), mode, 2000);
    c.layout = layout;
    c
}

fn layouts(n: u8, mode: Mode, layout: PdoLayout) -> Vec<NodeLayout> {
    RigCore::new(config(n, mode, layout))
        .unwrap()
        .layouts()
        .to_vec()
}

fn pdo(l: &NodeLayout, dir: Direction, n: u8) -> &PdoSetup {
    l.pdos
        .iter()
        .find(|p| p.dir == dir && p.num.get() == n)
        .unwrap()
}

#[test]
fn packed_layout_pairs_targets_with_dummies() {
    let l = layouts(6, Mode::Position, PdoLayout::Packed);
    let target = MapEntry::new(0x607A, 0, 32);
    let dummy = MapEntry::new(0x0004, 0, 32);
    for (a, b) in [(0, 1), (2, 3), (4, 5)] {
        let (ra, rb) = (pdo(&l[a], Direction::Rx, 1), pdo(&l[b], Direction::Rx, 1));
        assert_eq!(ra.cob_id, 0x200 + a as u16 + 1);
        assert_eq!(rb.cob_id, ra.cob_id, "pair shares the first node's COB-ID");
        assert_eq!(ra.entries, [target, dummy]);
        assert_eq!(rb.entries, [dummy, target]);
        assert_eq!(ra.transmission_type, 1);
    }
    for (i, n) in l.iter().enumerate() {
        let id = i as u16 + 1;
        let cw = pdo(n, Direction::Rx, 2);
        assert_eq!((cw.cob_id, cw.transmission_type), (0x300 + id, 255));
        assert_eq!(cw.entries, [MapEntry::new(0x6040, 0, 16)]);
        let t1 = pdo(n, Direction::Tx, 1);
        assert_eq!(
            (t1.cob_id, t1.transmission_type, t1.len_bytes()),
            (0x180 + id, 1, 8)
        );
        let t2 = pdo(n, Direction::Tx, 2);
        assert_eq!((t2.transmission_type, t2.event_timer_ms), (255, 10));
        assert_eq!(t2.inhibit_100us, 40, "two 2 ms cycles");
        assert_eq!(t2.entries[0], MapEntry::new(0x6041, 0, 16));
        assert_eq!(t2.entries[2], MapEntry::new(0x603F, 0, 16));
        for (dir, k) in [
            (Direction::Rx, 3),
            (Direction::Rx, 4),
            (Direction::Tx, 3),
            (Direction::Tx, 4),
        ] {
            assert!(!pdo(n, dir, k).enabled, "{dir:?}{k} of node {id} is off");
        }
    }
}

#[test]
fn packed_torque_uses_16_bit_dummies_and_an_odd_axis_goes_alone() {
    let l = layouts(3, Mode::Torque, PdoLayout::Packed);
    let t = MapEntry::new(0x6071, 0, 16);
    let d = MapEntry::new(0x0003, 0, 16);
    assert_eq!(pdo(&l[0], Direction::Rx, 1).entries, [t, d]);
    assert_eq!(pdo(&l[1], Direction::Rx, 1).entries, [d, t]);
    let last = pdo(&l[2], Direction::Rx, 1);
    assert_eq!((last.cob_id, &last.entries[..]), (0x203, &[t][..]));
}

fn bits(budget: &[FrameBudget], worst: bool) -> f64 {
    budget
        .iter()
        .map(|b| {
            let n = if worst {
                b.worst_per_cycle
            } else {
                b.per_cycle
            };
            f64::from(classic_frame_bits_worst_case(false, b.data_len)) * n
        })
        .sum()
}

#[test]
fn packed_fits_a_2_ms_cycle_and_per_node_does_not() {
    let packed = RigCore::new(config(6, Mode::Position, PdoLayout::Packed))
        .unwrap()
        .frame_budget();
    let per_node = RigCore::new(config(6, Mode::Position, PdoLayout::PerNode))
        .unwrap()
        .frame_budget();
    let names: Vec<&str> = packed.iter().map(|b| b.name.as_str()).collect();
    assert!(
        names.contains(&"RPDO target (2 axes per frame)"),
        "{names:?}"
    );
    let rpdo1 = packed
        .iter()
        .find(|b| b.name.starts_with("RPDO target"))
        .unwrap();
    assert_eq!((rpdo1.data_len, rpdo1.per_cycle), (8, 3.0));
    // 1 Mbit/s: 2000 bits per 2 ms cycle.
    let (steady, worst) = (bits(&packed, false), bits(&packed, true));
    let pn = bits(&per_node, false);
    eprintln!("2 ms cycle, 6 axes: packed {steady:.0} bits (worst {worst:.0}), per node {pn:.0}");
    assert!(steady / 2000.0 < 0.75, "packed steady load {steady}");
    // Worst case: all six controlwords change in one cycle and every status TPDO goes at
    // its inhibit limit — a state walk of all drives at once. It may spill 5 % past the
    // cycle: arbitration then delays the lowest priorities (0x3xx controlwords, 0x7xx
    // heartbeats) into the next cycle; nothing is lost.
    assert!(worst / 2000.0 < 1.05, "packed worst load {worst}");
    assert!(pn / 2000.0 > 1.0, "per-node layout overloads: {pn}");
}

#[test]
fn pdo_writes_follow_the_cia_301_remap_procedure() {
    let l = layouts(2, Mode::Position, PdoLayout::Packed);
    let t2 = pdo(&l[0], Direction::Tx, 2);
    let w: Vec<(u16, u8, u32)> = pdo_writes(t2)
        .unwrap()
        .into_iter()
        .map(|op| match op {
            Op::Write(a, v, _) => (a.index, a.sub, v),
            Op::Read(_) => panic!("no reads"),
        })
        .collect();
    assert_eq!(
        w,
        [
            (0x1801, 1, 0x8000_0281),
            (0x1801, 2, 255),
            (0x1A01, 0, 0),
            (0x1A01, 1, 0x6041_0010),
            (0x1A01, 2, 0x6078_0010),
            (0x1A01, 3, 0x603F_0010),
            (0x1A01, 0, 3),
            (0x1801, 3, 40),
            (0x1801, 5, 10),
            (0x1801, 1, 0x281),
        ]
    );
    let off = pdo(&l[0], Direction::Tx, 3);
    assert_eq!(
        pdo_writes(off).unwrap(),
        [Op::Write(
            tether_canopen::sdo::ObjectAddr::new(0x1802, 1),
            0x8000_0381,
            4
        )]
    );
    let _ = PdoNum::P1;
}

#[test]
fn invalid_configurations_name_the_field() {
    let mut c = config(2, Mode::Position, PdoLayout::Packed);
    c.axes[1].node_id = 1;
    let e = c.validate().unwrap_err();
    assert_eq!(e.field, "axes[1].node_id");
    let mut c = config(2, Mode::Position, PdoLayout::Packed);
    c.axes[0].soft_limits.min = 0.3;
    assert_eq!(c.validate().unwrap_err().field, "axes[0].soft_limits");
    let mut c = config(2, Mode::Position, PdoLayout::Packed);
    c.heartbeat.drive_timeout_ms = c.heartbeat.drive_period_ms;
    assert!(c
        .validate()
        .unwrap_err()
        .to_string()
        .contains("drive_timeout_ms"));
    let toml_like = serde_json::to_string(&config(1, Mode::Velocity, PdoLayout::PerNode)).unwrap();
    let back: RigBusConfig = serde_json::from_str(&toml_like).unwrap();
    assert_eq!(back, config(1, Mode::Velocity, PdoLayout::PerNode));
    assert!(toml_like.contains("\"mode\":\"velocity\""), "{toml_like}");
}

#[test]
fn retries_default_to_two_and_a_final_timeout_says_how_many() {
    let c = config(2, Mode::Position, PdoLayout::Packed);
    assert_eq!((c.sdo_retries, c.bring_up.nmt_retries), (2, 2));
    let text = toml::to_string(&c).unwrap();
    assert!(text.contains("sdo_retries = 2"), "{text}");
    // A file that does not say takes the default; one that does is obeyed.
    let without: RigBusConfig = toml::from_str(&text.replace("sdo_retries = 2\n", "")).unwrap();
    assert_eq!(without.sdo_retries, 2);
    let none: RigBusConfig =
        toml::from_str(&text.replace("sdo_retries = 2", "sdo_retries = 0")).unwrap();
    assert_eq!(none.sdo_retries, 0);
    let e = |failure, retries| {
        BringUpError::Sdo {
            bus: "leader".into(),
            node: 3,
            step: Step::DeviceType,
            addr: tether_canopen::sdo::ObjectAddr::new(0x1000, 0),
            failure,
            retries,
        }
        .to_string()
    };
    let timeout = e(tether_canopen::sdo::SdoFailure::Timeout, 2);
    for part in [
        "rig bus `leader`",
        "node 3",
        "0x1000",
        "0x1000:0",
        "after 2 retries",
    ] {
        assert!(timeout.contains(part), "{part}: {timeout}");
    }
    assert!(e(tether_canopen::sdo::SdoFailure::Timeout, 1).ends_with("after 1 retry"));
    let abort = e(tether_canopen::sdo::SdoFailure::ServerAbort(0x0602_0000), 0);
    assert!(!abort.contains("retr"), "{abort}");
}

// ---- the core against scripted drives ----

fn sent(core: &mut RigCore) -> Vec<CanMsg> {
    std::iter::from_fn(|| core.poll_transmit()).collect()
}

fn msg(id: u16, d: &[u8]) -> CanMsg {
    CanMsg::new(id, d).unwrap()
}

fn tpdo1(id: u8, pos: i32, vel: i32) -> CanMsg {
    let mut d = [0u8; 8];
    d[..4].copy_from_slice(&pos.to_le_bytes());
    d[4..].copy_from_slice(&vel.to_le_bytes());
    msg(0x180 + u16::from(id), &d)
}

fn tpdo2(id: u8, sw: u16, current: i16, code: u16) -> CanMsg {
    let mut d = [0u8; 6];
    d[..2].copy_from_slice(&sw.to_le_bytes());
    d[2..4].copy_from_slice(&current.to_le_bytes());
    d[4..].copy_from_slice(&code.to_le_bytes());
    msg(0x280 + u16::from(id), &d)
}

fn ms(k: u64) -> Instant {
    Instant::from_micros(k * 1000)
}

fn rated(core: &mut RigCore) {
    for i in 0..core.axes().len() {
        core.set_rating(i, 3400, 39);
    }
}

#[test]
fn a_cycle_packs_targets_sends_changed_controlwords_and_collects_feedback() {
    let mut core = RigCore::new(config(2, Mode::Position, PdoLayout::Packed)).unwrap();
    rated(&mut core);
    core.start_running();
    core.begin_cycle(ms(0));
    let out = sent(&mut core);
    let ids: Vec<u16> = out.iter().map(|m| m.id()).collect();
    // Targets (one packed frame), the two first controlwords, SYNC, host heartbeat.
    assert_eq!(ids, [0x201, 0x301, 0x302, 0x080, 0x77F]);
    assert_eq!(out[0].len(), 8);
    assert!(!core.feedback_complete());
    core.handle_frame(ms(0), &tpdo1(1, 1000, -50));
    assert_eq!(core.missing_mask(), 0b10);
    core.handle_frame(ms(0), &tpdo1(2, -2000, 0));
    core.handle_frame(ms(0), &tpdo2(2, 0x0240, 100, 0));
    assert!(core.feedback_complete());
    let r = core.end_cycle();
    assert_eq!((r.index, r.missing_feedback), (0, 0));
    let a = &core.axes()[0];
    let s = a.sample().unwrap();
    let per_count = 0.002 / (16.0 * 4096.0);
    assert!((s.position - (0.25 + 1000.0 * per_count)).abs() < 1e-12);
    assert!((s.velocity + 50.0 * per_count).abs() < 1e-12);
    assert_eq!(s.sample_time, ms(0));
    let b = &core.axes()[1];
    assert_eq!(b.status().state, DriveState::Disabled);
    assert!((b.status().current_a - 0.34).abs() < 1e-12);

    // Cycle 1: disabled CSP axes hold their actual position; controlwords unchanged → not sent.
    core.begin_cycle(ms(2));
    let out = sent(&mut core);
    let ids: Vec<u16> = out.iter().map(|m| m.id()).collect();
    assert_eq!(ids, [0x201, 0x080]);
    assert_eq!(out[0].data()[..4], 1000i32.to_le_bytes());
    assert_eq!(out[0].data()[4..], (-2000i32).to_le_bytes());
    core.handle_frame(ms(2), &tpdo1(1, 1001, 0));
    let r = core.end_cycle();
    assert_eq!(r.missing_feedback, 0b10, "node 2 did not answer");
    assert_eq!(core.counters().missing_feedback, [0, 1]);
}

/// Run one cycle of a one-axis core: the controlword it sent (if any).
fn step(core: &mut RigCore, k: u64, feedback: &[CanMsg]) -> Option<u16> {
    core.begin_cycle(ms(2 * k));
    let cw = sent(core)
        .into_iter()
        .find(|m| m.id() == 0x301)
        .map(|m| u16::from_le_bytes([m.data()[0], m.data()[1]]));
    for f in feedback {
        core.handle_frame(ms(2 * k), f);
    }
    core.end_cycle();
    cw
}

#[test]
fn the_state_walk_follows_the_statusword_and_faults_are_typed() {
    let mut c = config(1, Mode::Position, PdoLayout::Packed);
    c.cycle.controlword_refresh_cycles = 0;
    let mut core = RigCore::new(c).unwrap();
    rated(&mut core);
    core.start_running();
    assert_eq!(
        step(&mut core, 0, &[tpdo1(1, 0, 0), tpdo2(1, 0x0240, 0, 0)]),
        Some(0x00)
    );
    core.axes_mut()[0].request(StateRequest::Enable).unwrap();
    assert_eq!(step(&mut core, 1, &[tpdo2(1, 0x0221, 0, 0)]), Some(0x06));
    assert_eq!(step(&mut core, 2, &[tpdo2(1, 0x0223, 0, 0)]), Some(0x07));
    assert_eq!(step(&mut core, 3, &[]), Some(0x0F));
    assert_eq!(
        step(&mut core, 4, &[tpdo2(1, 0x0227, 0, 0)]),
        None,
        "unchanged"
    );
    assert!(core.axes()[0].is_enabled());

    // Commands are checked: limits, steps, modes, numbers.
    let a = &mut core.axes_mut()[0];
    let pos = |x| Command::Position {
        position: x,
        velocity_ff: 0.0,
    };
    assert!(a.set_command(pos(0.2505)).is_ok());
    let e = a.set_command(pos(0.2525)).unwrap_err();
    assert!(matches!(e, AxisError::Step { node: 1, .. }), "{e}");
    assert_eq!(e.kind(), ErrorKind::Limit);
    assert_eq!(
        a.set_command(pos(0.28)).unwrap_err().kind(),
        ErrorKind::Limit
    );
    assert_eq!(
        a.set_command(Command::Velocity(0.0)).unwrap_err().kind(),
        ErrorKind::InvalidCommand
    );
    assert_eq!(
        a.set_command(pos(f64::NAN)).unwrap_err().kind(),
        ErrorKind::InvalidCommand
    );
    assert_eq!(
        a.set_mode(Mode::Torque).unwrap_err().kind(),
        ErrorKind::Unsupported
    );
    // The refused commands left the staged one alone.
    let want = a.scaling().position_counts(0.2505).unwrap();
    assert_eq!(a.wire_target(), want);

    // Over-current: statusword Fault with 0x603F = 0x2310.
    step(&mut core, 5, &[tpdo2(1, 0x0208, 0, 0x2310)]);
    let a = &mut core.axes_mut()[0];
    assert_eq!(a.status().state, DriveState::Fault(FaultCause::OverCurrent));
    assert_eq!(
        a.request(StateRequest::Enable).unwrap_err().kind(),
        ErrorKind::Fault
    );
    assert_eq!(
        a.request_state(),
        StateRequest::Disable,
        "not walked back in"
    );
    a.request(StateRequest::FaultReset).unwrap();
    assert_eq!(step(&mut core, 6, &[]), Some(0x80));
    assert_eq!(
        step(&mut core, 7, &[tpdo2(1, 0x0240, 0, 0)]),
        Some(0x00),
        "edge, then low"
    );
    assert_eq!(step(&mut core, 8, &[]), None);
    assert_eq!(core.axes()[0].status().state, DriveState::Disabled);
}

#[test]
fn controlwords_are_refreshed_and_host_loss_is_reported() {
    let mut c = config(1, Mode::Velocity, PdoLayout::Packed);
    c.cycle.controlword_refresh_cycles = 5;
    let mut core = RigCore::new(c).unwrap();
    core.start_running();
    let sends: Vec<bool> = (0..11).map(|k| step(&mut core, k, &[]).is_some()).collect();
    assert_eq!(
        sends,
        [true, false, false, false, false, true, false, false, false, false, true]
    );
    // The drive stopped itself on a lost host heartbeat: EMCY 0x8130.
    let mut emcy = [0u8; 8];
    emcy[..2].copy_from_slice(&0x8130u16.to_le_bytes());
    core.handle_frame(ms(30), &msg(0x081, &emcy));
    let a = &core.axes()[0];
    assert_eq!(a.status().state, DriveState::Fault(FaultCause::HostLost));
}

#[test]
fn velocity_and_effort_commands_are_bounded() {
    let mut core = RigCore::new(config(1, Mode::Velocity, PdoLayout::Packed)).unwrap();
    rated(&mut core);
    core.start_running();
    step(&mut core, 0, &[tpdo1(1, 0, 0), tpdo2(1, 0x0227, 0, 0)]);
    let a = &mut core.axes_mut()[0];
    // max_step 1 mm per 2 ms cycle: 0.5 m/s.
    assert!(a.set_command(Command::Velocity(0.4)).is_ok());
    assert!(matches!(
        a.set_command(Command::Velocity(0.6)),
        Err(AxisError::Step { .. })
    ));
    let mut core = RigCore::new(config(1, Mode::Torque, PdoLayout::Packed)).unwrap();
    rated(&mut core);
    core.start_running();
    // At the upper soft limit (0.27 m is 0.02 m above zero).
    let at_max = core.axes()[0].scaling().position_counts(0.2701).unwrap();
    step(&mut core, 0, &[tpdo1(1, at_max, 0), tpdo2(1, 0x0227, 0, 0)]);
    let a = &mut core.axes_mut()[0];
    assert!(a.set_command(Command::Effort(-10.0)).is_ok(), "back inside");
    assert!(matches!(
        a.set_command(Command::Effort(10.0)),
        Err(AxisError::SoftLimit { .. })
    ));
    assert!(matches!(
        a.set_command(Command::Effort(-60.0)),
        Err(AxisError::Effort { .. })
    ));
}

#[test]
fn a_rig_and_its_cycle_future_are_send() {
    // So the composition root may run each rig bus on a task of its own.
    fn assert_send<T: Send>(_: &T) {}
    let bus = crate::VirtualBus::new("b");
    let core = RigCore::new(config(6, Mode::Position, PdoLayout::Packed)).unwrap();
    let mut rig = Cia402Rig::new(
        bus.endpoint("host"),
        core,
        std::sync::Arc::new(crate::ManualClock::default()),
    );
    assert_send(&rig);
    {
        use tether_hal::cycle::ControlCycle;
        let fut = rig.cycle();
        assert_send(&fut);
    }
    let fut = rig.enable_all();
    assert_send(&fut);
}
