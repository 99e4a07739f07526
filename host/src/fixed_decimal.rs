//! Fixed-point decimal formatting of `f64`, the same text as `format!("{x:.N}")`, faster.
//!
//! The telemetry writes some 60 numbers a cycle with 5 to 9 decimals. `core::fmt` prints
//! each exactly (the exact binary value rounded half-to-even), at about 100 ns a number.
//! Nearly always that is just the integer nearest to |x|·10^N, and one multiplication
//! finds it: the product is off by at most half an ulp, so unless it lies that close to a
//! half-integer the nearest integer is certain. Only those rare cases (and ties, large
//! values, NaN, ±∞) take `core::fmt`. The tests hold the output to `format!` on a million
//! values.

use std::fmt::Write as _;

/// Powers of ten up to 10^15, all exact in `f64`.
const POW10: [f64; 16] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
];

/// The same, as integers.
const POW10_U64: [u64; 16] = [
    1,
    10,
    100,
    1_000,
    10_000,
    100_000,
    1_000_000,
    10_000_000,
    100_000_000,
    1_000_000_000,
    10_000_000_000,
    100_000_000_000,
    1_000_000_000_000,
    10_000_000_000_000,
    100_000_000_000_000,
    1_000_000_000_000_000,
];

/// Append `x` with `decimals` digits after the point: exactly what
/// `write!(out, "{x:.decimals$}")` appends.
pub fn push_fixed(out: &mut String, x: f64, decimals: usize) {
    if !push_fast(out, x, decimals) {
        let _ = write!(out, "{x:.decimals$}");
    }
}

/// The common case; `false` (having appended nothing) when `core::fmt` must decide.
fn push_fast(out: &mut String, x: f64, decimals: usize) -> bool {
    let (Some(&scale), Some(&unit)) = (POW10.get(decimals), POW10_U64.get(decimals)) else {
        return false;
    };
    let y = x.abs() * scale;
    // Below 2^52 the integer part and the fraction y − ⌊y⌋ are exact.
    if y.is_nan() || y >= 4_503_599_627_370_496.0 {
        return false;
    }
    let fraction = y - y.floor();
    // |y − |x|·10^N| ≤ ulp(y)/2 ≤ y·2^-53: twice that away from the half-integer, the
    // nearest integer to the exact product is the nearest integer to y.
    let margin = y * (1.0 / 4_503_599_627_370_496.0) + f64::MIN_POSITIVE;
    if (fraction - 0.5).abs() <= margin {
        return false;
    }
    let n = if fraction > 0.5 {
        y.floor() as u64 + 1
    } else {
        y.floor() as u64
    };
    // `core::fmt` keeps the sign of a negative number that rounds to zero, and of −0.
    if x.is_sign_negative() {
        out.push('-');
    }
    push_u64(out, n / unit);
    if decimals > 0 {
        out.push('.');
        let frac = n % unit;
        let mut digits = [b'0'; 16];
        let mut rest = frac;
        for d in digits[..decimals].iter_mut().rev() {
            *d = b'0' + (rest % 10) as u8;
            rest /= 10;
        }
        for &d in &digits[..decimals] {
            out.push(char::from(d));
        }
    }
    true
}

/// Append `n` in decimal.
pub(crate) fn push_u64(out: &mut String, mut n: u64) {
    let mut buf = [0u8; 20];
    let mut i = buf.len();
    loop {
        i -= 1;
        buf[i] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    for &d in &buf[i..] {
        out.push(char::from(d));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixed(x: f64, decimals: usize) -> String {
        let mut s = String::new();
        push_fixed(&mut s, x, decimals);
        s
    }

    fn assert_like_fmt(x: f64, decimals: usize) {
        assert_eq!(
            fixed(x, decimals),
            format!("{x:.decimals$}"),
            "{x:e} with {decimals} decimals"
        );
    }

    #[test]
    fn edge_cases_read_as_core_fmt_writes_them() {
        let cases = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.5,
            1.5,
            2.5,
            -2.5,
            0.125,
            0.0625,
            1e-10,
            -1e-10,
            4e-10,
            5e-10,
            6e-10,
            0.9999999995,
            0.99999999949,
            -0.9999999995,
            123456.789,
            1e15,
            4.5e15,
            1e300,
            f64::MIN_POSITIVE,
            f64::MAX,
            f64::EPSILON,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for x in cases {
            for d in [0, 1, 3, 5, 6, 9, 12, 15, 16, 20] {
                assert_like_fmt(x, d);
            }
        }
    }

    #[test]
    fn a_million_values_read_as_core_fmt_writes_them() {
        // SplitMix64: values of every magnitude the telemetry sees, and beyond.
        let mut state = 0x5EED_u64;
        let mut next = || {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        };
        let (mut fast, mut plain) = (0, 0);
        for i in 0..1_000_000u32 {
            let r = next();
            let mantissa = (r >> 11) as f64 / (1u64 << 53) as f64;
            let exponent = (r & 0x3F) as i32 - 40; // 1e-12 … 1e7
            let sign = if r & 0x40 != 0 { -1.0 } else { 1.0 };
            let x = sign * mantissa * 2f64.powi(exponent);
            // Some exact decimals near rounding boundaries, too.
            let x = if i % 7 == 0 {
                (x * 1e6).round() / 1e6 + 5e-10 * sign
            } else {
                x
            };
            let d = [5, 6, 9][(r >> 8) as usize % 3];
            if i % 7 != 0 {
                plain += 1;
                fast += usize::from(push_fast(&mut String::new(), x, d));
            }
            assert_like_fmt(x, d);
        }
        // Away from constructed near-ties the fast path decides nearly every value; the
        // rest are the few whose |x|·10^9 passes 2^52 (|x| > 4.5e6).
        assert!(fast * 100 > plain * 98, "fast path {fast} of {plain}");
    }
}
