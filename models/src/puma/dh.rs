//! Denavit–Hartenberg chains for the PUMA 560, with the two presets Tether knows.
//!
//! Both presets use the **standard (distal) DH convention**: frame *i* sits at the far end
//! of link *i*, and `ⁱ⁻¹Aᵢ = Rz(θᵢ) · Tz(dᵢ) · Tx(aᵢ) · Rx(αᵢ)`, with joint *i* turning
//! about `zᵢ₋₁`. (In the modified/proximal convention of Craig the row holding a = 431.8 mm
//! would carry α = −90° for the preceding axis; Table IV has α = 0 there, as distal DH
//! requires.)
//!
//! - [`DhChain::paper`]: Table IV of the paper verbatim (Fu–Gonzalez–Lee's sign of the
//!   twists, shoulder offset d₂ = 149.5 mm on joint 2, a₃ omitted, d₆ = 56.5 mm tool
//!   offset on the flange).
//! - [`DhChain::standard`]: Armstrong, Khatib & Burdick (1986) in the standard frames used
//!   by Corke's Robotics Toolbox (`Puma560`): α = (90, 0, −90, 90, −90, 0)°, a₂ = 0.4318,
//!   a₃ = 0.0203, d₃ = 0.15005, d₄ = 0.4318 m, d₁ = 0 (the shoulder is the base origin),
//!   d₆ = 0 (frame 6 at the wrist centre, where the link-6 inertia is given).
//!
//! How they relate (checked numerically in `tests/puma_kinematics.rs`): Table IV's chain
//! is the same arm with a different zero pose. With `q_paper = PAPER_FROM_STANDARD(q_std)`
//! = (q₁+π, q₂+π, q₃+π, q₄+π, −q₅, q₆), the paper chain's tool pose equals the standard
//! chain's with a₃ set to 0 and a 56.5 mm tool, up to the paper's rounding of 150.05 and
//! 431.8 mm (≤ 1 mm). The joint *ranges* of Table IV, however, are the standard ranges with
//! joints 2 and 3 reversed in sense (the twist sign convention reverses z₁ and z₂), i.e.
//! Corke's `qlim` = (±160, −45:225, −225:45, −110:170, ±100, ±266)°; they do not belong to
//! the paper chain's own zero. Tether therefore simulates and limits the follower in the
//! standard frames and treats the paper chain as a kinematic reference only.

use core::f64::consts::PI;

use nalgebra::{Matrix3, Vector3, Vector6};

/// One DH row (standard/distal convention), revolute joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DhLink {
    /// Link twist αᵢ about xᵢ, rad.
    pub alpha_rad: f64,
    /// Link length aᵢ along xᵢ, m.
    pub a_m: f64,
    /// Link offset dᵢ along zᵢ₋₁, m.
    pub d_m: f64,
    /// Constant added to the joint variable: θᵢ = qᵢ + offset, rad.
    pub theta_offset_rad: f64,
    // cos/sin of α, cached: they are constant and appear in every transform.
    cos_alpha: f64,
    sin_alpha: f64,
}

impl DhLink {
    /// A revolute DH row.
    pub fn new(alpha_rad: f64, a_m: f64, d_m: f64, theta_offset_rad: f64) -> Self {
        let (mut s, mut c) = crate::math::sin_cos(alpha_rad);
        // Snap the ±90° twists to exact values so zero-pose frames are exact.
        if c.abs() < 1e-15 {
            c = 0.0;
        }
        if s.abs() < 1e-15 {
            s = 0.0;
        }
        DhLink {
            alpha_rad,
            a_m,
            d_m,
            theta_offset_rad,
            cos_alpha: c,
            sin_alpha: s,
        }
    }

    /// cos αᵢ.
    pub fn cos_alpha(&self) -> f64 {
        self.cos_alpha
    }

    /// sin αᵢ.
    pub fn sin_alpha(&self) -> f64 {
        self.sin_alpha
    }

