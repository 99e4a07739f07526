//! Damped-least-squares inverse of the Jacobian (eq. 77) and the damping laws.
//!
//! `J* = (JᵀJ + λ² I)⁻¹ Jᵀ`, solved by a fixed-size 6×6 Cholesky (no heap). With λ = 0
//! and a non-singular J it is J⁻¹. Near a singularity a λ > 0 bounds the joint rates at
//! the price of a task-space error; [`Damping`] says when and how much:
//!
//! - [`Damping::Fixed`]: one λ everywhere (the paper leaves λ open).
//! - [`Damping::Manipulability`]: Nakamura & Hanafusa (1986) style, damping only near
//!   singularities: `λ² = λ_max² (1 − (w/w₀)²)` for `w < w₀`, else 0, with Yoshikawa's
//!   manipulability `w = √det(J Jᵀ) = |det J|`.
//! - [`Damping::SmallestSingularValue`]: Chiaverini (1997): `λ² = λ_max² (1 − (σ₆/ε)²)`
//!   for `σ₆ < ε`, with σ₆ the smallest singular value (an eigen-solve: slower).
//!
//! Units: J mixes m/rad (rows 1–3) and rad/rad (rows 4–6), so w is in m³ and λ in the
//! rows' units; choose w₀ from the manipulability of the working pose (see the rig's rest
//! pose).

use nalgebra::{Cholesky, Matrix6, SymmetricEigen, Vector6};

/// How λ is chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Damping {
    /// Constant λ (≥ 0).
    Fixed {
        /// The damping factor.
        lambda: f64,
    },
    /// `λ² = λ_max² (1 − (w/w₀)²)` below `w₀`, else 0.
    Manipulability {
        /// Damping at w = 0.
        lambda_max: f64,
        /// Manipulability below which damping starts, m³.
        w0: f64,
    },
    /// `λ² = λ_max² (1 − (σ₆/ε)²)` below `ε`, else 0.
    SmallestSingularValue {
        /// Damping at σ₆ = 0.
        lambda_max: f64,
        /// Singular value below which damping starts.
        epsilon: f64,
    },
}

/// The DLS system could not be solved.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DlsError {
    /// `JᵀJ + λ²I` is not positive definite: λ = 0 at a singular J (or NaN input).
    Singular,
}

impl core::fmt::Display for DlsError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            DlsError::Singular => {
                write!(f, "JᵀJ + λ²I is singular: use λ > 0 near singular poses")
            }
        }
    }
}

impl std::error::Error for DlsError {}

/// Yoshikawa's manipulability `w = √det(J Jᵀ) = |det J|` for a square J.
pub fn manipulability(j: &Matrix6<f64>) -> f64 {
    j.determinant().abs()
}

/// Smallest singular value of J (square root of the smallest eigenvalue of JᵀJ).
pub fn smallest_singular_value(j: &Matrix6<f64>) -> f64 {
    let eig = SymmetricEigen::new(j.transpose() * j);
    eig.eigenvalues.min().max(0.0).sqrt()
}

impl Damping {
    /// λ for this Jacobian.
    pub fn lambda(&self, j: &Matrix6<f64>) -> f64 {
        match *self {
            Damping::Fixed { lambda } => lambda,
            Damping::Manipulability { lambda_max, w0 } => ramp(lambda_max, manipulability(j), w0),
            Damping::SmallestSingularValue {
                lambda_max,
                epsilon,
            } => ramp(lambda_max, smallest_singular_value(j), epsilon),
        }
    }
}

fn ramp(lambda_max: f64, measure: f64, threshold: f64) -> f64 {
    if measure >= threshold || threshold <= 0.0 {
        0.0
    } else {
        let r = measure / threshold;
        lambda_max * (1.0 - r * r).sqrt()
    }
}

/// A damped solution `q̇ = J* ẋ` with the damping used.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DlsSolution {
    /// Joint rates, rad/s.
    pub qd: Vector6<f64>,
    /// The λ applied.
    pub lambda: f64,
}

