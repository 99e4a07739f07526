//! What the leader follows in phase 1: trajectory (80) of the paper, or samples read from a
//! CSV text (sans I/O: the caller reads the file and passes its text and name).
//!
//! File format (`docs/trajectories.md`): `#` comment lines and blank lines anywhere; one
//! header row naming exactly the columns of [`HEADER`]; one sample per row, the pose
//! relative to neutral in the convention of [`Pose`] and `paper_trajectory` (x, y, z m;
//! φ, θ, ψ rad). The rigs start each phase at rest at neutral, so the first sample (at
//! t = 0) and the last are the neutral pose.
//!
//! Interpolation: piecewise cubic Hermite with PCHIP tangents (Fritsch–Carlson, as SciPy's
//! `PchipInterpolator`). Against linear interpolation it gives a continuous rate, so the
//! legs' speed feed-forward does not jump at every sample; against Catmull–Rom tangents it
//! never overshoots: each coordinate stays between its neighbouring samples, so a file
//! whose samples lie in the workspace box yields a path that lies in it everywhere. After
//! the last sample the trajectory holds that pose at rest.

use std::sync::Arc;

use tether_models::stewart::{paper_trajectory, Geometry, Legs, Pose, PoseRate, Workspace};

/// The columns a trajectory file names in its header row, in this order.
pub const HEADER: [&str; 7] = [
    "t_s",
    "x_m",
    "y_m",
    "z_m",
    "phi_rad",
    "theta_rad",
    "psi_rad",
];

/// How far the first sample's position may be from neutral, m (the rigs start at rest
/// there; 0.1 mm is a tenth of the demo's per-cycle leg step).
pub const NEUTRAL_TOLERANCE_M: f64 = 1e-4;
/// How far the first sample's angles may be from neutral, rad (0.06°).
pub const NEUTRAL_TOLERANCE_RAD: f64 = 1e-3;
/// Points per sample interval, besides its start, at which the interpolated leg speeds
/// are checked.
const SPEED_CHECKS_PER_INTERVAL: usize = 4;

/// What a trajectory must respect, from the leader rig and the run configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrajectoryLimits {
    /// The leader's task-space box: every sample lies inside.
    pub workspace: Workspace,
    /// The leader's geometry, to turn the pose rate into leg speeds.
    pub geometry: Geometry,
    /// The fastest any leg may move along the interpolated path, m/s.
    pub max_leg_speed_m_s: f64,
}

/// A trajectory file that cannot be used: where (file, 1-based line) and why.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{file}: line {line}: {kind}")]
pub struct TrajectoryError {
    /// The name the text was given (its path).
    pub file: String,
    /// 1-based line of the file.
    pub line: usize,
    /// What is wrong there.
    pub kind: TrajectoryErrorKind,
}

