//! A simulated rig: one plant, six drive firmwares on its axes, coupled through the
//! simulated peripherals, stepped at the physics rate.
//!
//! Each physics step: latch every sensor from the plant (encoder angle, armature current,
//! supply), run every drive's current-loop tick, turn the bridge duties into terminal
//! voltages, step the plant. Drives' protocol timers (heartbeat, SDO timeouts) fire at
//! their deadlines inside the interval being simulated.
//!
//! Holding brakes: a drive's brake is engaged whenever its bridge enable pin is low (CiA
//! 402: outside Operation enabled and the quick-stop / fault-reaction ramps) and when the
//! drive is dead ([`AxisFaults::silent`]); the plant then locks that axis
//! ([`Plant::set_brake`]). So a rig whose drives are not yet enabled holds its pose
//! instead of falling.
//!
//! Faults can be injected at once ([`SimRig::set_faults`]) or scheduled for a simulated
//! time ([`SimRig::schedule_fault`]); scheduled ones take effect at the first physics step
//! at or after their time.
//!
//! The rig is sans-I/O too: frames in through [`SimRig::handle_frame`], frames out through
//! [`SimRig::poll_transmit`], time through [`SimRig::advance_to`]. The lock-step and
//! real-time runners in [`super::runner`] are the only places that know about buses and
//! clocks.

use tether_canopen::NodeId;
use tether_hal::can::Frame;
use tether_hal::peripheral::HBridge;
use tether_hal::time::Duration;
use tether_hal::Instant;
use tether_models::plant::{Plant, StepReport};

use super::peripherals::{SimCurrentSense, SimEncoder, SimPin, SimPwm, SimSupply};
use crate::drive::{DriveFirmware, DriveParams, FirmwareError, HalBoard};

/// The board of a simulated drive: HAL peripherals that are plain registers.
pub type SimBoard = HalBoard<SimPwm, SimPwm, SimPin, SimEncoder, SimCurrentSense, SimSupply>;

/// Faults the simulator can inject per axis (what a test asks of the hardware).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AxisFaults {
    /// The drive stops answering and stops driving (power loss of its logic).
    pub silent: bool,
    /// The encoder counter freezes.
    pub encoder_stuck: bool,
    /// Added to the current sense reading, A (looks like an over-current).
    pub current_offset_a: f32,
}

/// One change to an axis' injected faults (what a scheduled fault does).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FaultChange {
    /// Set or clear [`AxisFaults::silent`].
    Silent(bool),
    /// Set or clear [`AxisFaults::encoder_stuck`].
    EncoderStuck(bool),
    /// Set [`AxisFaults::current_offset_a`], A.
    CurrentOffsetA(f32),
}

impl FaultChange {
    fn apply(self, f: &mut AxisFaults) {
        match self {
            FaultChange::Silent(on) => f.silent = on,
            FaultChange::EncoderStuck(on) => f.encoder_stuck = on,
            FaultChange::CurrentOffsetA(a) => f.current_offset_a = a,
        }
    }
}

/// Settings of a simulated rig.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigSettings {
    /// Node ids of the six drives, in axis order.
    pub node_ids: [u8; 6],
    /// Physics (and current-loop) step, s.
    pub physics_step_s: f64,
    /// Supply voltage, V.
    pub supply_v: f64,
    /// Encoder counts per motor revolution.
    pub counts_per_revolution: u32,
    /// PWM timer resolution (steps of full duty).
    pub pwm_steps: u16,
    /// Current-sense full scale, A, and noise amplitude, A.
    pub current_sense_full_scale_a: f32,
    /// Uniform current-sense noise, ±A (0 for none).
    pub current_noise_a: f32,
}

