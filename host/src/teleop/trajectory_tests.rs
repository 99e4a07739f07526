//! Tests of trajectory files: round trip against eq. 80, the shape guarantees of PCHIP,
//! and every refusal with its line and column.

use super::*;
use tether_models::stewart::LeaderRig;

/// The paper rig's limits; 0.04 m/s is about the legs' no-load speed at 24 V.
fn limits() -> TrajectoryLimits {
    let r = LeaderRig::paper();
    TrajectoryLimits {
        workspace: Workspace::new(&r.workspace),
        geometry: Geometry::new(&r.geometry),
        max_leg_speed_m_s: 0.04,
    }
}

fn csv_of(rows: &[[f64; 7]]) -> String {
    let mut s = String::from("# test\nt_s,x_m,y_m,z_m,phi_rad,theta_rad,psi_rad\n");
    for r in rows {
        let cells: Vec<String> = r.iter().map(|v| v.to_string()).collect();
        s += &cells.join(",");
        s.push('\n');
    }
    s
}

fn paper_rows(step_s: f64, duration_s: f64) -> Vec<[f64; 7]> {
    let n = (duration_s / step_s).round() as usize;
    (0..=n)
        .map(|k| {
            let t = k as f64 * step_s;
            let (p, _, _) = paper_trajectory(t);
            [t, p[0], p[1], p[2], p[3], p[4], p[5]]
        })
        .collect()
}

fn parse(text: &str) -> Result<FileTrajectory, TrajectoryError> {
    FileTrajectory::parse(text, "dir/traj.csv", &limits())
}

#[test]
fn a_file_sampled_from_eq_80_reproduces_it() {
    // 10 ms samples, read back at the 2 ms controller period up to the last sample (after
    // it the file holds still). PCHIP is second-order only near an extremum (its tangent
    // there is 0): the bounds are what that costs.
    let f = parse(&csv_of(&paper_rows(0.01, 5.0))).unwrap();
    assert_eq!(f.len(), 501);
    assert_eq!(f.duration_s(), 5.0);
    let (mut pose_err, mut rate_err) = (Pose::zeros(), PoseRate::zeros());
    for k in 0..2500 {
        let t = k as f64 * 0.002;
        let (p, r) = f.sample(t);
        let (pe, re, _) = paper_trajectory(t);
        pose_err = pose_err.zip_map(&(p - pe), |a, b| a.max(b.abs()));
        rate_err = rate_err.zip_map(&(r - re), |a, b| a.max(b.abs()));
    }
    let (_, peak, _) = paper_trajectory(0.0);
    for i in 0..6 {
        // Measured: 0.09 µm, 1.5 µrad; rates 0.31 % of each axis' peak rate.
        let pose_tol = if i < 3 { 2e-7 } else { 3e-6 };
        assert!(
            pose_err[i] < pose_tol,
            "axis {i}: pose error {}",
            pose_err[i]
        );
        assert!(
            rate_err[i] < 0.005 * peak[i],
            "axis {i}: rate error {} of peak {}",
            rate_err[i],
            peak[i]
        );
    }
    eprintln!("max pose error {pose_err:?}, rate error {rate_err:?}");
}

#[test]
fn the_samples_are_met_exactly_and_the_end_is_held_at_rest() {
    let rows = paper_rows(0.05, 5.0);
    let f = parse(&csv_of(&rows)).unwrap();
    for r in &rows {
        let (p, _) = f.sample(r[0]);
        for i in 0..6 {
            assert!((p[i] - r[i + 1]).abs() < 1e-15, "t {}: {}", r[0], p[i]);
        }
    }
    let last = rows.last().unwrap();
    for t in [5.0, 5.5, 100.0] {
        let (p, r) = f.sample(t);
        assert_eq!(p, Pose::from_fn(|i, _| last[i + 1]));
        assert_eq!(r, PoseRate::zeros());
    }
    assert_eq!(f.sample(-1.0), (Pose::zeros(), PoseRate::zeros()));
}

#[test]
fn the_path_never_overshoots_its_samples() {
    // x rises to the box's edge, stays there and comes back: a Catmull–Rom spline would
    // leave the box between the samples on the edge.
    let x = [0.0, 0.004, 0.012, 0.02, 0.02, 0.02, 0.01, 0.0];
    let rows: Vec<[f64; 7]> = x
        .iter()
        .enumerate()
        .map(|(k, &x)| [k as f64, x, 0.0, 0.0, 0.0, 0.0, 0.0])
        .collect();
    let f = parse(&csv_of(&rows)).unwrap();
    let ws = limits().workspace;
    let mut top: f64 = 0.0;
    for k in 0..=7000 {
        let (p, _) = f.sample(k as f64 * 1e-3);
        assert!(ws.contains(&p), "t {}: {p:?}", k as f64 * 1e-3);
        top = top.max(p[0]);
    }
    assert_eq!(top, 0.02);
}

