//! The two-phase experiment against ideal axes: every axis reaches its commanded value two
//! cycles after the command (one SYNC to apply it, one period of interpolation), as the
//! simulated drives do when they track perfectly. What is left is the controller's own
//! error: mapping, DLS, integration, delays.

use nalgebra::Vector6;
use tether_host::report::metrics::{tracking, SpeedSeries};
use tether_host::teleop::{build_model, DampingSettings, Feedback, Teleop, TeleopSettings};
use tether_models::puma::FollowerRig;
use tether_models::stewart::LeaderRig;

const PERIOD_S: f64 = 0.002;
const CYCLES: usize = 2500; // 5 s: one period of trajectory (80)

struct DelayLine {
    legs: Vec<(Vector6<f64>, Vector6<f64>)>,
    joints: Vec<(Vector6<f64>, Vector6<f64>)>,
}

fn run_phase(teleop: &mut Teleop, series: Option<&mut SpeedSeries>) {
    let rest = teleop.rest_setpoints();
    let mut line = DelayLine {
        legs: vec![(rest.leader_legs_m, Vector6::zeros()); 2],
        joints: vec![(rest.follower_q_rad, Vector6::zeros()); 2],
    };
    let mut series = series;
    for _ in 0..CYCLES {
        let k = line.legs.len() - 2;
        let fb = Feedback {
            leader_legs_m: line.legs[k].0,
            leader_leg_speeds_m_s: line.legs[k].1,
            follower_q_rad: line.joints[k].0,
            follower_qd_rad_s: line.joints[k].1,
        };
        let (sp, rec) = teleop.step(&fb).unwrap();
        line.legs.push((sp.leader_legs_m, sp.leader_leg_speeds_m_s));
        line.joints.push((sp.follower_q_rad, sp.follower_qd_rad_s));
        if let Some(s) = series.as_deref_mut() {
            s.push(
                rec.t_s,
                rec.follower_twist_desired,
                rec.follower_twist_actual,
            );
        }
    }
}

fn experiment(settings: &TeleopSettings) -> f64 {
    let model = build_model(&LeaderRig::paper(), &FollowerRig::standard(), settings);
    let mut record = Teleop::record(model.clone(), PERIOD_S);
    run_phase(&mut record, None);
    let recording = record.into_recording();
    let mut track = Teleop::track(model, recording);
    let mut series = SpeedSeries::default();
    run_phase(&mut track, Some(&mut series));
    let m = tracking(&series, 1.0);
    for a in &m.axes {
        eprintln!(
            "  {}: RMS {:.3e} = {:.3} % of peak {:.3e}",
            a.axis, a.rms_error, a.rms_error_percent_of_peak, a.peak_desired
        );
    }
    assert_eq!(track.workspace_violations, 0);
    m.worst_percent()
}

#[test]
fn the_controller_alone_tracks_within_a_fraction_of_a_percent() {
    let worst = experiment(&TeleopSettings::default());
    eprintln!("ideal axes, defaults: worst axis {worst:.3} %");
    assert!(worst < 0.2, "{worst} %");
}

#[test]
fn open_loop_fixed_damping_deviates_more_than_adaptive() {
    let open = |damping| TeleopSettings {
        damping,
        clik_gain_per_s: 0.0,
        ..TeleopSettings::default()
    };
    let fixed = experiment(&open(DampingSettings::Fixed { lambda: 0.1 }));
    let adaptive = experiment(&open(DampingSettings::Manipulability {
        lambda_max: 0.1,
        w0_m3: 0.02,
    }));
    eprintln!("open loop: fixed λ=0.1 worst {fixed:.2} %, adaptive worst {adaptive:.2} %");
    assert!(
        fixed > adaptive,
        "DLS with fixed λ distorts the mapping far from singularities"
    );
}

#[test]
fn the_default_lookahead_is_the_chain_delay() {
    // Command → leader measured: 2 cycles; leader measured → follower measured: 2 cycles;
    // the leader is commanded one cycle ahead already: 2 + 2 − 1 = 3.
    let errors: Vec<f64> = (0..6)
        .map(|l| {
            experiment(&TeleopSettings {
                lookahead_cycles: l,
                ..TeleopSettings::default()
            })
        })
        .collect();
    eprintln!("worst axis % by lookahead 0..5: {errors:.3?}");
    let best = (0..errors.len())
        .min_by(|&a, &b| errors[a].total_cmp(&errors[b]))
        .unwrap();
    assert_eq!(best, TeleopSettings::default().lookahead_cycles);
}
