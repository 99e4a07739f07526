//! The experiment loop through the HAL traits, on ideal axes: each axis reaches its
//! commanded position two cycles after the command (as a CSP drive with interpolation
//! does), and is "enabled" one cycle after it is asked. Checks the loop's plumbing: the
//! enable walk, staging, feedback, both phases, the Fig. 7 series.

use std::collections::VecDeque;
use std::convert::Infallible;

use tether_hal::axis::{
    AxisKind, Command, DriveState, DriveStatus, Encoder, EncoderSample, ErrorType, Mode,
    MotorDrive, StateRequest,
};
use tether_hal::cycle::{ControlCycle, CycleReport};
use tether_hal::Instant;
use tether_host::report::metrics::tracking;
use tether_host::run::{enable_all, run_experiment, LoopPlacement, Observer, RunPlan};
use tether_host::teleop::{build_model, TeleopSettings};
use tether_models::puma::FollowerRig;
use tether_models::stewart::LeaderRig;

struct IdealAxis {
    state: DriveState,
    wants_enable: bool,
    pipeline: VecDeque<(f64, f64)>,
    now: (f64, f64),
    kind: AxisKind,
}

impl ErrorType for IdealAxis {
    type Error = Infallible;
}

impl MotorDrive for IdealAxis {
    fn request(&mut self, r: StateRequest) -> Result<(), Infallible> {
        self.wants_enable = r == StateRequest::Enable;
        Ok(())
    }
    fn set_mode(&mut self, _: Mode) -> Result<(), Infallible> {
        Ok(())
    }
    fn set_command(&mut self, c: Command) -> Result<(), Infallible> {
        if let Command::Position {
            position,
            velocity_ff,
        } = c
        {
            self.pipeline.push_back((position, velocity_ff));
        }
        Ok(())
    }
    fn status(&self) -> DriveStatus {
        DriveStatus {
            state: self.state,
            mode: Some(Mode::Position),
            current_a: 0.0,
            effort: 0.0,
            sample_time: Instant::ZERO,
        }
    }
    fn kind(&self) -> AxisKind {
        self.kind
    }
}

impl Encoder for IdealAxis {
    fn sample(&self) -> Result<EncoderSample, Infallible> {
        Ok(EncoderSample {
            position: self.now.0,
            velocity: self.now.1,
            sample_time: Instant::ZERO,
        })
    }
}

struct IdealRig {
    axes: Vec<IdealAxis>,
    index: u64,
}

impl IdealRig {
    fn new(start: [f64; 6], kind: AxisKind) -> Self {
        IdealRig {
            axes: start
                .iter()
                .map(|&p| IdealAxis {
                    state: DriveState::Disabled,
                    wants_enable: false,
                    pipeline: VecDeque::from(vec![(p, 0.0)]),
                    now: (p, 0.0),
                    kind,
                })
                .collect(),
            index: 0,
        }
    }
}

impl ControlCycle for IdealRig {
    type Axis = IdealAxis;
    type Error = Infallible;
    fn axes(&mut self) -> &mut [IdealAxis] {
        &mut self.axes
    }
    async fn cycle(&mut self) -> Result<CycleReport, Infallible> {
        for a in &mut self.axes {
            // Two cycles from command to measurement: keep one command in flight.
            while a.pipeline.len() > 1 {
                a.now = a.pipeline.pop_front().unwrap();
            }
            if a.wants_enable {
                a.state = DriveState::Enabled;
            }
        }
        self.index += 1;
        Ok(CycleReport {
            index: self.index,
            sync_time: Instant::ZERO,
            missing_feedback: 0,
        })
    }
}

struct Count(usize);
impl Observer for Count {
    fn cycle(
        &mut self,
        _: tether_host::teleop::Phase,
        _: &tether_host::teleop::Feedback,
        _: &tether_host::teleop::Setpoints,
        _: &tether_host::teleop::CycleRecord,
        _: &tether_host::run::AxisCurrents,
    ) {
        self.0 += 1;
    }
}

#[tokio::test]
async fn both_phases_run_through_the_hal_and_track() {
    let model = build_model(
        &LeaderRig::paper(),
        &FollowerRig::standard(),
        &TeleopSettings::default(),
    );
    let legs0: [f64; 6] = model.joint_map.leg_neutral_m;
    let q0: [f64; 6] = model.joint_map.joint_rest_rad;
    let mut leader = IdealRig::new(legs0, AxisKind::Linear);
    let mut follower = IdealRig::new(q0, AxisKind::Rotary);
    let plan = RunPlan {
        period_s: 0.002,
        phase_duration_s: 5.0,
        enable_timeout_cycles: 10,
        placement: LoopPlacement::Drive,
    };
    enable_all(&mut leader, &mut follower, &plan).await.unwrap();
    let mut obs = Count(0);
    let exp = run_experiment(&mut leader, &mut follower, model, &plan, &mut obs)
        .await
        .unwrap();
    assert_eq!(obs.0, 5000);
    assert_eq!(exp.speeds.len(), 2500);
    let m = tracking(&exp.speeds, 1.0);
    eprintln!(
        "ideal rig through the HAL: worst axis {:.3} %",
        m.worst_percent()
    );
    assert!(m.worst_percent() < 0.5, "{:?}", m);
    assert_eq!(exp.workspace_violations, 0);
}
