//! The cascade against a real DC-motor model (tether-models' exact-RL armature and a rigid
//! rotor): a Stewart leg motor with the leg's reflected inertia, as a drive would see it.

use tether_firmware_sim::control::{
    Cascade, CascadeConfig, LagParams, Measurement, PidGains, Setpoint, Stage,
};
use tether_models::motor::{Armature, DcMotorParams};

const SUPPLY_V: f64 = 24.0;
const DT_S: f64 = 100e-6;
const CPR: u32 = 4096;

fn stewart_motor() -> DcMotorParams {
    DcMotorParams {
        resistance_ohm: 3.6,
        inductance_h: 0.22e-3,
        torque_constant_n_m_per_a: 0.0117,
        back_emf_v_s_per_rad: 0.011746,
        rotor_inertia_kg_m2: 1.85e-7,
        viscous_n_m_s_per_rad: 1e-7,
        coulomb_positive_n_m: 0.0,
        coulomb_negative_n_m: 0.0,
        max_current_a: 3.4,
    }
}

fn config(lag: Option<LagParams>) -> CascadeConfig {
    CascadeConfig {
        current: PidGains {
            kp: 1.4,
            ki: 22_000.0,
            kd: 0.0,
            derivative_filter_s: 0.0,
            output_limit: 24.0,
        },
        speed: PidGains {
            kp: 0.03,
            ki: 4.0,
            kd: 0.0,
            derivative_filter_s: 0.0,
            output_limit: 3.4,
        },
        position: PidGains {
            kp: 100.0,
            ki: 0.0,
            kd: 0.0,
            derivative_filter_s: 0.0,
            output_limit: 1800.0,
        },
        lag,
        current_period_s: DT_S as f32,
        speed_divider: 2,
        position_divider: 5,
        counts_per_revolution: CPR,
        speed_filter_s: 0.3e-3,
        back_emf_feedforward_v_s_per_rad: 0.011746,
    }
}

/// One motor + load inertia, stepped like the plants do: exact RL, semi-implicit rotor.
struct Axis {
    armature: Armature,
    inertia_kg_m2: f64,
    angle_rad: f64,
    speed_rad_s: f64,
    load_torque_n_m: f64,
}

impl Axis {
    fn new() -> Self {
        // Rotor + ball screw (ib = 9e-5 kg·m² through the 16:1 belt) + negligible leg mass.
        Axis {
            armature: Armature::new(stewart_motor()),
            inertia_kg_m2: 1.85e-7 + 9e-5 / 256.0,
            angle_rad: 0.0,
            speed_rad_s: 0.0,
            load_torque_n_m: 1.2e-4, // the platform's weight share through the screw
        }
    }

    fn counts(&self) -> i64 {
        (self.angle_rad / (2.0 * std::f64::consts::PI) * CPR as f64).floor() as i64
    }

    fn step(&mut self, duty: f32) {
        self.armature
            .step(duty as f64 * SUPPLY_V, SUPPLY_V, self.speed_rad_s, DT_S);
        let p = self.armature.params();
        let torque = self.armature.torque_n_m()
            - p.friction_torque_n_m(self.speed_rad_s, 1e-3)
            - self.load_torque_n_m;
        self.speed_rad_s += torque / self.inertia_kg_m2 * DT_S;
        self.angle_rad += self.speed_rad_s * DT_S;
    }

    fn measure(&self) -> Measurement {
        Measurement {
            position_counts: self.counts(),
            current_a: self.armature.current_a() as f32,
            supply_v: SUPPLY_V as f32,
        }
    }
}