/// Why a trajectory file was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TrajectoryErrorKind {
    /// The header row is not exactly [`HEADER`].
    #[error("header column {index}: expected `{expected}` (the header is `{header}`), found `{found}`", header = HEADER.join(","))]
    Header {
        /// 1-based column.
        index: usize,
        /// The name expected there (empty: no column expected).
        expected: &'static str,
        /// What the row has there (`nothing` when it ends early).
        found: String,
    },
    /// A row without exactly one value per column.
    #[error("expected {} comma-separated values ({}), found {found}", HEADER.len(), HEADER.join(","))]
    FieldCount {
        /// Values in the row.
        found: usize,
    },
    /// A value that is not a number.
    #[error("column `{column}`: expected a number, found `{found}`")]
    NotANumber {
        /// The column.
        column: &'static str,
        /// The text.
        found: String,
    },
    /// A value that is infinite or NaN.
    #[error("column `{column}`: expected a finite number, found {found}")]
    NotFinite {
        /// The column.
        column: &'static str,
        /// The value.
        found: f64,
    },
    /// The first sample is not at t = 0.
    #[error("column `t_s`: the first sample must be at 0 s, found {found}")]
    FirstTimeNotZero {
        /// Its time, s.
        found: f64,
    },
    /// The first sample is not the neutral pose.
    #[error("column `{column}`: the first sample must be the neutral pose (the rigs start at rest there): expected |value| ≤ {tolerance}, found {found}")]
    NotNeutral {
        /// The column.
        column: &'static str,
        /// Its value.
        found: f64,
        /// The tolerance in the column's unit.
        tolerance: f64,
    },
    /// The last sample is not the neutral pose.
    #[error("column `{column}`: the last sample must be the neutral pose (phase 2 starts the leader there, and the trajectory holds its last sample until phase 1 ends): expected |value| ≤ {tolerance}, found {found}")]
    EndNotNeutral {
        /// The column.
        column: &'static str,
        /// Its value.
        found: f64,
        /// The tolerance in the column's unit.
        tolerance: f64,
    },
    /// Time does not increase from the row before.
    #[error(
        "column `t_s`: expected a time after the previous sample's {previous} s, found {found} s"
    )]
    TimeNotIncreasing {
        /// The previous sample's time, s.
        previous: f64,
        /// This row's time, s.
        found: f64,
    },
    /// A sample outside the leader's workspace box.
    #[error("column `{column}`: outside the leader workspace: expected |value| ≤ {}, found {}", in_unit(column, *limit), in_unit(column, *found))]
    OutsideWorkspace {
        /// The column.
        column: &'static str,
        /// Its value.
        found: f64,
        /// The box's half-width in the column's unit.
        limit: f64,
    },
    /// The path from the previous sample to this one moves a leg too fast.
    #[error("moving from line {from_line} to this sample, leg {leg} reaches {found_m_s:.4} m/s at t = {t_s:.4} s: expected ≤ {limit_m_s:.4} m/s (slow the samples down)")]
    TooFast {
        /// The line of the sample the interval starts at.
        from_line: usize,
        /// Leg (1-based).
        leg: usize,
        /// When, s.
        t_s: f64,
        /// Its speed, m/s.
        found_m_s: f64,
        /// The limit, m/s.
        limit_m_s: f64,
    },
    /// Fewer than two samples: no motion to follow.
    #[error("expected at least 2 samples after the header, found {found}")]
    TooFewSamples {
        /// Samples found.
        found: usize,
    },
}

/// A leader trajectory read from a file: validated samples and their PCHIP tangents.
#[derive(Clone, Debug, PartialEq)]
pub struct FileTrajectory {
    name: String,
    t_s: Vec<f64>,
    pose: Vec<Pose>,
    /// dPose/dt at each sample.
    tangent: Vec<PoseRate>,
}

impl FileTrajectory {
    /// Parse and validate a trajectory text; `name` (its path) is used in errors.
    pub fn parse(
        text: &str,
        name: &str,
        limits: &TrajectoryLimits,
    ) -> Result<Self, TrajectoryError> {
        let fail = |line: usize, kind| TrajectoryError {
            file: name.to_string(),
            line,
            kind,
        };
        let mut rows = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let Some((header_line, header)) = rows.next() else {
            let line = text.lines().count().max(1);
            return Err(fail(line, header_error(&[], 0)));
        };
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        if let Some(i) = (0..names.len().max(HEADER.len())).find(|&i| names.get(i) != HEADER.get(i))
        {
            return Err(fail(header_line, header_error(&names, i)));
        }

        let (mut t_s, mut pose, mut lines) = (Vec::new(), Vec::<Pose>::new(), Vec::new());
        for (line, row) in rows {
            let fields: Vec<&str> = row.split(',').map(str::trim).collect();
            if fields.len() != HEADER.len() {
                return Err(fail(
                    line,
                    TrajectoryErrorKind::FieldCount {
                        found: fields.len(),
                    },
                ));
            }
            let mut v = [0.0; 7];
            for (k, (text, column)) in fields.iter().zip(HEADER).enumerate() {
                let x: f64 = text.parse().map_err(|_| {
                    fail(
                        line,
                        TrajectoryErrorKind::NotANumber {
                            column,
                            found: text.to_string(),
                        },
                    )
                })?;
                if !x.is_finite() {
                    return Err(fail(
                        line,
                        TrajectoryErrorKind::NotFinite { column, found: x },
                    ));
                }
                v[k] = x;
            }
            let (t, p) = (v[0], Pose::from_fn(|i, _| v[i + 1]));
            match t_s.last() {
                None if t != 0.0 => {
                    return Err(fail(
                        line,
                        TrajectoryErrorKind::FirstTimeNotZero { found: t },
                    ))
                }
                None => {
                    if let Some((i, found, tolerance)) = off_neutral(&p) {
                        return Err(fail(
                            line,
                            TrajectoryErrorKind::NotNeutral {
                                column: HEADER[i + 1],
                                found,
                                tolerance,
                            },
                        ));
                    }
                }
                Some(&previous) if t <= previous => {
                    return Err(fail(
                        line,
                        TrajectoryErrorKind::TimeNotIncreasing { previous, found: t },
                    ))
                }
                Some(_) => {}
            }
            if let Some((i, found)) = limits.workspace.violation(&p) {
                return Err(fail(
                    line,
                    TrajectoryErrorKind::OutsideWorkspace {
                        column: HEADER[i + 1],
                        found,
                        limit: limits.workspace.half_widths[i],
                    },
                ));
            }
            t_s.push(t);
            pose.push(p);
            lines.push(line);
        }
        if t_s.len() < 2 {
            let line = text.lines().count().max(1);
            return Err(fail(
                line,
                TrajectoryErrorKind::TooFewSamples { found: t_s.len() },
            ));
        }
        if let (Some((i, found, tolerance)), Some(&line)) =
            (pose.last().and_then(off_neutral), lines.last())
        {
            return Err(fail(
                line,
                TrajectoryErrorKind::EndNotNeutral {
                    column: HEADER[i + 1],
                    found,
                    tolerance,
                },
            ));
        }
        let tangent = pchip_tangents(&t_s, &pose);
        let traj = FileTrajectory {
            name: name.to_string(),
            t_s,
            pose,
            tangent,
        };
        traj.check_speeds(limits, &lines)
            .map_err(|(line, kind)| fail(line, kind))?;
        Ok(traj)
    }

