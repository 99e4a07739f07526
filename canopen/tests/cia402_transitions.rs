//! Every CiA 402 transition and the statusword it produces (docs/design.md §4 table).

use tether_canopen::cia402::{
    Command, Drive402, OperationMode, State402, Transition, CW_HALT, SW_INTERNAL_LIMIT,
    SW_QUICK_STOP, SW_REMOTE, SW_TARGET_REACHED, SW_VOLTAGE_ENABLED, SW_WARNING,
};
use State402::*;

/// docs/design.md §4: (mask, value) per state.
fn expect_status(d: &Drive402, s: State402) {
    let (mask, value) = match s {
        NotReadyToSwitchOn => (0x4F, 0x00),
        SwitchOnDisabled => (0x4F, 0x40),
        ReadyToSwitchOn => (0x6F, 0x21),
        SwitchedOn => (0x6F, 0x23),
        OperationEnabled => (0x6F, 0x27),
        QuickStopActive => (0x6F, 0x07),
        FaultReactionActive => (0x4F, 0x0F),
        Fault => (0x4F, 0x08),
    };
    assert_eq!(d.state(), s);
    let sw = d.statusword();
    assert_eq!(sw & mask, value, "{s:?}: statusword {sw:#06x}");
    // No other state matches the same statusword.
    assert_eq!(State402::from_statusword(sw), Some(s));
}

const CSP_CSV_CST: u32 = 0b11_1000_0000;

fn drive() -> Drive402 {
    Drive402::new(CSP_CSV_CST, OperationMode::CyclicSyncPosition)
}

/// A drive brought to `s` by the normal path.
fn drive_in(s: State402) -> Drive402 {
    let mut d = drive();
    let path: &[u16] = match s {
        NotReadyToSwitchOn => return d,
        SwitchOnDisabled => &[],
        ReadyToSwitchOn => &[0x06],
        SwitchedOn => &[0x06, 0x07],
        OperationEnabled => &[0x06, 0x07, 0x0F],
        QuickStopActive => &[0x06, 0x07, 0x0F, 0x02],
        FaultReactionActive | Fault => {
            d.init_done();
            d.fault();
            if s == Fault {
                d.fault_reaction_done();
            }
            return d;
        }
    };
    d.init_done();
    for &cw in path {
        d.handle_controlword(cw);
    }
    assert_eq!(d.state(), s);
    d
}

fn step(d: &mut Drive402, cw: u16, number: u8, from: State402, to: State402) {
    assert_eq!(
        d.handle_controlword(cw),
        Some(Transition { number, from, to }),
        "cw {cw:#06x} from {from:?}"
    );
    expect_status(d, to);
}

#[test]
fn start_and_transition_1() {
    let mut d = drive();
    expect_status(&d, NotReadyToSwitchOn);
    assert_eq!(d.handle_controlword(0x06), None, "no commands before init");
    assert_eq!(
        d.init_done(),
        Some(Transition {
            number: 1,
            from: NotReadyToSwitchOn,
            to: SwitchOnDisabled
        })
    );
    expect_status(&d, SwitchOnDisabled);
    assert_eq!(d.init_done(), None);
}

#[test]
fn transitions_2_3_4_up_to_operation_enabled() {
    let mut d = drive_in(SwitchOnDisabled);
    step(&mut d, 0x06, 2, SwitchOnDisabled, ReadyToSwitchOn);
    step(&mut d, 0x07, 3, ReadyToSwitchOn, SwitchedOn);
    step(&mut d, 0x0F, 4, SwitchedOn, OperationEnabled);
}

#[test]
fn switch_on_and_enable_in_one_command() {
    let mut d = drive_in(ReadyToSwitchOn);
    step(&mut d, 0x0F, 4, ReadyToSwitchOn, OperationEnabled);
}

#[test]
fn transitions_5_6_back_down() {
    let mut d = drive_in(OperationEnabled);
    step(&mut d, 0x07, 5, OperationEnabled, SwitchedOn);
    step(&mut d, 0x06, 6, SwitchedOn, ReadyToSwitchOn);
}

#[test]
fn transition_7_by_disable_voltage_and_by_quick_stop() {
    for cw in [0x00, 0x02] {
        let mut d = drive_in(ReadyToSwitchOn);
        step(&mut d, cw, 7, ReadyToSwitchOn, SwitchOnDisabled);
    }
}

#[test]
fn transitions_8_9_from_operation_enabled() {
    let mut d = drive_in(OperationEnabled);
    step(&mut d, 0x06, 8, OperationEnabled, ReadyToSwitchOn);
    let mut d = drive_in(OperationEnabled);
    step(&mut d, 0x00, 9, OperationEnabled, SwitchOnDisabled);
}

#[test]
fn transition_10_by_disable_voltage_and_by_quick_stop() {
    for cw in [0x00, 0x02] {
        let mut d = drive_in(SwitchedOn);
        step(&mut d, cw, 10, SwitchedOn, SwitchOnDisabled);
    }
}