#[test]
fn comments_blank_lines_and_spaces_are_allowed() {
    let text = "# a\n\n t_s , x_m,y_m,z_m,phi_rad,theta_rad,psi_rad\n# b\n0,0,0,0,0,0,0\n\n 1, 0.001 ,0,0,0,0,0\r\n2,0,0,0,0,0,0\n";
    let f = parse(text).unwrap();
    assert_eq!(f.len(), 3);
    assert_eq!(f.sample(1.0).0[0], 0.001);
}

/// The refusal of `text`: its line and kind, and its message names the file and line.
fn refused(text: &str) -> (usize, TrajectoryErrorKind) {
    let e = parse(text).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.starts_with(&format!("dir/traj.csv: line {}: ", e.line)),
        "{msg}"
    );
    eprintln!("{msg}");
    (e.line, e.kind)
}

const HEAD: &str = "t_s,x_m,y_m,z_m,phi_rad,theta_rad,psi_rad\n";

#[test]
fn a_bad_header_names_the_column() {
    let (line, kind) = refused("# c\nt_s,x,y_m,z_m,phi_rad,theta_rad,psi_rad\n0,0,0,0,0,0,0\n");
    assert_eq!(line, 2);
    assert_eq!(
        kind,
        TrajectoryErrorKind::Header {
            index: 2,
            expected: "x_m",
            found: "x".into()
        }
    );
    let (_, kind) = refused("t_s,x_m,y_m,z_m,phi_rad,theta_rad\n");
    assert!(
        matches!(kind, TrajectoryErrorKind::Header { index: 7, expected: "psi_rad", ref found } if found == "nothing")
    );
    let (_, kind) = refused("t_s,x_m,y_m,z_m,phi_rad,theta_rad,psi_rad,extra\n");
    assert!(matches!(
        kind,
        TrajectoryErrorKind::Header {
            index: 8,
            expected: "",
            ..
        }
    ));
    let (line, kind) = refused("# only a comment\n");
    assert_eq!(line, 1);
    assert!(matches!(kind, TrajectoryErrorKind::Header { index: 1, .. }));
    // Data where the header should be.
    let (_, kind) = refused("0,0,0,0,0,0,0\n");
    assert!(matches!(
        kind,
        TrajectoryErrorKind::Header {
            index: 1,
            expected: "t_s",
            ..
        }
    ));
}

#[test]
fn bad_values_name_line_and_column() {
    let (line, kind) = refused(&format!("{HEAD}0,0,0,0,0,0,0\n1,0,0\n"));
    assert_eq!(
        (line, kind),
        (3, TrajectoryErrorKind::FieldCount { found: 3 })
    );
    let (line, kind) = refused(&format!("{HEAD}0,0,0,0,0,0,0\n1,0,0,zero,0,0,0\n"));
    assert_eq!(line, 3);
    assert_eq!(
        kind,
        TrajectoryErrorKind::NotANumber {
            column: "z_m",
            found: "zero".into()
        }
    );
    let (line, kind) = refused(&format!("{HEAD}0,0,0,0,0,0,0\n1,0,0,0,0,NaN,0\n"));
    assert_eq!(line, 3);
    assert!(
        matches!(kind, TrajectoryErrorKind::NotFinite { column: "theta_rad", found } if found.is_nan())
    );
    let (_, kind) = refused(&format!("{HEAD}0,0,0,0,0,0,0\n1,inf,0,0,0,0,0\n"));
    assert!(matches!(
        kind,
        TrajectoryErrorKind::NotFinite { column: "x_m", .. }
    ));
}