    /// The interpolated leg speeds stay under the limit: checked at the samples and
    /// [`SPEED_CHECKS_PER_INTERVAL`] points per interval (the cubic's speed peaks inside).
    fn check_speeds(
        &self,
        limits: &TrajectoryLimits,
        lines: &[usize],
    ) -> Result<(), (usize, TrajectoryErrorKind)> {
        for k in 0..self.t_s.len() - 1 {
            let h = self.t_s[k + 1] - self.t_s[k];
            for j in 0..=SPEED_CHECKS_PER_INTERVAL {
                let s = j as f64 / SPEED_CHECKS_PER_INTERVAL as f64;
                let (p, r) = self.hermite(k, s);
                let speeds = Legs::new(&limits.geometry, &p).leg_rates(&p, &r);
                let (leg, found) = speeds
                    .iter()
                    .map(|v| v.abs())
                    .enumerate()
                    .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
                if found > limits.max_leg_speed_m_s {
                    return Err((
                        lines[k + 1],
                        TrajectoryErrorKind::TooFast {
                            from_line: lines[k],
                            leg: leg + 1,
                            t_s: self.t_s[k] + s * h,
                            found_m_s: found,
                            limit_m_s: limits.max_leg_speed_m_s,
                        },
                    ));
                }
            }
        }
        Ok(())
    }

    /// Pose and pose rate at `t_s`: before 0 and after the last sample, the end pose at rest.
    pub fn sample(&self, t_s: f64) -> (Pose, PoseRate) {
        let n = self.t_s.len();
        // The interval [t_k, t_k+1) holding t.
        let k = self.t_s.partition_point(|&x| x <= t_s);
        if k == 0 {
            return (self.pose[0], PoseRate::zeros());
        }
        if k >= n {
            return (self.pose[n - 1], PoseRate::zeros());
        }
        let k = k - 1;
        let s = (t_s - self.t_s[k]) / (self.t_s[k + 1] - self.t_s[k]);
        self.hermite(k, s)
    }

    /// The cubic of interval `k` at `s` ∈ [0, 1]: pose and its time derivative.
    fn hermite(&self, k: usize, s: f64) -> (Pose, PoseRate) {
        let h = self.t_s[k + 1] - self.t_s[k];
        let (y0, y1) = (&self.pose[k], &self.pose[k + 1]);
        let (m0, m1) = (&self.tangent[k], &self.tangent[k + 1]);
        let s2 = s * s;
        let s3 = s2 * s;
        let pose = y0 * (2.0 * s3 - 3.0 * s2 + 1.0)
            + m0 * (h * (s3 - 2.0 * s2 + s))
            + y1 * (3.0 * s2 - 2.0 * s3)
            + m1 * (h * (s3 - s2));
        // PCHIP stays between its samples; this only removes the sums' rounding, so that a
        // sample on the box's face is never passed by an ulp.
        let pose = Pose::from_fn(|i, _| pose[i].clamp(y0[i].min(y1[i]), y0[i].max(y1[i])));
        let rate = (y1 - y0) * (6.0 * s * (1.0 - s) / h)
            + m0 * (3.0 * s2 - 4.0 * s + 1.0)
            + m1 * (3.0 * s2 - 2.0 * s);
        (pose, rate)
    }