/// What a rig did since it started.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RigStats {
    /// Physics steps taken.
    pub steps: u64,
    /// Steps in which the plant clipped some axis' terminal voltage to the supply (the
    /// drives limit their own duty first, so this stays 0 unless a drive asks for more than
    /// full duty; see the per-axis `*_limited_steps` for the drives' own limiting).
    pub voltage_clipped_steps: u64,
    /// Steps in which some axis sat at a hard stop.
    pub hard_stop_steps: u64,
    /// Largest |current| seen on any axis, A.
    pub peak_current_a: f64,
    /// Largest |terminal voltage| applied on any axis, V.
    pub peak_voltage_v: f64,
    /// Largest |motor speed| on any axis, rad/s.
    pub peak_motor_speed_rad_s: f64,
    /// Per axis: steps in which the drive's speed stage held its current reference at the
    /// current limit (Ia,max).
    pub current_limited_steps: [u64; 6],
    /// Per axis: steps in which the drive's current loop asked for more voltage than it
    /// may apply (its output limit, or full duty on the supply).
    pub voltage_limited_steps: [u64; 6],
    /// Per axis: steps with |current| above the motor's rated current.
    pub above_rated_current_steps: [u64; 6],
    /// Per axis: steps with |motor speed| above the motor's rated speed (0 where the drive
    /// parameters give none).
    pub above_rated_speed_steps: [u64; 6],
    /// Per axis: largest |motor speed|, rad/s, and largest |current|, A.
    pub peak_axis_speed_rad_s: [f64; 6],
    /// See `peak_axis_speed_rad_s`.
    pub peak_axis_current_a: [f64; 6],
}

/// One plant with six drives.
pub struct SimRig<P: Plant> {
    plant: P,
    drives: Vec<DriveFirmware<SimBoard>>,
    faults: [AxisFaults; 6],
    settings: RigSettings,
    time: Instant,
    step: Duration,
    stats: RigStats,
    last_report: StepReport,
    // Bit i: axis i's brake is engaged (mirrors what the plant was told).
    brakes: u8,
    // Scheduled fault changes, sorted by time (stable: same-time changes in given order).
    schedule: Vec<(Instant, usize, FaultChange)>,
}

impl<P: Plant> SimRig<P> {
    /// Build the rig: six drives flashed with `params`, sensors latched from the plant's
    /// initial state, brakes engaged, not yet booted.
    pub fn new(
        plant: P,
        params: DriveParams,
        settings: RigSettings,
    ) -> Result<Self, FirmwareError> {
        Self::with_axis_params(plant, [params; 6], settings)
    }

    /// [`Self::new`] with parameters per axis (a rig whose motors differ, like the PUMA's).
    /// The encoder resolution and current-loop period of each are taken from `settings`.
    pub fn with_axis_params(
        mut plant: P,
        params: [DriveParams; 6],
        settings: RigSettings,
    ) -> Result<Self, FirmwareError> {
        let mut drives = Vec::with_capacity(6);
        for (axis, (&id, params)) in settings.node_ids.iter().zip(params).enumerate() {
            let node = NodeId::new(id).ok_or(FirmwareError::Parameter(
                0x0000,
                id,
                tether_canopen::AbortCode::InvalidValue,
            ))?;
            let bridge = HBridge::new(
                SimPwm::new(settings.pwm_steps),
                SimPwm::new(settings.pwm_steps),
            )
            .map_err(|e| match e {})?;
            let board = SimBoard {
                bridge,
                enable: SimPin::default(),
                encoder: SimEncoder::new(settings.counts_per_revolution),
                current: SimCurrentSense::new(
                    settings.current_sense_full_scale_a,
                    settings.current_noise_a,
                    0x5EED_0000 + axis as u64,
                ),
                supply: SimSupply {
                    voltage_v: settings.supply_v as f32,
                },
            };
            let mut p = params;
            p.cascade.counts_per_revolution = settings.counts_per_revolution;
            p.cascade.current_period_s = settings.physics_step_s as f32;
            drives.push(DriveFirmware::new(node, p, board)?);
        }
        for i in 0..6 {
            plant.set_brake(i, true); // every bridge starts disabled
        }
        let mut rig = SimRig {
            plant,
            drives,
            faults: [AxisFaults::default(); 6],
            settings,
            time: Instant::ZERO,
            step: Duration::from_nanos((settings.physics_step_s * 1e9).round() as u64),
            stats: RigStats::default(),
            last_report: StepReport::default(),
            brakes: 0x3F,
            schedule: Vec::new(),
        };
        rig.latch_sensors();
        Ok(rig)
    }

    /// Boot every drive (boot-up messages go out).
    pub fn boot(&mut self) {
        self.apply_due_faults();
        let now = self.time;
        for (d, f) in self.drives.iter_mut().zip(&self.faults) {
            if !f.silent {
                d.boot(now);
            }
        }
    }

    /// Simulated time.
    pub fn time(&self) -> Instant {
        self.time
    }

