//! Minimal spatial (6D) algebra in base-frame Plücker coordinates, about the base origin.
//!
//! Motions are `(ω, v₀)`, v₀ the velocity of the body point at the origin; forces are
//! `(n₀, f)`, n₀ the moment about the origin. Because every quantity is expressed about
//! the same point, composite inertias are plain sums and no frame transforms are needed in
//! the recursions (Featherstone, *Rigid Body Dynamics Algorithms*, 2008, ch. 2).

use nalgebra::{Matrix3, Vector3};

/// A spatial motion vector `(ω, v₀)`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Motion {
    pub w: Vector3<f64>,
    pub v: Vector3<f64>,
}

/// A spatial force vector `(n₀, f)`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Force {
    pub n: Vector3<f64>,
    pub f: Vector3<f64>,
}

impl Motion {
    pub const ZERO: Motion = Motion {
        w: Vector3::new(0.0, 0.0, 0.0),
        v: Vector3::new(0.0, 0.0, 0.0),
    };

    /// Unit rotation about the axis `z` through the point `o`.
    #[inline]
    pub fn revolute(z: &Vector3<f64>, o: &Vector3<f64>) -> Motion {
        Motion {
            w: *z,
            v: o.cross(z),
        }
    }

    #[inline]
    pub fn scale(&self, s: f64) -> Motion {
        Motion {
            w: self.w * s,
            v: self.v * s,
        }
    }

    #[inline]
    pub fn add(&self, o: &Motion) -> Motion {
        Motion {
            w: self.w + o.w,
            v: self.v + o.v,
        }
    }

    /// `self × m` (motion cross motion).
    #[inline]
    pub fn cross(&self, m: &Motion) -> Motion {
        Motion {
            w: self.w.cross(&m.w),
            v: self.w.cross(&m.v) + self.v.cross(&m.w),
        }
    }

    /// `self ×* f` (motion cross force).
    #[inline]
    pub fn cross_force(&self, f: &Force) -> Force {
        Force {
            n: self.w.cross(&f.n) + self.v.cross(&f.f),
            f: self.w.cross(&f.f),
        }
    }

    /// Power pairing `m · f`.
    #[inline]
    pub fn dot(&self, f: &Force) -> f64 {
        self.w.dot(&f.n) + self.v.dot(&f.f)
    }
}

impl Force {
    pub const ZERO: Force = Force {
        n: Vector3::new(0.0, 0.0, 0.0),
        f: Vector3::new(0.0, 0.0, 0.0),
    };

    #[inline]
    pub fn add(&self, o: &Force) -> Force {
        Force {
            n: self.n + o.n,
            f: self.f + o.f,
        }
    }
}

/// A rigid body's spatial inertia about the origin: mass, first moment `h = m c` and
/// rotational inertia about the origin `Ī = I_c + m [c]ₓᵀ[c]ₓ`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct SpatialInertia {
    pub m: f64,
    pub h: Vector3<f64>,
    pub i: Matrix3<f64>,
}

impl SpatialInertia {
    pub const ZERO: SpatialInertia = SpatialInertia {
        m: 0.0,
        h: Vector3::new(0.0, 0.0, 0.0),
        i: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// A body of mass `m`, centre of mass `c` and inertia `i_c` about it (all in the base
    /// frame).
    #[inline]
    pub fn from_com(m: f64, c: &Vector3<f64>, i_c: &Matrix3<f64>) -> SpatialInertia {
        let cc = c.dot(c);
        let shift = Matrix3::from_diagonal_element(cc) - c * c.transpose();
        SpatialInertia {
            m,
            h: c * m,
            i: i_c + shift * m,
        }
    }

    #[inline]
    pub fn add(&self, o: &SpatialInertia) -> SpatialInertia {
        SpatialInertia {
            m: self.m + o.m,
            h: self.h + o.h,
            i: self.i + o.i,
        }
    }

    /// `I · m` (the momentum, or the force for an acceleration).
    #[inline]
    pub fn apply(&self, m: &Motion) -> Force {
        Force {
            n: self.i * m.w + self.h.cross(&m.v),
            f: m.v * self.m - self.h.cross(&m.w),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinetic_energy_of_a_spinning_point_mass_about_an_offset_axis() {
        // Point mass 2 kg at (1, 0, 0) turning about z through the origin at 3 rad/s:
        // KE = ½ m (ω r)² = 9 J.
        let body = SpatialInertia::from_com(2.0, &Vector3::x(), &Matrix3::zeros());
        let v = Motion::revolute(&Vector3::z(), &Vector3::zeros()).scale(3.0);
        assert!((0.5 * v.dot(&body.apply(&v)) - 9.0).abs() < 1e-12);
        // Same motion described about a parallel axis through (1, 0, 0): zero energy.
        let v = Motion::revolute(&Vector3::z(), &Vector3::x()).scale(3.0);
        assert!(v.dot(&body.apply(&v)).abs() < 1e-12);
    }
}
