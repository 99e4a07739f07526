//! Fig. 7 of the paper: desired vs actual follower task-space speeds, six panels, with the
//! error underneath each, as PNG and SVG.
//!
//! Text is drawn with DejaVu Sans compiled into the binary (plotters' `ab_glyph` backend),
//! so plotting needs no fontconfig or system fonts.

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::metrics::SpeedSeries;

/// A plot that could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw {path}: {message}")]
pub struct PlotError {
    /// The file being written.
    pub path: String,
    /// What went wrong.
    pub message: String,
}

const TITLES: [&str; 6] = [
    "(a) linear speed x [m/s]",
    "(b) angular speed x [rad/s]",
    "(c) linear speed y [m/s]",
    "(d) angular speed y [rad/s]",
    "(e) linear speed z [m/s]",
    "(f) angular speed z [rad/s]",
];
// Panel k shows axis PANEL_AXIS[k]: the paper pairs linear and angular axes per row.
const PANEL_AXIS: [usize; 6] = [0, 3, 1, 4, 2, 5];

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is compiled in and known to parse; a failure would only lose labels.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

/// Draw Fig. 7 to `png` and `svg` (either may be `None`).
pub fn speed_tracking(
    series: &SpeedSeries,
    title: &str,
    png: Option<&Path>,
    svg: Option<&Path>,
) -> Result<(), PlotError> {
    register_font();
    let size = (1600, 1500);
    if let Some(path) = png {
        let root = BitMapBackend::new(path, size).into_drawing_area();
        draw(&root, series, title).map_err(|m| err(path, m))?;
        root.present().map_err(|e| err(path, e.to_string()))?;
    }
    if let Some(path) = svg {
        let root = SVGBackend::new(path, size).into_drawing_area();
        draw(&root, series, title).map_err(|m| err(path, m))?;
        root.present().map_err(|e| err(path, e.to_string()))?;
    }
    Ok(())
}

fn err(path: &Path, message: String) -> PlotError {
    PlotError {
        path: path.display().to_string(),
        message,
    }
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    series: &SpeedSeries,
    title: &str,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let root = root
        .titled(title, ("sans-serif", 30))
        .map_err(|e| e.to_string())?;
    let panels = root.split_evenly((3, 2));
    let t0 = series.time_s.first().copied().unwrap_or(0.0);
    let t1 = series.time_s.last().copied().unwrap_or(1.0).max(t0 + 1e-6);
    for (k, area) in panels.iter().enumerate() {
        let axis = PANEL_AXIS[k];
        let (upper, lower) = area.split_vertically(area.dim_in_pixel().1 * 7 / 10);
        let desired: Vec<(f64, f64)> = series
            .time_s
            .iter()
            .zip(&series.desired)
            .map(|(t, d)| (*t, d[axis]))
            .collect();
        let actual: Vec<(f64, f64)> = series
            .time_s
            .iter()
            .zip(&series.actual)
            .map(|(t, a)| (*t, a[axis]))
            .collect();
        let error: Vec<(f64, f64)> = desired
            .iter()
            .zip(&actual)
            .map(|(d, a)| (d.0, d.1 - a.1))
            .collect();
        let (lo, hi) = range(desired.iter().chain(&actual).map(|p| p.1));
        let mut chart = ChartBuilder::on(&upper)
            .caption(TITLES[k], ("sans-serif", 22))
            .margin(8)
            .x_label_area_size(0)
            .y_label_area_size(70)
            .build_cartesian_2d(t0..t1, lo..hi)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .y_labels(8)
            .y_label_formatter(&|v| format!("{v:.3}"))
            .label_style(("sans-serif", 15))
            .draw()
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(LineSeries::new(desired, BLUE.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label("desired")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
        chart
            .draw_series(LineSeries::new(actual, RED.stroke_width(1)))
            .map_err(|e| e.to_string())?
            .label("actual")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .draw()
            .map_err(|e| e.to_string())?;

        let (elo, ehi) = range(error.iter().map(|p| p.1));
        let mut chart = ChartBuilder::on(&lower)
            .margin(8)
            .x_label_area_size(35)
            .y_label_area_size(70)
            .build_cartesian_2d(t0..t1, elo..ehi)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("time [s]")
            .y_desc("error")
            .y_labels(4)
            .y_label_formatter(&|v| format!("{v:.1e}"))
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(LineSeries::new(error, BLACK.stroke_width(1)))
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

// A plotting range around the finite values, never empty.
fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad, hi + pad)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_a_png_and_an_svg() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = SpeedSeries::default();
        for k in 0..500 {
            let t = k as f64 * 0.01;
            let d = (t * 1.3).sin();
            s.push(t, [d, d, d, d, d, d], [d * 0.98; 6]);
        }
        let png = std::env::var_os("TETHER_KEEP_PLOT")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(|| dir.path().join("fig7.png"));
        let svg = dir.path().join("fig7.svg");
        speed_tracking(&s, "test", Some(&png), Some(&svg)).unwrap();
        let png_bytes = std::fs::read(&png).unwrap();
        assert_eq!(&png_bytes[1..4], b"PNG");
        let svg_text = std::fs::read_to_string(&svg).unwrap();
        assert!(svg_text.contains("<svg") && svg_text.contains("angular speed z"));
    }

    #[test]
    fn unwritable_path_is_an_error_naming_it() {
        let s = SpeedSeries::default();
        let e =
            speed_tracking(&s, "t", Some(Path::new("/nonexistent/dir/a.png")), None).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/dir/a.png"), "{e}");
    }
}