    /// The time [`Self::advance_to`]`(t)` leaves the rig at: it runs whole physics steps,
    /// so the last step boundary at or before `t` (now, if `t` is not a step away).
    pub fn time_reached_by(&self, t: Instant) -> Instant {
        let step = u64::try_from(self.step.as_nanos())
            .unwrap_or(u64::MAX)
            .max(1);
        let steps = t.as_nanos().saturating_sub(self.time.as_nanos()) / step;
        Instant::from_nanos(self.time.as_nanos() + steps * step)
    }

    /// The plant.
    pub fn plant(&self) -> &P {
        &self.plant
    }

    /// The plant, to set an initial state.
    pub fn plant_mut(&mut self) -> &mut P {
        &mut self.plant
    }

    /// The drives, in axis order.
    pub fn drives(&self) -> &[DriveFirmware<SimBoard>] {
        &self.drives
    }

    /// What the rig did so far.
    pub fn stats(&self) -> RigStats {
        self.stats
    }

    /// The settings the rig was built with.
    pub fn settings(&self) -> &RigSettings {
        &self.settings
    }

    /// The physics step.
    pub fn physics_step(&self) -> Duration {
        self.step
    }

    /// Bitmask of axes whose holding brake is engaged.
    pub fn brakes(&self) -> u8 {
        self.brakes
    }

    /// The faults injected on axis `axis` now.
    pub fn faults(&self, axis: usize) -> Option<AxisFaults> {
        self.faults.get(axis).copied()
    }

    /// The communication cycle period 0x1006 of the first live drive (the host writes it
    /// at bring-up; every drive of a rig gets the same), `None` while it is 0.
    pub fn communication_cycle_period(&self) -> Option<Duration> {
        let d = self.live_drive()?;
        let us = d.node().od().read_u32(0x1006, 0).ok()?;
        (us > 0).then(|| Duration::from_micros(u64::from(us)))
    }

    /// The COB-ID the drives take as SYNC (0x1005 of the first live drive, default 0x080).
    pub fn sync_cob_id(&self) -> u16 {
        self.live_drive()
            .and_then(|d| d.node().od().read_u32(0x1005, 0).ok())
            .map_or(0x080, |v| (v & 0x7FF) as u16)
    }

    fn live_drive(&self) -> Option<&DriveFirmware<SimBoard>> {
        self.drives
            .iter()
            .zip(&self.faults)
            .find(|(_, f)| !f.silent)
            .map(|(d, _)| d)
    }

    /// Schedule a fault change on axis `axis` for simulated time `at` (applied at the first
    /// physics step at or after it; at once if `at` has passed). Out-of-range axes are
    /// ignored.
    pub fn schedule_fault(&mut self, at: Instant, axis: usize, change: FaultChange) {
        if axis >= 6 {
            return;
        }
        let pos = self.schedule.partition_point(|(t, _, _)| *t <= at);
        self.schedule.insert(pos, (at, axis, change));
        self.apply_due_faults();
    }

    fn apply_due_faults(&mut self) {
        while let Some(&(t, axis, change)) = self.schedule.first() {
            if t > self.time {
                break;
            }
            self.schedule.remove(0);
            let mut f = self.faults[axis];
            change.apply(&mut f);
            self.set_faults(axis, f);
        }
    }

    /// Inject (or clear) faults on axis `axis`.
    pub fn set_faults(&mut self, axis: usize, faults: AxisFaults) {
        if let (Some(slot), Some(d)) = (self.faults.get_mut(axis), self.drives.get_mut(axis)) {
            *slot = faults;
            let b = d.board_mut();
            b.encoder.stuck = faults.encoder_stuck;
            b.current.offset_a = faults.current_offset_a;
        }
    }

    /// A frame from the bus, at the current simulated time, to every drive.
    pub fn handle_frame<F: Frame>(&mut self, frame: &F) {
        let now = self.time;
        for (d, f) in self.drives.iter_mut().zip(&self.faults) {
            if !f.silent {
                d.handle_frame(now, frame);
            }
        }
    }

    /// The next frame any drive wants to send (drives in axis order).
    pub fn poll_transmit<F: Frame>(&mut self) -> Option<F> {
        self.drives
            .iter_mut()
            .zip(&self.faults)
            .filter(|(_, f)| !f.silent)
            .find_map(|(d, _)| d.poll_transmit())
    }

    /// Simulate up to `t` (whole physics steps; protocol timers fire on the way). Frames the
    /// drives produce meanwhile wait in their queues: drain [`Self::poll_transmit`] after.
    pub fn advance_to(&mut self, t: Instant) {
        while self.time + self.step <= t {
            if !self.schedule.is_empty() {
                self.apply_due_faults();
            }
            self.fire_timers();
            self.step_physics();
        }
        self.apply_due_faults();
        self.fire_timers();
    }