#[test]
fn time_starts_at_zero_and_increases() {
    let (line, kind) = refused(&format!("{HEAD}0.1,0,0,0,0,0,0\n1,0,0,0,0,0,0\n"));
    assert_eq!(
        (line, kind),
        (2, TrajectoryErrorKind::FirstTimeNotZero { found: 0.1 })
    );
    let text = format!("{HEAD}0,0,0,0,0,0,0\n0.5,0,0,0,0,0,0\n# x\n0.5,0,0,0,0,0,0\n");
    let (line, kind) = refused(&text);
    assert_eq!(
        (line, kind),
        (
            5,
            TrajectoryErrorKind::TimeNotIncreasing {
                previous: 0.5,
                found: 0.5
            }
        )
    );
    let (line, _) = refused(&format!(
        "{HEAD}0,0,0,0,0,0,0\n0.5,0,0,0,0,0,0\n0.4,0,0,0,0,0,0\n"
    ));
    assert_eq!(line, 4);
}

#[test]
fn the_first_sample_is_neutral() {
    let (line, kind) = refused(&format!("{HEAD}0,0,0,0,0,0,0.01\n1,0,0,0,0,0,0\n"));
    assert_eq!(line, 2);
    assert_eq!(
        kind,
        TrajectoryErrorKind::NotNeutral {
            column: "psi_rad",
            found: 0.01,
            tolerance: NEUTRAL_TOLERANCE_RAD
        }
    );
    // Within the tolerance is neutral.
    assert!(parse(&format!("{HEAD}0,0.00005,0,0,0,0,0.0005\n1,0,0,0,0,0,0\n")).is_ok());
}

#[test]
fn the_last_sample_is_neutral() {
    let (line, kind) = refused(&format!("{HEAD}0,0,0,0,0,0,0\n1,0,0.005,0,0,0,0\n# end\n"));
    assert_eq!(line, 3);
    assert_eq!(
        kind,
        TrajectoryErrorKind::EndNotNeutral {
            column: "y_m",
            found: 0.005,
            tolerance: NEUTRAL_TOLERANCE_M
        }
    );
}

#[test]
fn every_sample_is_inside_the_workspace() {
    let (line, kind) = refused(&format!(
        "{HEAD}0,0,0,0,0,0,0\n1,0,0,0.01,0,0,0\n2,0,0,-0.018,0,0,0\n"
    ));
    assert_eq!(line, 4);
    let TrajectoryErrorKind::OutsideWorkspace {
        column,
        found,
        limit,
    } = kind
    else {
        panic!("{kind:?}")
    };
    assert_eq!((column, found), ("z_m", -0.018));
    assert!((limit - 0.017).abs() < 1e-12);
    let (_, kind) = refused(&format!("{HEAD}0,0,0,0,0,0,0\n10,0,0,0,0,0.2,0\n"));
    assert!(matches!(
        kind,
        TrajectoryErrorKind::OutsideWorkspace {
            column: "theta_rad",
            ..
        }
    ));
}

#[test]
fn a_leg_faster_than_the_limit_is_refused_between_its_samples() {
    // 19 mm in 0.1 s: 0.19 m/s along x, about that on the legs.
    let (line, kind) = refused(&format!(
        "{HEAD}0,0,0,0,0,0,0\n2,0,0,0,0,0,0\n# fast\n2.1,0.019,0,0,0,0,0\n4,0,0,0,0,0,0\n"
    ));
    assert_eq!(line, 5);
    let TrajectoryErrorKind::TooFast {
        from_line,
        found_m_s,
        limit_m_s,
        t_s,
        ..
    } = kind
    else {
        panic!("{kind:?}")
    };
    assert_eq!(from_line, 3);
    assert!(found_m_s > 0.04 && found_m_s < 0.3, "{found_m_s}");
    assert_eq!(limit_m_s, 0.04);
    assert!(t_s > 2.0 && t_s <= 2.1);
    // The same move over 2 s is slow enough.
    assert!(parse(&format!(
        "{HEAD}0,0,0,0,0,0,0\n2,0,0,0,0,0,0\n4,0.019,0,0,0,0,0\n6,0,0,0,0,0,0\n"
    ))
    .is_ok());
    // Eq. 80 itself moves the legs at up to 0.034 m/s.
    assert!(parse(&csv_of(&paper_rows(0.02, 5.0))).is_ok());
}

#[test]
fn one_sample_is_not_a_trajectory() {
    let (line, kind) = refused(&format!("{HEAD}0,0,0,0,0,0,0\n# end\n"));
    assert_eq!(
        (line, kind),
        (3, TrajectoryErrorKind::TooFewSamples { found: 1 })
    );
}

#[test]
fn the_paper_variant_is_eq_80() {
    for t in [0.0, 0.3, 1.7, 4.99] {
        let (p, r, _) = paper_trajectory(t);
        assert_eq!(LeaderTrajectory::Paper.sample(t), (p, r));
    }
}