#[test]
fn transitions_11_12_quick_stop() {
    let mut d = drive_in(OperationEnabled);
    step(&mut d, 0x02, 11, OperationEnabled, QuickStopActive);
    assert_eq!(
        d.statusword() & SW_QUICK_STOP,
        0,
        "bit 5 low while quick-stopping"
    );
    // Quick stop held: no further change.
    assert_eq!(d.handle_controlword(0x02), None);
    // Ramp finished with option code 2 → Switch on disabled.
    assert_eq!(
        d.quick_stop_done(),
        Some(Transition {
            number: 12,
            from: QuickStopActive,
            to: SwitchOnDisabled
        })
    );
    expect_status(&d, SwitchOnDisabled);
    // 12 by disable voltage.
    let mut d = drive_in(QuickStopActive);
    step(&mut d, 0x00, 12, QuickStopActive, SwitchOnDisabled);
}

#[test]
fn transition_16_only_with_quick_stop_options_5_to_8() {
    let mut d = drive_in(QuickStopActive);
    assert_eq!(d.handle_controlword(0x0F), None, "option 2: no way back");
    let mut d = drive_in(OperationEnabled);
    d.set_quick_stop_option(6);
    d.handle_controlword(0x02);
    assert_eq!(d.quick_stop_done(), None, "options 5-8 stay in quick stop");
    expect_status(&d, QuickStopActive);
    step(&mut d, 0x0F, 16, QuickStopActive, OperationEnabled);
}

#[test]
fn transitions_13_14_15_fault_and_reset_on_rising_edge() {
    for s in [
        SwitchOnDisabled,
        ReadyToSwitchOn,
        SwitchedOn,
        OperationEnabled,
        QuickStopActive,
        NotReadyToSwitchOn,
    ] {
        let mut d = drive_in(s);
        assert_eq!(
            d.fault(),
            Some(Transition {
                number: 13,
                from: s,
                to: FaultReactionActive
            })
        );
        expect_status(&d, FaultReactionActive);
    }
    let mut d = drive_in(OperationEnabled);
    d.handle_controlword(0x0F);
    d.fault();
    assert_eq!(d.fault(), None, "already reacting");
    // Commands do nothing during the fault reaction.
    assert_eq!(d.handle_controlword(0x80), None);
    assert_eq!(
        d.fault_reaction_done(),
        Some(Transition {
            number: 14,
            from: FaultReactionActive,
            to: Fault
        })
    );
    expect_status(&d, Fault);
    assert_eq!(d.fault(), None, "a new fault in Fault stays Fault");
    // Bit 7 already high from the command during fault reaction: no edge.
    assert_eq!(d.handle_controlword(0x80), None);
    assert_eq!(d.handle_controlword(0x00), None);
    expect_status(&d, Fault);
    // Rising edge.
    step(&mut d, 0x80, 15, Fault, SwitchOnDisabled);
    // Holding bit 7 decodes no command.
    assert_eq!(d.handle_controlword(0x86), None);
    expect_status(&d, SwitchOnDisabled);
    step(&mut d, 0x06, 2, SwitchOnDisabled, ReadyToSwitchOn);
}

#[test]
fn fault_reset_edge_outside_fault_does_nothing() {
    let mut d = drive_in(SwitchOnDisabled);
    assert_eq!(d.handle_controlword(0x80), None);
    expect_status(&d, SwitchOnDisabled);
}

#[test]
fn commands_without_a_transition_leave_the_state() {
    // (state, controlword) pairs that CiA 402 does not define as transitions.
    let cases: [(State402, u16); 8] = [
        (SwitchOnDisabled, 0x07),
        (SwitchOnDisabled, 0x0F),
        (SwitchOnDisabled, 0x00),
        (ReadyToSwitchOn, 0x06),
        (SwitchedOn, 0x07),
        (OperationEnabled, 0x0F),
        (QuickStopActive, 0x06),
        (QuickStopActive, 0x07),
    ];
    for (s, cw) in cases {
        let mut d = drive_in(s);
        assert_eq!(d.handle_controlword(cw), None, "{s:?} {cw:#x}");
        expect_status(&d, s);
    }
}

#[test]
fn halt_bit_is_decoded_without_changing_state() {
    let mut d = drive_in(OperationEnabled);
    assert_eq!(d.handle_controlword(0x0F | CW_HALT), None);
    assert!(d.halt());
    expect_status(&d, OperationEnabled);
    d.handle_controlword(0x0F);
    assert!(!d.halt());
}

#[test]
fn flag_bits_of_the_statusword() {
    let mut d = drive_in(OperationEnabled);
    assert_eq!(d.statusword(), 0x27 | SW_REMOTE);
    d.flags.voltage_enabled = true;
    d.flags.warning = true;
    d.flags.target_reached = true;
    d.flags.internal_limit = true;
    let sw = d.statusword();
    assert_eq!(
        sw,
        0x27 | SW_REMOTE | SW_VOLTAGE_ENABLED | SW_WARNING | SW_TARGET_REACHED | SW_INTERNAL_LIMIT
    );
    expect_status(&d, OperationEnabled);
    d.flags.remote = false;
    assert_eq!(d.statusword() & SW_REMOTE, 0);
}

#[test]
fn master_side_command_words_drive_the_machine() {
    let mut d = drive_in(SwitchOnDisabled);
    for (c, s) in [
        (Command::Shutdown, ReadyToSwitchOn),
        (Command::SwitchOn, SwitchedOn),
        (Command::EnableOperation, OperationEnabled),
        (Command::QuickStop, QuickStopActive),
        (Command::DisableVoltage, SwitchOnDisabled),
    ] {
        d.handle_controlword(c.controlword());
        assert_eq!(State402::from_statusword(d.statusword()), Some(s));
    }
}
