//! Per-axis control loops of the drive firmware: PID stages, the lag compensator and the
//! three-stage cascade that combines them.

pub mod cascade;
pub mod lag;
pub mod pid;

/// Flush a subnormal filter state to zero, as a drive MCU's FPU does in flush-to-zero
/// mode (Cortex-M4F "RunFast"). A state decaying toward zero (a speed estimate while the
/// axis holds still, a derivative filter) otherwise ends in subnormals, which x86 handles
/// ~100x slower: in a CSP hold they made a third of the cascade's time.
#[inline]
pub fn flush_subnormal(x: f32) -> f32 {
    if x.abs() < f32::MIN_POSITIVE {
        0.0
    } else {
        x
    }
}

pub use cascade::{Cascade, CascadeConfig, Measurement, Output, Setpoint, Stage};
pub use lag::{LagCompensator, LagParams};
pub use pid::{Pid, PidGains};

#[cfg(test)]
mod tests {
    use super::flush_subnormal;

    #[test]
    fn only_subnormals_flush() {
        assert_eq!(flush_subnormal(f32::MIN_POSITIVE / 2.0), 0.0);
        assert_eq!(flush_subnormal(-f32::MIN_POSITIVE / 8.0), 0.0);
        assert_eq!(flush_subnormal(f32::MIN_POSITIVE), f32::MIN_POSITIVE);
        assert_eq!(flush_subnormal(-1e-30), -1e-30);
        assert!(flush_subnormal(f32::NAN).is_nan(), "NaN is not hidden");
        assert_eq!(flush_subnormal(f32::INFINITY), f32::INFINITY);
    }
}
