//! # l04_plot — PNG figures for the tools
//!
//! A grid of line-chart panels in one PNG: the trainer's learning curves, comparisons of
//! runs, later the recorded runs' plots. plotters on a bitmap with DejaVu Sans embedded
//! (ab_glyph), so a figure needs no system font, no display and no Python.

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum PlotError {
    #[error("{path}: {message}")]
    Draw { path: String, message: String },
    #[error("nothing to plot: {0}")]
    Empty(String),
}

/// One line: a label for the legend and its points (non-finite points are skipped).
#[derive(Clone, Debug, Default)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// One chart of the grid.
#[derive(Clone, Debug, Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
}

/// Panel size in pixels.
const PANEL_W: u32 = 640;
const PANEL_H: u32 = 400;
/// Line colours, in series order (a colour-blind-safe palette).
const PALETTE: [RGBColor; 6] =
    [RGBColor(0, 114, 178), RGBColor(213, 94, 0), RGBColor(0, 158, 115), RGBColor(204, 121, 167), RGBColor(230, 159, 0), RGBColor(86, 180, 233)];

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded DejaVu Sans is a valid TrueType file: registration cannot fail.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

/// The finite range of `values`, widened so that a flat line still gets an axis.
fn range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = values.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if !lo.is_finite() {
        return None;
    }
    let pad = if hi > lo { 0.05 * (hi - lo) } else { lo.abs().max(1.0) * 0.05 };
    Some((lo - pad, hi + pad))
}

/// Axis numbers without a float's noise: 1.2M, 250k, 0.035.
fn short_number(v: f64) -> String {
    let a = v.abs();
    if a >= 1e6 {
        format!("{:.1}M", v / 1e6)
    } else if a >= 1e4 {
        format!("{:.0}k", v / 1e3)
    } else if a >= 100.0 || a == 0.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.3}").trim_end_matches('0').trim_end_matches('.').to_owned()
    }
}

/// Writes `panels` as a grid of `columns` to the PNG `path`.
pub fn write_panels(path: &Path, panels: &[Panel], columns: usize) -> Result<(), PlotError> {
    if panels.is_empty() {
        return Err(PlotError::Empty(path.display().to_string()));
    }
    register_font();
    let err = |e: &dyn std::fmt::Display| PlotError::Draw { path: path.display().to_string(), message: e.to_string() };
    let columns = columns.clamp(1, panels.len());
    let rows = panels.len().div_ceil(columns);
    let root = BitMapBackend::new(path, (PANEL_W * columns as u32, PANEL_H * rows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    for (area, panel) in root.split_evenly((rows, columns)).iter().zip(panels) {
        draw_panel(area, panel).map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, plotters::coord::Shift>, panel: &Panel) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let points = || panel.series.iter().flat_map(|s| s.points.iter().copied()).filter(|(x, y)| x.is_finite() && y.is_finite());
    let (Some(xr), Some(yr)) = (range(points().map(|p| p.0)), range(points().map(|p| p.1))) else {
        // No finite data: the title alone says so.
        area.titled(&format!("{} (no data)", panel.title), ("sans-serif", 20))?;
        return Ok(());
    };
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
    chart
        .configure_mesh()
        .x_label_formatter(&|v| short_number(*v))
        .y_label_formatter(&|v| short_number(*v))
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    for (k, s) in panel.series.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        let finite = s.points.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite());
        let drawn = chart.draw_series(LineSeries::new(finite, color.stroke_width(2)))?;
        if !s.label.is_empty() {
            drawn.label(s.label.as_str()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
        }
    }
    if panel.series.iter().any(|s| !s.label.is_empty()) {
        chart.configure_series_labels().background_style(WHITE.mix(0.85)).border_style(BLACK).label_font(("sans-serif", 13)).draw()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grid_of_panels_becomes_a_png_of_the_grid_size() {
        let dir = std::env::temp_dir().join(format!("l04_plot_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("grid.png");
        let line = |label: &str, k: f64| Series { label: label.into(), points: (0..50).map(|i| (i as f64, k * (i as f64).sqrt())).collect() };
        let panels = vec![
            Panel { title: "two runs".into(), x_label: "steps".into(), y_label: "reward".into(), series: vec![line("a", 1.0), line("b", 2.0)] },
            Panel { title: "flat".into(), series: vec![Series { label: String::new(), points: vec![(0.0, 1.0), (1.0, 1.0)] }], ..Default::default() },
            Panel { title: "nan only".into(), series: vec![Series { label: "x".into(), points: vec![(f64::NAN, 1.0)] }], ..Default::default() },
        ];
        write_panels(&path, &panels, 2).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        // IHDR: width and height, big-endian, at bytes 16..24.
        let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
        let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
        assert_eq!((w, h), (2 * PANEL_W, 2 * PANEL_H));
        assert!(matches!(write_panels(&path, &[], 1), Err(PlotError::Empty(_))));
        assert_eq!([short_number(1.3e6), short_number(250_000.0), short_number(0.0350), short_number(12.0)], ["1.3M", "250k", "0.035", "12"]);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
