//! The parameters a drive is "flashed" with: cascade tuning, motor rating, protection.
//! They are written into the object dictionary at boot and again after an NMT reset, the
//! way a real drive restores its stored parameters.

use crate::control::CascadeConfig;

/// What the drive knows about its motor.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(deny_unknown_fields))]
pub struct MotorRating {
    /// Rated (continuous) current, A: the 1000 ‰ of 0x6078 and 0x6073.
    pub rated_current_a: f32,
    /// Torque constant, N·m/A: rated torque 0x6076 = Kt × rated current.
    pub torque_constant_n_m_per_a: f32,
    /// Rated speed, motor rpm, where the data sheet gives one: the simulator reports the
    /// time each motor runs above it (a drive does not limit to it).
    #[cfg_attr(feature = "std", serde(default))]
    pub rated_speed_rpm: Option<f32>,
}

/// Protection thresholds.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(deny_unknown_fields))]
pub struct Protection {
    /// Instantaneous over-current trip, A (fault 0x2310).
    pub over_current_trip_a: f32,
    /// Supply below this is a fault (0x3220), V; 0 disables.
    pub supply_min_v: f32,
    /// Supply above this is a fault (0x3210), V; 0 disables.
    pub supply_max_v: f32,
    /// CSP following-error window, motor rad (0x6065); 0 disables.
    pub following_error_window_rad: f32,
    /// How long the window may be exceeded, ms (0x6066).
    pub following_error_timeout_ms: u16,
    /// Quick-stop deceleration, motor rad/s² (0x6085).
    pub quick_stop_deceleration_rad_s2: f32,
}

/// Everything a drive is configured with before it boots.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(deny_unknown_fields))]
pub struct DriveParams {
    /// The three-stage cascade.
    pub cascade: CascadeConfig,
    /// Motor rating for unit scaling.
    pub motor: MotorRating,
    /// Protection thresholds.
    pub protection: Protection,
    /// Producer heartbeat period, ms (0x1017).
    pub heartbeat_ms: u16,
}
