//! Rigid-body dynamics of the PUMA 560 in the standard DH frames:
//! `M(q) q̈ + C(q, q̇) q̇ + g(q) = τ`, with the reflected rotor inertia `G² Jm` on the
//! diagonal of M (rotor gyroscopic coupling neglected, as in Corke's toolbox).
//!
//! Algorithms (Featherstone 2008), all in base-frame Plücker coordinates (see
//! [`super::spatial`]), allocation-free:
//! - inverse dynamics by the recursive Newton–Euler algorithm ([`PumaDynamics::rnea`]);
//! - mass matrix by the composite-rigid-body algorithm ([`PumaDynamics::mass_matrix`]);
//! - gravity from composite first moments ([`PumaDynamics::gravity_torque`]);
//! - Coriolis matrix from the **Christoffel symbols** of M, with ∂M/∂q in closed form
//!   ([`PumaDynamics::coriolis_matrix`]), so `Ṁ − 2C` is skew-symmetric;
//! - forward dynamics by Cholesky of M ([`PumaDynamics::forward_dynamics`]).
//!
//! Inertial data: Armstrong, Khatib & Burdick, "The explicit dynamic model and inertial
//! parameters of the PUMA 560 arm", ICRA 1986, as transcribed to standard frames in
//! P. Corke & B. Armstrong-Hélouvry, "A search for consensus among model parameters
//! reported for the PUMA 560 robot", ICRA 1994, and Corke's Robotics Toolbox for Python
//! 1.5 (`models.DH.Puma560`), against which this module was checked value by value and
//! numerically (gravity, mass matrix and RNEA, see `tests/puma_dynamics.rs`).

use nalgebra::{Cholesky, Matrix3, Matrix6, Vector3, Vector6};

use super::dh::DhChain;
use super::kinematics::Frames;
use super::spatial::{Force, Motion, SpatialInertia};

/// Inertial parameters of one link in its own (distal DH) frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkInertial {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Centre of mass in the link frame, m.
    pub com_m: Vector3<f64>,
    /// Principal moments about the centre of mass along the link-frame axes
    /// (Ixx, Iyy, Izz), kg·m².
    pub inertia_kg_m2: Vector3<f64>,
}

/// A physically doubtful but accepted inertial parameter (the check warns, never refuses).
#[derive(Clone, Debug, PartialEq)]
pub struct InertiaWarning {
    /// Joint/link index, 0-based.
    pub link: usize,
    /// What is wrong.
    pub message: String,
}

impl core::fmt::Display for InertiaWarning {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "link {}: {}", self.link + 1, self.message)
    }
}

/// Rigid-body model: kinematic chain, link inertias, reflected rotor inertias, gravity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PumaDynamics {
    /// The chain the inertias are expressed in (standard frames; its tool is ignored).
    pub chain: DhChain,
    /// Links 1–6.
    pub links: [LinkInertial; 6],
    /// Reflected rotor inertia `G² Jm` per joint, kg·m², added to the diagonal of M.
    pub rotor_reflected_kg_m2: [f64; 6],
    /// Gravitational acceleration, m/s², along −z of the base frame.
    pub gravity_m_s2: f64,
}

/// The dynamics could not be solved.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DynamicsError {
    /// M(q) is not positive definite (a rig with zero rotor inertia at a degenerate pose,
    /// or NaN in the state).
    MassMatrixNotPositiveDefinite,
}

impl core::fmt::Display for DynamicsError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            DynamicsError::MassMatrixNotPositiveDefinite => write!(
                f,
                "mass matrix not positive definite: check rotor inertias and the state"
            ),
        }
    }
}

impl std::error::Error for DynamicsError {}

/// Everything that depends on q only, computed once and shared by the algorithms.
#[derive(Clone, Copy, Debug)]
pub struct Configuration {
    /// World frames 0…6.
    pub frames: Frames,
    axes: [Motion; 6],
    bodies: [SpatialInertia; 6],
    // Composite inertia of links i…6, about the origin.
    composite: [SpatialInertia; 6],
}

impl Configuration {
    /// Centre of mass of link `i` (0-based) in the base frame, m.
    pub fn com(&self, i: usize) -> Vector3<f64> {
        if self.bodies[i].m > 0.0 {
            self.bodies[i].h / self.bodies[i].m
        } else {
            self.frames.origin[i + 1]
        }
    }
}