    /// The name it was parsed under (its path).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Time of the last sample, s.
    pub fn duration_s(&self) -> f64 {
        self.t_s.last().copied().unwrap_or(0.0)
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// Never true for a parsed file (it has at least two samples).
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }
}

/// A value of `column` with its unit, angles also in degrees.
fn in_unit(column: &str, v: f64) -> String {
    if column.ends_with("_rad") {
        format!("{v} rad ({:.2}°)", v.to_degrees())
    } else {
        format!("{v} m")
    }
}

/// The first coordinate of `pose` farther from neutral than its tolerance: index, value,
/// tolerance.
fn off_neutral(pose: &Pose) -> Option<(usize, f64, f64)> {
    (0..6).find_map(|i| {
        let tol = if i < 3 {
            NEUTRAL_TOLERANCE_M
        } else {
            NEUTRAL_TOLERANCE_RAD
        };
        (pose[i].abs() > tol).then_some((i, pose[i], tol))
    })
}

fn header_error(names: &[&str], i: usize) -> TrajectoryErrorKind {
    TrajectoryErrorKind::Header {
        index: i + 1,
        expected: HEADER.get(i).copied().unwrap_or(""),
        found: names.get(i).map_or("nothing".into(), |s| s.to_string()),
    }
}

/// PCHIP tangents per coordinate (Fritsch & Carlson 1980; the weighted harmonic mean of the
/// neighbouring slopes, 0 at a local extremum; three-point ends limited to keep the shape).
fn pchip_tangents(t: &[f64], y: &[Pose]) -> Vec<PoseRate> {
    let n = t.len();
    let h: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let d: Vec<PoseRate> = (0..n - 1).map(|k| (y[k + 1] - y[k]) / h[k]).collect();
    let mut m = vec![PoseRate::zeros(); n];
    if n == 2 {
        m[0] = d[0];
        m[1] = d[0];
        return m;
    }
    for c in 0..6 {
        for k in 1..n - 1 {
            let (d0, d1) = (d[k - 1][c], d[k][c]);
            if d0 * d1 > 0.0 {
                let w1 = 2.0 * h[k] + h[k - 1];
                let w2 = h[k] + 2.0 * h[k - 1];
                m[k][c] = (w1 + w2) / (w1 / d0 + w2 / d1);
            }
        }
        m[0][c] = pchip_end(h[0], h[1], d[0][c], d[1][c]);
        m[n - 1][c] = pchip_end(h[n - 2], h[n - 3], d[n - 2][c], d[n - 3][c]);
    }
    m
}

/// End tangent: the three-point estimate, zero if it points against the end interval,
/// at most three times its slope where the slopes change sign (no overshoot).
fn pchip_end(h0: f64, h1: f64, d0: f64, d1: f64) -> f64 {
    let m = ((2.0 * h0 + h1) * d0 - h0 * d1) / (h0 + h1);
    if m * d0 <= 0.0 {
        0.0
    } else if d0 * d1 < 0.0 && m.abs() > 3.0 * d0.abs() {
        3.0 * d0
    } else {
        m
    }
}

/// What the leader follows in phase 1.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum LeaderTrajectory {
    /// Eq. 80 (the default).
    #[default]
    Paper,
    /// Samples from a file.
    File(Arc<FileTrajectory>),
}

impl LeaderTrajectory {
    /// Pose relative to neutral and its rate (Euler-angle rates for the angles) at `t_s`.
    pub fn sample(&self, t_s: f64) -> (Pose, PoseRate) {
        match self {
            LeaderTrajectory::Paper => {
                let (pose, rate, _) = paper_trajectory(t_s);
                (pose, rate)
            }
            LeaderTrajectory::File(f) => f.sample(t_s),
        }
    }

    /// A short description for summaries.
    pub fn label(&self) -> String {
        match self {
            LeaderTrajectory::Paper => "paper (80)".into(),
            LeaderTrajectory::File(f) => format!("file {}", f.name()),
        }
    }
}

#[cfg(test)]
#[path = "trajectory_tests.rs"]
mod tests;
