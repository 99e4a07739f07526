//! [`SplitMix64`]: the one small seeded generator of the project — frame loss in the
//! simulator, sensor noise, and the randomised inputs of tests. Deterministic (a seed gives
//! the same sequence on every machine), no allocation, `no_std`; not for cryptography.
//! SplitMix64 is Steele, Lea and Flood's (OOPSLA 2014), the seeder of Java's
//! `SplittableRandom` and of xoshiro: every seed, 0 included, gives a full-period sequence.
//! A crate (`rand`) would bring a trait zoo for four call sites; this is twelve lines.

/// SplitMix64 (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// The generator seeded with `seed`.
    pub const fn new(seed: u64) -> Self {
        SplitMix64 { state: seed }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1), 53 bits.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [-1, 1), 53 bits.
    pub fn symmetric(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_reference_sequence() {
        // The first outputs for seed 1234567 of the authors' C reference (splitmix64.c).
        let mut g = SplitMix64::new(1_234_567);
        assert_eq!(g.next_u64(), 6_457_827_717_110_365_317);
        assert_eq!(g.next_u64(), 3_203_168_211_198_807_973);
        assert_eq!(g.next_u64(), 9_817_491_932_198_370_423);
    }

    #[test]
    fn unit_and_symmetric_stay_in_range_with_the_right_mean() {
        let mut g = SplitMix64::new(7);
        let (mut sum_u, mut sum_s) = (0.0, 0.0);
        for _ in 0..100_000 {
            let (u, s) = (g.unit(), g.symmetric());
            assert!((0.0..1.0).contains(&u) && (-1.0..1.0).contains(&s));
            sum_u += u;
            sum_s += s;
        }
        assert!((sum_u / 1e5 - 0.5).abs() < 0.01, "{}", sum_u / 1e5);
        assert!((sum_s / 1e5).abs() < 0.01, "{}", sum_s / 1e5);
    }
}