impl PumaDynamics {
    /// Armstrong–Khatib–Burdick inertias with the consensus rotor inertias and gear ratios
    /// (Corke & Armstrong-Hélouvry 1994), g = 9.81 m/s².
    ///
    /// Link 1 has no published mass (it does not enter τ₁ once the inertia is taken about
    /// the joint axis); only its Iyy (the axis term) is given. Link 3's inertia breaks the
    /// triangle inequality; see [`PumaDynamics::physical_warnings`].
    pub fn armstrong() -> Self {
        let link = |m: f64, c: [f64; 3], i: [f64; 3]| LinkInertial {
            mass_kg: m,
            com_m: Vector3::from(c),
            inertia_kg_m2: Vector3::from(i),
        };
        let links = [
            link(0.0, [0.0, 0.0, 0.0], [0.0, 0.35, 0.0]),
            link(17.4, [-0.3638, 0.006, 0.2275], [0.130, 0.524, 0.539]),
            link(4.8, [-0.0203, -0.0141, 0.070], [0.066, 0.086, 0.0125]),
            link(0.82, [0.0, 0.019, 0.0], [1.8e-3, 1.3e-3, 1.8e-3]),
            link(0.34, [0.0, 0.0, 0.0], [0.3e-3, 0.4e-3, 0.3e-3]),
            link(0.09, [0.0, 0.0, 0.032], [0.15e-3, 0.15e-3, 0.04e-3]),
        ];
        let jm = ARMSTRONG_ROTOR_INERTIA_KG_M2;
        let g = ARMSTRONG_GEAR_RATIOS;
        PumaDynamics {
            chain: DhChain::standard(),
            links,
            rotor_reflected_kg_m2: core::array::from_fn(|i| g[i] * g[i] * jm[i]),
            gravity_m_s2: 9.81,
        }
    }

    /// Physical-consistency check of the link inertias: each link must have
    /// non-negative principal moments satisfying the triangle inequality
    /// (Ixx + Iyy ≥ Izz and permutations), and a massless link should carry no inertia.
    /// Returns the doubts; an empty list means consistent. The Armstrong preset yields
    /// warnings for link 1 (inertia without mass, a single axis term) and link 3
    /// (0.066 + 0.0125 < 0.086): both are the published values and are kept.
    pub fn physical_warnings(&self) -> Vec<InertiaWarning> {
        let mut out = Vec::new();
        for (k, l) in self.links.iter().enumerate() {
            let i = l.inertia_kg_m2;
            for (a, b, c, name) in [
                (i.x, i.y, i.z, "Izz"),
                (i.y, i.z, i.x, "Ixx"),
                (i.z, i.x, i.y, "Iyy"),
            ] {
                if a + b < c * (1.0 - 1e-9) {
                    out.push(InertiaWarning {
                        link: k,
                        message: format!(
                            "principal inertias ({}, {}, {}) kg·m² break the triangle \
                             inequality ({name} exceeds the sum of the other two): not a \
                             realisable rigid body",
                            i.x, i.y, i.z
                        ),
                    });
                }
            }
            if l.mass_kg == 0.0 && i.norm() > 0.0 {
                out.push(InertiaWarning {
                    link: k,
                    message: "inertia given for a massless link".to_string(),
                });
            }
        }
        out
    }

    /// The q-dependent geometry and inertias.
    pub fn configure(&self, q: &Vector6<f64>) -> Configuration {
        let frames = self.chain.frames(q);
        let axes: [Motion; 6] =
            core::array::from_fn(|i| Motion::revolute(&frames.axis(i), &frames.origin[i]));
        let bodies: [SpatialInertia; 6] = core::array::from_fn(|i| {
            let l = &self.links[i];
            let r = &frames.rot[i + 1];
            let c = frames.origin[i + 1] + r * l.com_m;
            // R diag(I) Rᵀ = Σ I_k r_k r_kᵀ over the columns r_k of R.
            let mut i_c = Matrix3::zeros();
            for k in 0..3 {
                let col = r.column(k);
                i_c += col * col.transpose() * l.inertia_kg_m2[k];
            }
            SpatialInertia::from_com(l.mass_kg, &c, &i_c)
        });
        let mut composite = [SpatialInertia::ZERO; 6];
        let mut acc = SpatialInertia::ZERO;
        for i in (0..6).rev() {
            acc = acc.add(&bodies[i]);
            composite[i] = acc;
        }
        Configuration {
            frames,
            axes,
            bodies,
            composite,
        }
    }

