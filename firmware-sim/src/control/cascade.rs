//! The paper's three-stage cascade for one axis (eqs. 52–58): position PID (optionally
//! followed by the lag compensator of eq. 55) → speed PID → current PI → bridge voltage.
//!
//! Each stage runs at a rate of its own, as drive firmware does: [`Cascade::tick`] is called
//! at the current-loop rate; the speed loop runs every `speed_divider` ticks and the position
//! loop every `position_divider` speed-loop runs. Which stages run is the CiA 402 mode's
//! choice ([`Stage`]): CSP runs all three, CSV the speed and current loops, CST the current
//! loop only.
//!
//! Everything is on the **motor side**: encoder counts, motor rad/s, armature amperes. The
//! drive's unit scaling (load side ↔ motor side) lives in the object dictionary layer.

use core::f32::consts::PI;

use super::lag::{LagCompensator, LagParams};
use super::pid::{Pid, PidGains};

/// Which stages of the cascade run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Bridge off (not enabled, fault): the motor coasts.
    Off,
    /// Current loop on a current set point (CST).
    Current,
    /// Speed and current loops on a speed set point (CSV, and quick stop / halt ramps).
    Speed,
    /// All three loops on a position set point (CSP).
    Position,
}

/// Static configuration of one axis' cascade.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(deny_unknown_fields))]
pub struct CascadeConfig {
    /// Current PI: A → V; its `output_limit` is the largest voltage the loop may ask for.
    pub current: PidGains,
    /// Speed PID: rad/s → A; its `output_limit` is the current limit Ia,max.
    pub speed: PidGains,
    /// Position PID: rad → rad/s; its `output_limit` is the speed limit.
    pub position: PidGains,
    /// Lag compensator on the position stage's output (eq. 55); `None` for none.
    #[cfg_attr(feature = "std", serde(default))]
    pub lag: Option<LagParams>,
    /// Current-loop period, s (e.g. 100e-6 for 10 kHz).
    pub current_period_s: f32,
    /// Speed loop runs every this many current-loop ticks (≥ 1).
    pub speed_divider: u16,
    /// Position loop runs every this many speed-loop runs (≥ 1).
    pub position_divider: u16,
    /// Encoder counts per motor revolution.
    pub counts_per_revolution: u32,
    /// Time constant of the speed estimate's low-pass filter, s (0: raw differences).
    #[cfg_attr(feature = "std", serde(default))]
    pub speed_filter_s: f32,
    /// Back-EMF feed-forward on the current loop, V·s/rad (0 to disable): the loop then
    /// only has to supply R·i, which keeps it fast at high speed.
    #[cfg_attr(feature = "std", serde(default))]
    pub back_emf_feedforward_v_s_per_rad: f32,
}

impl CascadeConfig {
    /// Speed-loop period, s.
    pub fn speed_period_s(&self) -> f32 {
        self.current_period_s * self.speed_divider.max(1) as f32
    }

    /// Position-loop period, s.
    pub fn position_period_s(&self) -> f32 {
        self.speed_period_s() * self.position_divider.max(1) as f32
    }

    /// Motor radians per encoder count.
    pub fn rad_per_count(&self) -> f32 {
        2.0 * PI / self.counts_per_revolution.max(1) as f32
    }
}

/// What the loops aim at this tick. Unused fields are ignored by the stage that runs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Setpoint {
    /// Position target, encoder counts (CSP).
    pub position_counts: i64,
    /// Speed target (CSV) or speed feed-forward added after the position stage (CSP), rad/s.
    pub speed_rad_s: f32,
    /// Current target (CST) or current feed-forward added after the speed stage, A.
    pub current_a: f32,
}

/// What the sensors say this tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Measurement {
    /// Unwrapped encoder position, counts.
    pub position_counts: i64,
    /// Armature current, A.
    pub current_a: f32,
    /// Supply voltage, V.
    pub supply_v: f32,
}

/// What the cascade commands this tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Output {
    /// Bridge duty in [−1, 1].
    pub duty: f32,
    /// Voltage the current loop asked for, V (before the supply limit).
    pub voltage_v: f32,
    /// Speed reference in force, rad/s.
    pub speed_ref_rad_s: f32,
    /// Current reference in force, A.
    pub current_ref_a: f32,
    /// Bit 0 position, bit 1 speed, bit 2 current stage saturated; bit 3 supply limit.
    pub saturation: u8,
}

/// One axis' cascade with its state.
#[derive(Clone, Copy, Debug)]
pub struct Cascade {
    config: CascadeConfig,
    current: Pid,
    speed: Pid,
    position: Pid,
    lag: LagCompensator,
    speed_countdown: u16,
    position_countdown: u16,
    stage: Stage,
    last_counts: Option<i64>,
    speed_est_rad_s: f32,
    speed_ref_rad_s: f32,
    current_ref_a: f32,
    saturation: u8,
    // Fixed by the configuration, derived once instead of every tick (same values: the
    // same expressions): motor rad per count, speed-loop period, the speed filter's h/(τ+h).
    rad_per_count: f32,
    speed_period_s: f32,
    speed_filter_alpha: f32,
}

