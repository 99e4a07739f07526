//! Solving `A x = b` for a 6×6 symmetric positive-definite `A` (the mass matrices of both
//! plants, every physics step). nalgebra's generic `Cholesky` took about a sixth of the
//! simulator's time; this is its square-root-free form (A = L D Lᵀ, then two triangular
//! solves) on plain arrays, with fixed loop bounds the compiler unrolls.

use nalgebra::{Matrix6, Vector6};

/// `x` with `A x = b`, or `None` when `A` is not (numerically) positive definite. Reads
/// only the lower triangle of `A`.
pub fn solve_spd6(a: &Matrix6<f64>, b: &Vector6<f64>) -> Option<Vector6<f64>> {
    // A = L D Lᵀ with unit lower L (no square roots), D > 0 exactly when A is positive
    // definite. l[i][j], j < i, row-major; inv_d the reciprocal pivots (six divisions).
    let mut l = [[0.0f64; 6]; 6];
    let mut d = [0.0f64; 6];
    let mut inv_d = [0.0f64; 6];
    for j in 0..6 {
        // w[k] = L[j][k] D[k], reused by the whole column below the pivot.
        let mut w = [0.0f64; 6];
        let mut dj = a[(j, j)];
        for k in 0..j {
            w[k] = l[j][k] * d[k];
            dj -= l[j][k] * w[k];
        }
        // Also refuses NaN.
        if dj.is_nan() || dj <= 0.0 {
            return None;
        }
        d[j] = dj;
        inv_d[j] = 1.0 / dj;
        for i in (j + 1)..6 {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= l[i][k] * w[k];
            }
            l[i][j] = s * inv_d[j];
        }
    }
    // L y = b, z = D⁻¹ y, Lᵀ x = z.
    let mut x = [0.0f64; 6];
    for i in 0..6 {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * x[k];
        }
        x[i] = s;
    }
    for i in 0..6 {
        x[i] *= inv_d[i];
    }
    for i in (0..6).rev() {
        let mut s = x[i];
        for k in (i + 1)..6 {
            s -= l[k][i] * x[k];
        }
        x[i] = s;
    }
    Some(Vector6::from_column_slice(&x))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Cholesky;

    fn spd(seed: u64) -> Matrix6<f64> {
        // A = Bᵀ B + εI from the project's seeded generator.
        let mut g = crate::rng::SplitMix64::new(seed);
        let b = Matrix6::from_fn(|_, _| g.symmetric());
        b.transpose() * b + Matrix6::identity() * 1e-3
    }

    #[test]
    fn agrees_with_nalgebra_on_spd_systems() {
        for seed in 0..200 {
            let a = spd(seed);
            let b = Vector6::from_fn(|i, _| (i as f64 + 1.0) * 0.37 - seed as f64 * 1e-3);
            let ours = solve_spd6(&a, &b).unwrap();
            let theirs = Cholesky::new(a).unwrap().solve(&b);
            let rel = (ours - theirs).norm() / theirs.norm();
            assert!(rel < 1e-10, "seed {seed}: relative difference {rel}");
            // And it is a solution.
            assert!((a * ours - b).norm() < 1e-9 * b.norm() * a.norm());
        }
    }

    #[test]
    fn refuses_matrices_that_are_not_positive_definite() {
        let mut a = Matrix6::identity();
        a[(3, 3)] = -1.0;
        assert!(solve_spd6(&a, &Vector6::zeros()).is_none());
        a[(3, 3)] = f64::NAN;
        assert!(solve_spd6(&a, &Vector6::zeros()).is_none());
        assert!(solve_spd6(&Matrix6::zeros(), &Vector6::zeros()).is_none());
    }
}