    /// Rotation and translation of `ⁱ⁻¹Aᵢ` for joint value `q_rad`.
    #[inline]
    pub fn transform(&self, q_rad: f64) -> (Matrix3<f64>, Vector3<f64>) {
        let (st, ct) = crate::math::sin_cos(q_rad + self.theta_offset_rad);
        let (ca, sa) = (self.cos_alpha, self.sin_alpha);
        let r = Matrix3::new(ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca);
        let p = Vector3::new(self.a_m * ct, self.a_m * st, self.d_m);
        (r, p)
    }
}

/// Joint travel, rad (`min_rad < max_rad`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointRange {
    /// Lower end, rad.
    pub min_rad: f64,
    /// Upper end, rad.
    pub max_rad: f64,
}

impl JointRange {
    /// A range given in degrees.
    pub fn from_deg(min_deg: f64, max_deg: f64) -> Self {
        JointRange {
            min_rad: min_deg.to_radians(),
            max_rad: max_deg.to_radians(),
        }
    }

    /// Whether `q_rad` lies inside (ends included).
    pub fn contains(&self, q_rad: f64) -> bool {
        q_rad >= self.min_rad && q_rad <= self.max_rad
    }
}

/// A six-revolute DH chain with joint ranges and a tool offset along z₆.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DhChain {
    /// Rows 1–6.
    pub links: [DhLink; 6],
    /// Joint ranges in this chain's joint variables.
    pub ranges: [JointRange; 6],
    /// Tool point beyond frame 6 along z₆, m (the task-space point).
    pub tool_z_m: f64,
}

impl DhChain {
    /// Table IV of the paper, verbatim: α = (−90, 0, 90, −90, 90, 0)°,
    /// d = (0, 149.5, 0, 432, 0, 56.5) mm, a = (0, 432, 0, 0, 0, 0) mm, ranges
    /// (−160:160, −225:45, −45:225, −110:170, −100:100, −266:266)°. The 56.5 mm is in
    /// row 6 (as printed), so `tool_z_m` is 0.
    pub fn paper() -> Self {
        let alpha = [-90.0_f64, 0.0, 90.0, -90.0, 90.0, 0.0];
        let d_mm = [0.0, 149.5, 0.0, 432.0, 0.0, 56.5];
        let a_mm = [0.0, 432.0, 0.0, 0.0, 0.0, 0.0];
        let range = [
            (-160.0, 160.0),
            (-225.0, 45.0),
            (-45.0, 225.0),
            (-110.0, 170.0),
            (-100.0, 100.0),
            (-266.0, 266.0),
        ];
        Self::from_table(
            alpha,
            a_mm.map(|v| v * 1e-3),
            d_mm.map(|v| v * 1e-3),
            range,
            0.0,
        )
    }

    /// Armstrong–Khatib–Burdick in standard frames (Corke's `Puma560`), d₆ = 0, no tool,
    /// ranges as Corke's `qlim`. Use [`DhChain::with_tool`] for a task-space point.
    pub fn standard() -> Self {
        let alpha = [90.0_f64, 0.0, -90.0, 90.0, -90.0, 0.0];
        let a = [0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0];
        let d = [0.0, 0.0, 0.15005, 0.4318, 0.0, 0.0];
        let range = [
            (-160.0, 160.0),
            (-45.0, 225.0),
            (-225.0, 45.0),
            (-110.0, 170.0),
            (-100.0, 100.0),
            (-266.0, 266.0),
        ];
        Self::from_table(alpha, a, d, range, 0.0)
    }

    /// Build from a table: twists in degrees, lengths in metres, ranges in degrees.
    pub fn from_table(
        alpha_deg: [f64; 6],
        a_m: [f64; 6],
        d_m: [f64; 6],
        range_deg: [(f64, f64); 6],
        tool_z_m: f64,
    ) -> Self {
        DhChain {
            links: core::array::from_fn(|i| {
                DhLink::new(alpha_deg[i].to_radians(), a_m[i], d_m[i], 0.0)
            }),
            ranges: range_deg.map(|(lo, hi)| JointRange::from_deg(lo, hi)),
            tool_z_m,
        }
    }

