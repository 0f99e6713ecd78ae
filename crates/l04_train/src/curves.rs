//! Learning curves: `progress.csv` of one or several runs to a PNG grid (steps on x).

use std::path::Path;

use l04_plot::{Panel, PlotError, Series};

#[derive(Debug, thiserror::Error)]
pub enum CurvesError {
    #[error("{path}: {why}")]
    Csv { path: String, why: String },
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// One run's progress.csv: its column names and rows of numbers.
pub struct Progress {
    pub label: String,
    columns: Vec<String>,
    rows: Vec<Vec<f64>>,
}

impl Progress {
    pub fn read(path: &Path, label: &str) -> Result<Self, CurvesError> {
        let bad = |why: String| CurvesError::Csv { path: path.display().to_string(), why };
        let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
        let mut lines = text.lines();
        let columns: Vec<String> = lines.next().ok_or_else(|| bad("empty".into()))?.split(',').map(str::to_owned).collect();
        let rows = lines
            .enumerate()
            .map(|(i, line)| {
                let row: Vec<f64> = line.split(',').map(|v| v.trim().parse::<f64>().unwrap_or(f64::NAN)).collect();
                if row.len() == columns.len() { Ok(row) } else { Err(bad(format!("line {}: {} values for {} columns", i + 2, row.len(), columns.len()))) }
            })
            .collect::<Result<_, _>>()?;
        Ok(Self { label: label.to_owned(), columns, rows })
    }

    /// `(steps_total, column)` points, or None if the run has no such column.
    pub fn series(&self, column: &str) -> Option<Vec<(f64, f64)>> {
        let x = self.columns.iter().position(|c| c == "steps_total")?;
        let y = self.columns.iter().position(|c| c == column)?;
        Some(self.rows.iter().map(|r| (r[x], r[y])).collect())
    }

    /// The column's last finite value.
    pub fn last(&self, column: &str) -> Option<f64> {
        self.series(column)?.iter().rev().map(|p| p.1).find(|v| v.is_finite())
    }
}

/// The panels every figure has: `(column, title, y label, scale)`.
const PANELS: [(&str, &str, &str, f64); 10] = [
    ("episode_steps", "episode length", "s", 1.0 / 40.0),
    ("reward", "reward per step (all terms)", "reward", 1.0),
    ("r_linear_velocity", "velocity tracking (x, y)", "reward", 1.0),
    ("r_yaw_rate", "yaw-rate tracking", "reward", 1.0),
    ("r_stability", "stability (roll, pitch)", "reward", 1.0),
    ("r_leg_length", "periodic leg length", "reward", 1.0),
    ("falls", "falls per iteration", "episodes", 1.0),
    ("value_loss", "value loss", "loss", 1.0),
    ("smooth_temporal", "temporal smoothness term", "|pi(s_t) - pi(s_t+1)|^2", 1.0),
    ("randomization_level", "domain-randomisation level", "0 nominal .. 1 full", 1.0),
];

/// Moving mean over `window` points (the per-iteration figures are noisy).
fn smooth(points: &[(f64, f64)], window: usize) -> Vec<(f64, f64)> {
    let w = window.max(1);
    (0..points.len())
        .map(|i| {
            let from = i.saturating_sub(w - 1);
            let finite: Vec<f64> = points[from..=i].iter().map(|p| p.1).filter(|v| v.is_finite()).collect();
            (points[i].0, if finite.is_empty() { f64::NAN } else { finite.iter().sum::<f64>() / finite.len() as f64 })
        })
        .collect()
}

/// Writes the learning curves of `runs` (overlaid, one colour per run) to `out`.
pub fn write(runs: &[Progress], out: &Path) -> Result<(), CurvesError> {
    let panels: Vec<Panel> = PANELS
        .iter()
        .map(|&(column, title, y_label, scale)| Panel {
            title: title.to_owned(),
            x_label: "environment steps".to_owned(),
            y_label: y_label.to_owned(),
            series: runs
                .iter()
                .filter_map(|run| {
                    let points: Vec<(f64, f64)> = run.series(column)?.into_iter().map(|(x, y)| (x, y * scale)).collect();
                    Some(Series { label: if runs.len() > 1 { run.label.clone() } else { String::new() }, points: smooth(&points, 10) })
                })
                .collect(),
        })
        .collect();
    l04_plot::write_panels(out, &panels, 2)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_progress_file_reads_by_column_and_a_short_row_is_refused() {
        let dir = std::env::temp_dir().join(format!("l04_curves_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("progress.csv");
        std::fs::write(&path, "iteration,steps_total,episode_steps\n1,1024,NaN\n2,2048,80\n").unwrap();
        let p = Progress::read(&path, "a").unwrap();
        assert_eq!(p.series("episode_steps").unwrap()[1], (2048.0, 80.0));
        assert_eq!(p.last("episode_steps"), Some(80.0));
        assert!(p.series("nope").is_none());
        assert_eq!(smooth(&[(0.0, 1.0), (1.0, f64::NAN), (2.0, 3.0)], 3)[2], (2.0, 2.0));
        write(&[p], &dir.join("curves.png")).unwrap();
        std::fs::write(&path, "iteration,steps_total\n1\n").unwrap();
        assert!(matches!(Progress::read(&path, "a"), Err(CurvesError::Csv { .. })));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
