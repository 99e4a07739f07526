//! The transcendental functions of the models, from the `libm` crate (a port of musl's)
//! rather than the platform's C library.
//!
//! Why: glibc picks an implementation at load time by CPU (an FMA variant where the CPU has
//! FMA), so the last bits of `sin` and `exp` depend on the machine. With one portable
//! implementation a lock-step run gives the same bits on every x86-64 (and in the
//! software-emulated CI VM, whose emulated FMA made glibc's `sincos` the follower plant's
//! bottleneck there: 159 µs of a 160 µs step).

/// `(sin x, cos x)`.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    libm::sincos(x)
}

/// `eˣ`.
#[inline]
pub fn exp(x: f64) -> f64 {
    libm::exp(x)
}

/// A subnormal state (below 2.2e-308) flushed to zero. A velocity or current decaying toward
/// zero while an axis holds still reaches subnormals after a few seconds of 10 kHz steps,
/// and x86 computes with them ~100× slower: the plants flush their states each step.
#[inline]
pub fn flush_subnormal(x: f64) -> f64 {
    if x.abs() < f64::MIN_POSITIVE {
        0.0
    } else {
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agrees_with_the_platform_to_an_ulp() {
        for k in -2000..2000 {
            let x = f64::from(k) * 0.00731;
            let (s, c) = sin_cos(x);
            assert!((s - x.sin()).abs() <= 2.0 * f64::EPSILON * x.sin().abs().max(1e-300));
            assert!((c - x.cos()).abs() <= 2.0 * f64::EPSILON * x.cos().abs().max(1e-300));
            let e = exp(x / 100.0);
            assert!((e - (x / 100.0).exp()).abs() <= 2.0 * f64::EPSILON * e);
        }
    }

    #[test]
    fn only_subnormals_flush() {
        assert_eq!(flush_subnormal(f64::MIN_POSITIVE / 4.0), 0.0);
        assert_eq!(flush_subnormal(-f64::MIN_POSITIVE), -f64::MIN_POSITIVE);
        assert_eq!(flush_subnormal(1e-300), 1e-300);
        assert!(flush_subnormal(f64::NAN).is_nan());
    }
}