    /// The same chain with a tool point `tool_z_m` beyond frame 6 along z₆.
    pub fn with_tool(mut self, tool_z_m: f64) -> Self {
        self.tool_z_m = tool_z_m;
        self
    }

    /// Whether every joint of `q` lies in its range.
    pub fn within_ranges(&self, q: &Vector6<f64>) -> bool {
        self.ranges
            .iter()
            .zip(q.iter())
            .all(|(r, &v)| r.contains(v))
    }
}

/// An affine joint map `q_to = sign ∘ q_from + offset`, per joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointMap {
    /// +1 or −1 per joint.
    pub sign: [f64; 6],
    /// Offset per joint, rad.
    pub offset_rad: [f64; 6],
}

impl JointMap {
    /// Apply the map.
    pub fn apply(&self, q: &Vector6<f64>) -> Vector6<f64> {
        Vector6::from_fn(|i, _| self.sign[i] * q[i] + self.offset_rad[i])
    }

    /// Apply the inverse map.
    pub fn invert(&self, q: &Vector6<f64>) -> Vector6<f64> {
        Vector6::from_fn(|i, _| (q[i] - self.offset_rad[i]) * self.sign[i])
    }

    /// Map joint velocities (the offsets drop out).
    pub fn apply_velocity(&self, qd: &Vector6<f64>) -> Vector6<f64> {
        Vector6::from_fn(|i, _| self.sign[i] * qd[i])
    }
}

/// Standard-frame joint angles → Table IV joint angles giving the same tool frame:
/// (q₁+π, q₂+π, q₃+π, q₄+π, −q₅, q₆). See the module doc.
pub const PAPER_FROM_STANDARD: JointMap = JointMap {
    sign: [1.0, 1.0, 1.0, 1.0, -1.0, 1.0],
    offset_rad: [PI, PI, PI, PI, 0.0, 0.0],
};

/// The paper's Table I gear ratios (unsigned; Armstrong's signed values agree to 1 %).
pub const PAPER_GEAR_RATIOS: [f64; 6] = [62.55, 107.81, 53.15, 76.04, 71.92, 76.65];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_pose_of_the_standard_chain_is_l_shaped() {
        // Corke's fkine(qz) (with d1 = 0): tool at (0.4521, −0.15005, 0.4318), identity.
        let c = DhChain::standard();
        let (mut r, mut p) = (Matrix3::identity(), Vector3::zeros());
        for l in &c.links {
            let (ri, pi) = l.transform(0.0);
            p += r * pi;
            r *= ri;
        }
        assert!((p - Vector3::new(0.4521, -0.15005, 0.4318)).norm() < 1e-12);
        assert!((r - Matrix3::identity()).norm() < 1e-12);
    }

    #[test]
    fn joint_map_round_trips() {
        let q = Vector6::new(0.1, -0.2, 0.3, -0.4, 0.5, -0.6);
        let back = PAPER_FROM_STANDARD.invert(&PAPER_FROM_STANDARD.apply(&q));
        assert!((back - q).norm() < 1e-15);
    }

    #[test]
    fn ranges_of_table_iv_are_the_standard_ones_with_joints_2_and_3_reversed() {
        let p = DhChain::paper();
        let s = DhChain::standard();
        for i in 0..6 {
            let (pr, sr) = (p.ranges[i], s.ranges[i]);
            if i == 1 || i == 2 {
                assert!((pr.min_rad + sr.max_rad).abs() < 1e-12);
                assert!((pr.max_rad + sr.min_rad).abs() < 1e-12);
            } else {
                assert_eq!(pr, sr);
            }
        }
    }
}