impl Damping {
    /// `q̇ = J* ẋ` with λ from this law, in one pass: for [`Damping::Manipulability`] the
    /// Cholesky factor of JᵀJ gives `w = Π Lᵢᵢ = |det J|`, and it is reused when λ = 0, so
    /// the adaptive law costs no more than a fixed λ away from singularities.
    pub fn solve(&self, j: &Matrix6<f64>, twist: &Vector6<f64>) -> Result<DlsSolution, DlsError> {
        let jt = j.transpose();
        let rhs = jt * twist;
        let lambda = match *self {
            Damping::Manipulability { lambda_max, w0 } => {
                let a = jt * j;
                if let Some(chol) = Cholesky::new(a) {
                    let l = chol.l_dirty();
                    let w: f64 = (0..6).map(|i| l[(i, i)]).product();
                    let lambda = ramp(lambda_max, w, w0);
                    if lambda == 0.0 {
                        return Ok(DlsSolution {
                            qd: chol.solve(&rhs),
                            lambda,
                        });
                    }
                    lambda
                } else {
                    lambda_max
                }
            }
            _ => self.lambda(j),
        };
        let chol = normal_matrix(j, &jt, lambda)?;
        Ok(DlsSolution {
            qd: chol.solve(&rhs),
            lambda,
        })
    }
}

/// `J* = (JᵀJ + λ²I)⁻¹ Jᵀ` (eq. 77).
pub fn dls_inverse(j: &Matrix6<f64>, lambda: f64) -> Result<Matrix6<f64>, DlsError> {
    let jt = j.transpose();
    let chol = normal_matrix(j, &jt, lambda)?;
    Ok(chol.solve(&jt))
}

/// `q̇ = J* ẋ` without forming J*, cheaper when only one twist is mapped.
pub fn dls_solve(
    j: &Matrix6<f64>,
    lambda: f64,
    twist: &Vector6<f64>,
) -> Result<Vector6<f64>, DlsError> {
    let jt = j.transpose();
    let chol = normal_matrix(j, &jt, lambda)?;
    Ok(chol.solve(&(jt * twist)))
}

fn normal_matrix(
    j: &Matrix6<f64>,
    jt: &Matrix6<f64>,
    lambda: f64,
) -> Result<Cholesky<f64, nalgebra::U6>, DlsError> {
    let mut a = jt * j;
    let l2 = lambda * lambda;
    for i in 0..6 {
        a[(i, i)] += l2;
    }
    // Cholesky also "succeeds" on matrices that are singular to round-off; treat a
    // vanishing pivot as singular so λ = 0 at a singular pose is reported, not garbage.
    let scale = a.diagonal().max().max(f64::MIN_POSITIVE);
    let chol = Cholesky::new(a).ok_or(DlsError::Singular)?;
    let l = chol.l_dirty();
    let min_pivot = (0..6).map(|i| l[(i, i)]).fold(f64::INFINITY, f64::min);
    let pivot_ok = min_pivot * min_pivot > 1e-14 * scale;
    if !pivot_ok {
        return Err(DlsError::Singular);
    }
    Ok(chol)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_is_zero_above_threshold_and_lambda_max_at_zero() {
        assert_eq!(ramp(0.1, 2.0, 1.0), 0.0);
        assert_eq!(ramp(0.1, 0.0, 1.0), 0.1);
        let mid = ramp(0.1, 0.5, 1.0);
        assert!(mid > 0.0 && mid < 0.1);
    }

    #[test]
    fn zero_lambda_at_a_singular_matrix_is_an_error() {
        let mut j = Matrix6::identity();
        j[(5, 5)] = 0.0;
        assert_eq!(dls_inverse(&j, 0.0), Err(DlsError::Singular));
        assert!(dls_inverse(&j, 0.1).is_ok());
    }
}
