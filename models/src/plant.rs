//! The interface every simulated rig offers the drive firmware's peripherals.
//!
//! A plant is six motor-driven axes. The simulator applies the six bridge voltages, steps
//! time, and reads back what real sensors would see: motor-shaft angle (for the encoder),
//! armature current (for the current sense) and the load-side axis position (leg length or
//! joint angle, for checking). Motor quantities are on the motor side of any gearing.

/// What one step of a plant reports beyond its state: the saturations and stops it hit, so
/// that a run can say so instead of hiding it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepReport {
    /// Bit `i` set: axis `i`'s commanded voltage exceeded the supply and was clipped.
    pub voltage_clipped: u8,
    /// Bit `i` set: axis `i` sits at a hard stop (joint limit or leg end of travel).
    pub at_hard_stop: u8,
}

/// A six-axis motor-driven plant.
pub trait Plant {
    /// Advance by `dt_s` seconds with these armature terminal voltages (V), held constant
    /// over the step. Voltages beyond the supply are clipped and reported.
    fn step(&mut self, terminal_voltage_v: &[f64; 6], dt_s: f64) -> StepReport;

    /// Disconnect (true) or reconnect axis `i`'s motor terminals: a drive whose bridge is
    /// off leaves its motor open (no current, no braking).
    fn set_open_circuit(&mut self, i: usize, open: bool);

    /// Engage (true) or release axis `i`'s holding brake. An engaged brake **locks** the
    /// axis: its velocity is zero and its position is held exactly (a rigid lock, not a
    /// finite holding torque), while the other axes move on under the constraint. Engaging
    /// a moving axis stops it like an inelastic impact. The motor's electrics are not
    /// touched: a locked motor still carries whatever current its terminals drive.
    fn set_brake(&mut self, i: usize, engaged: bool);

    /// Whether axis `i`'s brake is engaged (false for an axis that does not exist).
    fn brake_engaged(&self, i: usize) -> bool;

    /// Simulated time since the start, s.
    fn time_s(&self) -> f64;

    /// Motor-shaft angle of axis `i`, rad (what the encoder counts).
    fn motor_angle_rad(&self, i: usize) -> f64;

    /// Motor-shaft speed of axis `i`, rad/s.
    fn motor_speed_rad_s(&self, i: usize) -> f64;

    /// Armature current of axis `i`, A.
    fn current_a(&self, i: usize) -> f64;

    /// Load-side position of axis `i`: leg length in m (leader) or joint angle in rad
    /// (follower).
    fn axis_position(&self, i: usize) -> f64;

    /// Load-side velocity of axis `i`, m/s or rad/s.
    fn axis_velocity(&self, i: usize) -> f64;

    /// Load-side position per motor radian of axis `i` (m/rad or rad/rad), signed: the
    /// transmission the drive's unit scaling needs.
    fn axis_per_motor_rad(&self, i: usize) -> f64;

    /// Total mechanical + magnetic energy, J (for invariant tests).
    fn energy_j(&self) -> f64;
}