    fn base_acceleration(&self, with_gravity: bool) -> Motion {
        // A fictitious upward base acceleration g models gravity (Featherstone §5.3).
        let g = if with_gravity { self.gravity_m_s2 } else { 0.0 };
        Motion {
            w: Vector3::zeros(),
            v: Vector3::new(0.0, 0.0, g),
        }
    }

    /// Inverse dynamics τ = M q̈ + C q̇ + g (rotor inertia included), by RNEA.
    pub fn rnea(&self, q: &Vector6<f64>, qd: &Vector6<f64>, qdd: &Vector6<f64>) -> Vector6<f64> {
        self.rnea_at(&self.configure(q), qd, qdd, true)
    }

    /// RNEA on a precomputed configuration; `with_gravity = false` drops g(q).
    pub fn rnea_at(
        &self,
        cfg: &Configuration,
        qd: &Vector6<f64>,
        qdd: &Vector6<f64>,
        with_gravity: bool,
    ) -> Vector6<f64> {
        let mut v = Motion::ZERO;
        let mut a = self.base_acceleration(with_gravity);
        let mut f = [Force::ZERO; 6];
        for i in 0..6 {
            let s = &cfg.axes[i];
            let vj = s.scale(qd[i]);
            v = v.add(&vj);
            a = a.add(&s.scale(qdd[i])).add(&v.cross(&vj));
            let b = &cfg.bodies[i];
            f[i] = b.apply(&a).add(&v.cross_force(&b.apply(&v)));
        }
        let mut tau = Vector6::zeros();
        let mut fc = Force::ZERO;
        for i in (0..6).rev() {
            fc = fc.add(&f[i]);
            tau[i] = cfg.axes[i].dot(&fc) + self.rotor_reflected_kg_m2[i] * qdd[i];
        }
        tau
    }

    /// Mass matrix M(q) (rotor inertia on the diagonal), by CRBA.
    pub fn mass_matrix(&self, q: &Vector6<f64>) -> Matrix6<f64> {
        self.mass_matrix_at(&self.configure(q))
    }

    /// CRBA on a precomputed configuration: `M_ij = s_j · (I^c_i s_i)` for j ≤ i.
    pub fn mass_matrix_at(&self, cfg: &Configuration) -> Matrix6<f64> {
        let mut m = Matrix6::zeros();
        for i in 0..6 {
            let fi = cfg.composite[i].apply(&cfg.axes[i]);
            for j in 0..=i {
                let mij = cfg.axes[j].dot(&fi);
                m[(i, j)] = mij;
                m[(j, i)] = mij;
            }
            m[(i, i)] += self.rotor_reflected_kg_m2[i];
        }
        m
    }

    /// Gravity torque g(q): the joint torque that holds the arm still.
    pub fn gravity_torque(&self, q: &Vector6<f64>) -> Vector6<f64> {
        self.gravity_torque_at(&self.configure(q))
    }

    /// Gravity torque on a precomputed configuration.
    pub fn gravity_torque_at(&self, cfg: &Configuration) -> Vector6<f64> {
        let a0 = self.base_acceleration(true);
        Vector6::from_fn(|i, _| cfg.axes[i].dot(&cfg.composite[i].apply(&a0)))
    }

    /// `C(q, q̇) q̇ + g(q)` (RNEA with q̈ = 0), what forward dynamics subtracts.
    pub fn bias_torque_at(&self, cfg: &Configuration, qd: &Vector6<f64>) -> Vector6<f64> {
        self.rnea_at(cfg, qd, &Vector6::zeros(), true)
    }