    fn fire_timers(&mut self) {
        let now = self.time;
        for (d, f) in self.drives.iter_mut().zip(&self.faults) {
            if !f.silent && d.poll_timeout().is_some_and(|t| t <= now) {
                d.handle_timeout(now);
            }
        }
    }

    fn latch_sensors(&mut self) {
        for (i, d) in self.drives.iter_mut().enumerate() {
            let b = d.board_mut();
            b.encoder.set_motor_angle_rad(self.plant.motor_angle_rad(i));
            b.current.set_current_a(self.plant.current_a(i));
        }
    }

    fn step_physics(&mut self) {
        let now = self.time;
        let supply = self.settings.supply_v;
        let mut volts = [0.0f64; 6];
        let mut brakes = 0u8;
        for (i, (d, f)) in self.drives.iter_mut().zip(&self.faults).enumerate() {
            if f.silent {
                self.plant.set_open_circuit(i, true); // a dead drive's bridge is off
                brakes |= 1 << i; // and its spring-applied brake holds
                continue;
            }
            d.tick(now);
            let b = d.board();
            let (a, c) = (b.bridge_positive_fraction(), b.bridge_negative_fraction());
            volts[i] = if b.enable.is_high() {
                (a - c) * supply
            } else {
                brakes |= 1 << i;
                0.0
            };
        }
        if brakes != self.brakes {
            for i in 0..6 {
                let engaged = brakes & (1 << i) != 0;
                if engaged != (self.brakes & (1 << i) != 0) {
                    self.plant.set_brake(i, engaged);
                }
            }
            self.brakes = brakes;
        }
        let dt = self.settings.physics_step_s;
        self.last_report = self.plant.step(&volts, dt);
        self.time += self.step;
        self.latch_sensors();
        self.record(&volts);
    }

    fn record(&mut self, volts: &[f64; 6]) {
        let s = &mut self.stats;
        s.steps += 1;
        s.voltage_clipped_steps += u64::from(self.last_report.voltage_clipped != 0);
        s.hard_stop_steps += u64::from(self.last_report.at_hard_stop != 0);
        for (i, v) in volts.iter().enumerate() {
            let current_a = self.plant.current_a(i).abs();
            let speed_rad_s = self.plant.motor_speed_rad_s(i).abs();
            s.peak_current_a = s.peak_current_a.max(current_a);
            s.peak_voltage_v = s.peak_voltage_v.max(v.abs().min(self.settings.supply_v));
            s.peak_motor_speed_rad_s = s.peak_motor_speed_rad_s.max(speed_rad_s);
            s.peak_axis_speed_rad_s[i] = s.peak_axis_speed_rad_s[i].max(speed_rad_s);
            s.peak_axis_current_a[i] = s.peak_axis_current_a[i].max(current_a);
            let Some(d) = self.drives.get(i) else {
                continue;
            };
            // A silent drive's bridge is off: what its firmware last did is not applied.
            let limits = if self.faults[i].silent {
                0
            } else {
                d.output_limits()
            };
            s.current_limited_steps[i] += u64::from(limits & 0b0010 != 0);
            s.voltage_limited_steps[i] += u64::from(limits & 0b1100 != 0);
            let rating = &d.params().motor;
            s.above_rated_current_steps[i] +=
                u64::from(current_a > f64::from(rating.rated_current_a));
            if let Some(rpm) = rating.rated_speed_rpm {
                let rated_rad_s = f64::from(rpm) * core::f64::consts::TAU / 60.0;
                s.above_rated_speed_steps[i] += u64::from(speed_rad_s > rated_rad_s);
            }
        }
    }
}

/// The two half-bridge duties of a simulated board, for the coupling to the plant.
pub trait BridgeReadout {
    /// Duty of the positive half, 0..1.
    fn bridge_positive_fraction(&self) -> f64;
    /// Duty of the negative half, 0..1.
    fn bridge_negative_fraction(&self) -> f64;
}

impl BridgeReadout for SimBoard {
    fn bridge_positive_fraction(&self) -> f64 {
        self.bridge.positive().fraction()
    }
    fn bridge_negative_fraction(&self) -> f64 {
        self.bridge.negative().fraction()
    }
}