impl Cascade {
    /// A cascade at rest, bridge off.
    pub fn new(config: CascadeConfig) -> Self {
        Cascade {
            current: Pid::new(config.current, config.current_period_s),
            speed: Pid::new(config.speed, config.speed_period_s()),
            position: Pid::new(config.position, config.position_period_s()),
            lag: match config.lag {
                Some(p) => LagCompensator::new(p, config.position_period_s()),
                None => LagCompensator::identity(),
            },
            config,
            speed_countdown: 0,
            position_countdown: 0,
            stage: Stage::Off,
            last_counts: None,
            speed_est_rad_s: 0.0,
            speed_ref_rad_s: 0.0,
            current_ref_a: 0.0,
            saturation: 0,
            rad_per_count: config.rad_per_count(),
            speed_period_s: config.speed_period_s(),
            speed_filter_alpha: config.speed_period_s()
                / (config.speed_filter_s + config.speed_period_s()),
        }
    }

    /// The configuration in use.
    pub fn config(&self) -> &CascadeConfig {
        &self.config
    }

    /// Replace gains and lag (e.g. after an SDO write); periods and resolution stay.
    pub fn set_tuning(
        &mut self,
        current: PidGains,
        speed: PidGains,
        position: PidGains,
        lag: Option<LagParams>,
    ) {
        self.config.current = current;
        self.config.speed = speed;
        self.config.position = position;
        self.config.lag = lag;
        self.current.set_gains(current);
        self.speed.set_gains(speed);
        self.position.set_gains(position);
        self.lag = match lag {
            Some(p) => LagCompensator::new(p, self.config.position_period_s()),
            None => LagCompensator::identity(),
        };
    }

    /// The filtered speed estimate, motor rad/s.
    pub fn speed_estimate_rad_s(&self) -> f32 {
        self.speed_est_rad_s
    }

    /// One current-loop tick.
    pub fn tick(&mut self, stage: Stage, setpoint: &Setpoint, m: &Measurement) -> Output {
        if stage != self.stage {
            self.change_stage(stage);
        }
        let cfg = &self.config;
        let (speed_divider, position_divider) = (cfg.speed_divider, cfg.position_divider);
        let (position_limit, speed_limit) = (cfg.position.output_limit, cfg.speed.output_limit);
        let back_emf_v_s_per_rad = cfg.back_emf_feedforward_v_s_per_rad;
        // Down-counters, not a modulo of a tick count: no glitch when a count wraps.
        let speed_due = self.speed_countdown == 0;
        if speed_due {
            self.speed_countdown = speed_divider.max(1);
        }
        self.speed_countdown -= 1;
        let position_due = speed_due && self.position_countdown == 0;
        if speed_due {
            if self.position_countdown == 0 {
                self.position_countdown = position_divider.max(1);
            }
            self.position_countdown -= 1;
        }

        if speed_due {
            self.estimate_speed(m.position_counts);
        }
        if stage == Stage::Off {
            self.saturation = 0;
            return Output::default();
        }

        if stage == Stage::Position && position_due {
            // Integer error first: exact whatever the absolute position.
            let error_rad =
                (setpoint.position_counts - m.position_counts) as f32 * self.rad_per_count;
            let pid = self.position.update_error(error_rad, self.speed_est_rad_s);
            let limit = position_limit;
            self.speed_ref_rad_s =
                (self.lag.update(pid) + setpoint.speed_rad_s).clamp(-limit, limit);
            self.set_bit(0, self.position.is_saturated());
        }
        if stage == Stage::Speed {
            self.speed_ref_rad_s = setpoint.speed_rad_s;
        }
        if matches!(stage, Stage::Speed | Stage::Position) && speed_due {
            let pid = self
                .speed
                .update(self.speed_ref_rad_s, self.speed_est_rad_s);
            let limit = speed_limit;
            self.current_ref_a = (pid + setpoint.current_a).clamp(-limit, limit);
            self.set_bit(1, self.speed.is_saturated());
        }
        if stage == Stage::Current {
            let limit = speed_limit;
            self.current_ref_a = setpoint.current_a.clamp(-limit, limit);
        }

        let feedforward_v = back_emf_v_s_per_rad * self.speed_est_rad_s;
        let pi = self.current.update(self.current_ref_a, m.current_a);
        let voltage_v = pi + feedforward_v;
        self.set_bit(2, self.current.is_saturated());
        let supply = if m.supply_v.is_finite() && m.supply_v > 0.0 {
            m.supply_v
        } else {
            0.0
        };
        let duty = if supply > 0.0 {
            (voltage_v / supply).clamp(-1.0, 1.0)
        } else {
            0.0
        };
        self.set_bit(3, voltage_v.abs() > supply);
        Output {
            duty,
            voltage_v,
            speed_ref_rad_s: self.speed_ref_rad_s,
            current_ref_a: self.current_ref_a,
            saturation: self.saturation,
        }
    }

    fn set_bit(&mut self, bit: u8, on: bool) {
        if on {
            self.saturation |= 1 << bit;
        } else {
            self.saturation &= !(1 << bit);
        }
    }

    fn estimate_speed(&mut self, counts: i64) {
        if let Some(last) = self.last_counts {
            let raw = (counts - last) as f32 * self.rad_per_count / self.speed_period_s;
            self.speed_est_rad_s = super::flush_subnormal(
                self.speed_est_rad_s + self.speed_filter_alpha * (raw - self.speed_est_rad_s),
            );
        }
        self.last_counts = Some(counts);
    }

    // Bumpless entry into a stage: the stages that start running begin from rest, and the
    // references of the stage above start from where the plant is.
    fn change_stage(&mut self, stage: Stage) {
        self.position.reset();
        self.lag.reset();
        self.speed.reset();
        self.current.reset();
        self.speed_ref_rad_s = if stage == Stage::Speed {
            self.speed_est_rad_s
        } else {
            0.0
        };
        self.current_ref_a = 0.0;
        self.stage = stage;
    }
}
