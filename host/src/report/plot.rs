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

/// Draw Fig. 7 to `png` and `svg` (either may be `None`). The tracking is evaluated from
/// `evaluated_from_s` on (the metrics leave out the start transient): the error strips
/// are scaled to that window, and the time before it is shaded.
pub fn speed_tracking(
    series: &SpeedSeries,
    title: &str,
    evaluated_from_s: f64,
    png: Option<&Path>,
    svg: Option<&Path>,
) -> Result<(), PlotError> {
    register_font();
    let size = (1600, 1540);
    if let Some(path) = png {
        let root = BitMapBackend::new(path, size).into_drawing_area();
        draw(&root, series, title, evaluated_from_s).map_err(|m| err(path, m))?;
        root.present().map_err(|e| err(path, e.to_string()))?;
    }
    if let Some(path) = svg {
        let root = SVGBackend::new(path, size).into_drawing_area();
        draw(&root, series, title, evaluated_from_s).map_err(|m| err(path, m))?;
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

const DESIRED: RGBColor = BLUE;
const ACTUAL: RGBColor = RED;
const SHADE: RGBColor = RGBColor(225, 225, 225);

/// One legend for the whole figure, in a band of its own above the panels (never over the
/// data), with what the shading means.
fn legend<DB: DrawingBackend>(band: &DrawingArea<DB, Shift>) -> Result<(), String> {
    let font = ("sans-serif", 18).into_font();
    let y = band.dim_in_pixel().1 as i32 / 2;
    let mut x = 40;
    for (label, color, width) in [("desired", DESIRED, 3), ("actual", ACTUAL, 2)] {
        band.draw(&PathElement::new(
            vec![(x, y), (x + 40, y)],
            color.stroke_width(width),
        ))
        .map_err(|e| e.to_string())?;
        band.draw(&Text::new(label, (x + 48, y - 9), font.clone()))
            .map_err(|e| e.to_string())?;
        x += 160;
    }
    band.draw(&Rectangle::new(
        [(x, y - 8), (x + 40, y + 8)],
        SHADE.filled(),
    ))
    .map_err(|e| e.to_string())?;
    band.draw(&Text::new(
        "start transient, not evaluated (error strips scaled to the evaluated window)",
        (x + 48, y - 9),
        font,
    ))
    .map_err(|e| e.to_string())?;
    Ok(())
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    series: &SpeedSeries,
    title: &str,
    evaluated_from_s: f64,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let root = root
        .titled(title, ("sans-serif", 30))
        .map_err(|e| e.to_string())?;
    let (band, body) = root.split_vertically(40);
    legend(&band)?;
    let panels = body.split_evenly((3, 2));
    let t0 = series.time_s.first().copied().unwrap_or(0.0);
    let t1 = series.time_s.last().copied().unwrap_or(1.0).max(t0 + 1e-6);
    let t_eval = evaluated_from_s.clamp(t0, t1);
    let evaluated = |t: f64| t >= evaluated_from_s;
    for (k, area) in panels.iter().enumerate() {
        let axis = PANEL_AXIS[k];
        let unit = if axis < 3 { "m/s" } else { "rad/s" };
        let (upper, lower) = area.split_vertically(area.dim_in_pixel().1 * 7 / 10);
        let pick = |values: &[[f64; 6]]| -> Vec<(f64, f64)> {
            series
                .time_s
                .iter()
                .zip(values)
                .map(|(t, v)| (*t, v[axis]))
                .collect()
        };
        let desired = pick(&series.desired);
        let actual = pick(&series.actual);
        let error: Vec<(f64, f64)> = desired
            .iter()
            .zip(&actual)
            .map(|(d, a)| (d.0, d.1 - a.1))
            .collect();
        // The error strip is scaled to what is evaluated. The speeds show the whole phase
        // but the step at its very start (the first tenth of the transient window: a step
        // of the desired speed that the drives take tens of milliseconds to follow).
        let in_window = |p: &&(f64, f64)| evaluated(p.0);
        let after_step = |p: &&(f64, f64)| p.0 >= t0 + (evaluated_from_s - t0) / 10.0;
        let (lo, hi) = range(
            desired
                .iter()
                .chain(&actual)
                .filter(after_step)
                .map(|p| p.1),
        );
        let mut chart = ChartBuilder::on(&upper)
            .caption(TITLES[k], ("sans-serif", 22))
            .margin(8)
            .x_label_area_size(0)
            .y_label_area_size(80)
            .build_cartesian_2d(t0..t1, lo..hi)
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(t0, lo), (t_eval, hi)],
                SHADE.filled(),
            )))
            .map_err(|e| e.to_string())?;
        let decimals = decimals_for(hi - lo);
        chart
            .configure_mesh()
            .y_labels(8)
            .y_label_formatter(&|v| tick_label(*v, decimals))
            .label_style(("sans-serif", 15))
            .draw()
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(LineSeries::new(desired, DESIRED.stroke_width(2)))
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(LineSeries::new(actual, ACTUAL.stroke_width(1)))
            .map_err(|e| e.to_string())?;

        let (elo, ehi) = range(error.iter().filter(in_window).map(|p| p.1));
        let mut chart = ChartBuilder::on(&lower)
            .margin(8)
            .x_label_area_size(35)
            .y_label_area_size(80)
            .build_cartesian_2d(t0..t1, elo..ehi)
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(t0, elo), (t_eval, ehi)],
                SHADE.filled(),
            )))
            .map_err(|e| e.to_string())?;
        let edecimals = decimals_for(ehi - elo);
        chart
            .configure_mesh()
            .x_desc("time [s]")
            .y_desc(format!("error [{unit}]"))
            .y_labels(4)
            .y_label_formatter(&|v| tick_label(*v, edecimals))
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(LineSeries::new(error, BLACK.stroke_width(1)))
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Decimals that tell ticks over `span` apart (about 8 of them; one more than the tick
/// step's own, since the mesh may step by halves).
fn decimals_for(span: f64) -> usize {
    if !(span.is_finite() && span > 0.0) {
        return 3;
    }
    let step = span / 8.0;
    (1.0 - step.log10().floor()).clamp(0.0, 9.0) as usize
}

/// A tick label with `decimals` places; a value that rounds to zero is `0`, never `-0.000`.
fn tick_label(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        format!("{:.decimals$}", 0.0)
    } else {
        s
    }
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
        speed_tracking(&s, "test", 1.0, Some(&png), Some(&svg)).unwrap();
        let png_bytes = std::fs::read(&png).unwrap();
        assert_eq!(&png_bytes[1..4], b"PNG");
        let svg_text = std::fs::read_to_string(&svg).unwrap();
        assert!(svg_text.contains("<svg") && svg_text.contains("angular speed z"));
    }

    #[test]
    fn unwritable_path_is_an_error_naming_it() {
        let s = SpeedSeries::default();
        let e = speed_tracking(
            &s,
            "t",
            1.0,
            Some(Path::new("/nonexistent/dir/a.png")),
            None,
        )
        .unwrap_err();
        assert!(e.to_string().contains("/nonexistent/dir/a.png"), "{e}");
    }

    #[test]
    fn tick_labels_never_say_minus_zero() {
        assert_eq!(tick_label(-0.0001, 3), "0.000");
        assert_eq!(tick_label(-0.0, 1), "0.0");
        assert_eq!(tick_label(-0.0016, 3), "-0.002");
        assert_eq!(tick_label(0.25, 2), "0.25");
        assert_eq!(decimals_for(0.08), 3);
        assert_eq!(decimals_for(0.8), 2);
        assert_eq!(decimals_for(80.0), 0);
    }

    #[test]
    fn the_strips_are_scaled_to_the_evaluated_window() {
        // A start transient a hundred times the later error must not set the scale.
        let values = (0..500).map(|k| {
            if k < 100 {
                10.0
            } else {
                (k as f64 * 0.1).sin() * 0.1
            }
        });
        let times: Vec<f64> = (0..500).map(|k| k as f64 * 0.01).collect();
        let (lo, hi) = range(
            times
                .iter()
                .zip(values)
                .filter(|(t, _)| **t >= 1.0)
                .map(|(_, v)| v),
        );
        assert!(hi < 0.2 && lo > -0.2, "{lo}..{hi}");
    }
}