#[test]
fn csv_follows_a_speed_step_within_the_stated_settle_time() {
    let mut axis = Axis::new();
    let mut cascade = Cascade::new(config(None));
    let target = 1000.0f32; // rad/s, about 9 500 rpm
    let sp = Setpoint {
        speed_rad_s: target,
        ..Setpoint::default()
    };
    let mut settled_at = None;
    let mut peak_current: f64 = 0.0;
    for k in 0..2000 {
        let out = cascade.tick(Stage::Speed, &sp, &axis.measure());
        axis.step(out.duty);
        peak_current = peak_current.max(axis.armature.current_a().abs());
        let within = (axis.speed_rad_s - target as f64).abs() < 0.02 * target as f64;
        match (within, settled_at) {
            (true, None) => settled_at = Some(k),
            (false, Some(_)) => settled_at = None,
            _ => {}
        }
    }
    let settle_s = settled_at.expect("never settled") as f64 * DT_S;
    eprintln!(
        "CSV step 0→1000 rad/s: settled to ±2 % in {:.1} ms, peak current {peak_current:.2} A",
        settle_s * 1e3
    );
    // Current-limited acceleration alone needs J·ω/(Kt·Imax) = 13 ms; allow the loop 3× that.
    assert!(settle_s < 0.040, "settle {settle_s}");
    assert!(
        peak_current <= 3.4 * 1.05,
        "current limit exceeded: {peak_current}"
    );
}

#[test]
fn csp_tracks_the_papers_leg_motion_closely() {
    // A leg of trajectory (80): 0.2 Hz sine of ~0.035 m stroke amplitude → motor side
    // amplitude A = 0.027 m / (lead/(2πγ)) rad.
    let rad_per_m = 2.0 * std::f64::consts::PI * 16.0 / 0.002;
    let amp_rad = 0.027 * rad_per_m;
    let w = 2.0 * std::f64::consts::PI * 0.2;
    for lag in [
        None,
        Some(LagParams {
            t1_s: 0.02,
            t2_s: 0.04,
        }),
    ] {
        let mut axis = Axis::new();
        let mut cascade = Cascade::new(config(lag));
        let mut sum_sq = 0.0;
        let mut peak_speed_err: f64 = 0.0;
        let n = (5.0 / DT_S) as usize;
        let mut count = 0;
        for k in 0..n {
            let t = k as f64 * DT_S;
            let pos = amp_rad * (w * t).sin();
            let vel = amp_rad * w * (w * t).cos();
            let sp = Setpoint {
                position_counts: (pos / (2.0 * std::f64::consts::PI) * CPR as f64).round() as i64,
                speed_rad_s: vel as f32,
                current_a: 0.0,
            };
            let out = cascade.tick(Stage::Position, &sp, &axis.measure());
            axis.step(out.duty);
            if t > 1.0 {
                let e = axis.speed_rad_s - vel;
                sum_sq += e * e;
                count += 1;
                peak_speed_err = peak_speed_err.max(e.abs());
            }
        }
        let rms = (sum_sq / count as f64).sqrt();
        let peak = amp_rad * w;
        eprintln!(
            "CSP sine, lag {lag:?}: RMS speed error {rms:.2} rad/s = {:.3} % of peak {peak:.0} rad/s",
            100.0 * rms / peak
        );
        assert!(rms < 0.02 * peak, "RMS speed error {rms} vs peak {peak}");
    }
}

#[test]
fn off_stage_commands_nothing_and_bridge_coasts() {
    let mut cascade = Cascade::new(config(None));
    let axis = Axis::new();
    let out = cascade.tick(
        Stage::Off,
        &Setpoint {
            speed_rad_s: 100.0,
            ..Default::default()
        },
        &axis.measure(),
    );
    assert_eq!(out.duty, 0.0);
}

#[test]
fn identical_runs_are_bit_for_bit_identical() {
    let run = || {
        let mut axis = Axis::new();
        let mut cascade = Cascade::new(config(Some(LagParams {
            t1_s: 0.01,
            t2_s: 0.03,
        })));
        for k in 0..5000 {
            let sp = Setpoint {
                position_counts: (k / 10) as i64,
                ..Default::default()
            };
            let out = cascade.tick(Stage::Position, &sp, &axis.measure());
            axis.step(out.duty);
        }
        (
            axis.angle_rad.to_bits(),
            axis.armature.current_a().to_bits(),
        )
    };
    assert_eq!(run(), run());
}