    /// ∂M/∂q_k for k = 0…5, in closed form (a joint-k rotation moves the bodies and axes
    /// beyond it rigidly; the rotor part is constant).
    pub fn mass_matrix_partials(&self, q: &Vector6<f64>) -> [Matrix6<f64>; 6] {
        let cfg = self.configure(q);
        let s = &cfg.axes;
        let mut d = [Matrix6::zeros(); 6];
        for r in 0..6 {
            let fr = cfg.composite[r].apply(&s[r]);
            for l in 0..=r {
                for (k, dk) in d.iter_mut().enumerate().skip(l) {
                    let v = if k <= r {
                        s[l].dot(&s[k].cross_force(&fr))
                    } else {
                        let ic = &cfg.composite[k];
                        -s[k].cross(&s[l]).dot(&ic.apply(&s[r]))
                            - s[k].cross(&s[r]).dot(&ic.apply(&s[l]))
                    };
                    dk[(r, l)] = v;
                    dk[(l, r)] = v;
                }
            }
        }
        d
    }

    /// Coriolis/centrifugal matrix from the Christoffel symbols of the first kind,
    /// `C_ij = Σ_k ½ (∂M_ij/∂q_k + ∂M_ik/∂q_j − ∂M_jk/∂q_i) q̇_k`.
    pub fn coriolis_matrix(&self, q: &Vector6<f64>, qd: &Vector6<f64>) -> Matrix6<f64> {
        let d = self.mass_matrix_partials(q);
        Matrix6::from_fn(|i, j| {
            (0..6)
                .map(|k| 0.5 * (d[k][(i, j)] + d[j][(i, k)] - d[i][(j, k)]) * qd[k])
                .sum()
        })
    }

    /// Forward dynamics: q̈ solving `M q̈ = τ − C q̇ − g` (τ the net joint torque).
    pub fn forward_dynamics(
        &self,
        q: &Vector6<f64>,
        qd: &Vector6<f64>,
        tau: &Vector6<f64>,
    ) -> Result<Vector6<f64>, DynamicsError> {
        let cfg = self.configure(q);
        let m = self.mass_matrix_at(&cfg);
        let rhs = tau - self.bias_torque_at(&cfg, qd);
        Cholesky::new(m)
            .map(|c| c.solve(&rhs))
            .ok_or(DynamicsError::MassMatrixNotPositiveDefinite)
    }

    /// Kinetic energy ½ q̇ᵀ M q̇ (rotors included), J.
    pub fn kinetic_energy_j(&self, q: &Vector6<f64>, qd: &Vector6<f64>) -> f64 {
        0.5 * qd.dot(&(self.mass_matrix(q) * qd))
    }

    /// Potential energy `g Σ m z_c` relative to the base origin, J.
    pub fn potential_energy_j(&self, q: &Vector6<f64>) -> f64 {
        self.potential_energy_at(&self.configure(q))
    }

    /// Potential energy on a precomputed configuration, J.
    pub fn potential_energy_at(&self, cfg: &Configuration) -> f64 {
        self.gravity_m_s2 * cfg.composite[0].h.z
    }
}

/// Consensus rotor inertias, kg·m² (Corke & Armstrong-Hélouvry 1994).
pub const ARMSTRONG_ROTOR_INERTIA_KG_M2: [f64; 6] = [200e-6, 200e-6, 200e-6, 33e-6, 33e-6, 33e-6];

/// Gear ratios in the standard frames (sign = sense of motor vs joint),
/// Corke & Armstrong-Hélouvry 1994.
pub const ARMSTRONG_GEAR_RATIOS: [f64; 6] = [-62.6111, 107.815, -53.7063, 76.0364, 71.923, 76.686];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_armstrong_preset_warns_about_links_1_and_3_only() {
        let w = PumaDynamics::armstrong().physical_warnings();
        let links: Vec<usize> = w.iter().map(|w| w.link).collect();
        assert!(links.contains(&0) && links.contains(&2), "{w:?}");
        assert!(links.iter().all(|&l| l == 0 || l == 2), "{w:?}");
        assert!(
            w.iter().any(|w| w.link == 2 && w.message.contains("Iyy")),
            "{w:?}"
        );
    }

    #[test]
    fn a_consistent_body_yields_no_warning() {
        let mut d = PumaDynamics::armstrong();
        d.links[0].mass_kg = 1.0;
        d.links[0].inertia_kg_m2 = Vector3::new(0.2, 0.35, 0.2);
        d.links[2].inertia_kg_m2 = Vector3::new(0.066, 0.086, 0.0125 + 0.01);
        assert!(d.physical_warnings().is_empty());
    }
}
