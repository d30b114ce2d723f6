//! A run's learning curves (PNG) and held-out table, read from its log: what
//! `conductor-train report RUN` shows of any stage's run.
//!
//! Every numeric field of a step's record is a curve (the stages log different quantities);
//! the fields of its `held_out` object, logged on evaluation steps, are the held-out curves and
//! the table's columns. A resumed run logs again the steps after its last checkpoint: the last
//! record of a step is the one that counts.

use std::collections::BTreeMap;
use std::path::Path;

use plotters::prelude::*;
use serde_json::{Map, Value};

use super::run::RunError;
use crate::figure::{self, FONT, register_font};

/// One quantity over the run's steps.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// The field's name (`held_out.NAME` for a held-out score).
    pub name: String,
    /// `(step, value)`, steps increasing.
    pub points: Vec<(usize, f64)>,
}

/// What a run's log holds.
#[derive(Debug, Clone, PartialEq)]
pub struct RunLog {
    /// Steps logged (the last record of each).
    pub steps: usize,
    /// The steps' seconds added up (the wall time of the steps, evaluations included).
    pub seconds: f64,
    /// The training quantities, then the held-out ones.
    pub curves: Vec<Curve>,
    /// The held-out scores per evaluation step: `(step, name → value)`.
    pub held_out: Vec<(usize, BTreeMap<String, f64>)>,
    /// Lines that were not a step's record (a run killed while writing leaves one).
    pub unreadable_lines: usize,
}

/// Fields that say where a record is, not how the run goes.
const NOT_CURVES: [&str; 3] = ["step", "steps", "seconds"];
/// Held-out fields that count what was scored (the table's columns, not curves to plot).
pub const HELD_OUT_COUNTS: [&str; 1] = ["pieces"];

/// Reads `log.jsonl` of the run in `dir`.
pub fn read_log(dir: &Path) -> Result<RunLog, RunError> {
    let path = dir.join("log.jsonl");
    let text = std::fs::read_to_string(&path).map_err(|source| RunError::Io {
        path: path.clone(),
        source,
    })?;
    let mut by_step: BTreeMap<usize, Map<String, Value>> = BTreeMap::new();
    let mut unreadable_lines = 0;
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let record = serde_json::from_str::<Map<String, Value>>(line).ok();
        match record.and_then(|r| Some((r.get("step")?.as_u64()? as usize, r))) {
            Some((step, record)) => {
                by_step.insert(step, record);
            }
            None => unreadable_lines += 1,
        }
    }
    if by_step.is_empty() {
        return Err(RunError::Json {
            path,
            reason: "no step's record (is this a run's folder?)".into(),
        });
    }
    let mut training: BTreeMap<String, Vec<(usize, f64)>> = BTreeMap::new();
    let mut held_out_curves: BTreeMap<String, Vec<(usize, f64)>> = BTreeMap::new();
    let mut held_out = Vec::new();
    let mut seconds = 0.0;
    for (&step, record) in &by_step {
        seconds += record.get("seconds").and_then(Value::as_f64).unwrap_or(0.0);
        for (name, value) in record {
            if let Some(v) = value
                .as_f64()
                .filter(|_| !NOT_CURVES.contains(&name.as_str()))
            {
                training.entry(name.clone()).or_default().push((step, v));
            }
        }
        if let Some(scores) = record.get("held_out").and_then(Value::as_object) {
            let scores: BTreeMap<String, f64> = scores
                .iter()
                .filter_map(|(name, v)| Some((name.clone(), v.as_f64()?)))
                .collect();
            for (name, v) in scores
                .iter()
                .filter(|(name, _)| !HELD_OUT_COUNTS.contains(&name.as_str()))
            {
                held_out_curves
                    .entry(format!("held_out.{name}"))
                    .or_default()
                    .push((step, *v));
            }
            held_out.push((step, scores));
        }
    }
    let curves = training
        .into_iter()
        .chain(held_out_curves)
        .map(|(name, points)| Curve { name, points })
        .collect();
    Ok(RunLog {
        steps: by_step.len(),
        seconds,
        curves,
        held_out,
        unreadable_lines,
    })
}

/// A panel's size, px; panels sit [`COLUMNS`] to a row.
const PANEL_PX: (u32, u32) = (420, 260);
const COLUMNS: u32 = 3;
const TRAINING: RGBColor = RGBColor(31, 78, 156);
const HELD_OUT: RGBColor = RGBColor(192, 57, 43);

/// Draws each curve in a panel of its own: training quantities as the raw values (light) and
/// their running mean over a hundredth of the run (dark), held-out scores as dots joined.
pub fn draw_curves(curves: &[Curve], path: &Path) -> Result<(), String> {
    register_font()?;
    let rows = (curves.len() as u32).div_ceil(COLUMNS).max(1);
    let (width, height) = (PANEL_PX.0 * COLUMNS, PANEL_PX.1 * rows);
    let mut rgb = vec![255; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (width, height)).into_drawing_area();
        let panels = root.split_evenly((rows as usize, COLUMNS as usize));
        for (curve, panel) in curves.iter().zip(&panels) {
            draw_panel(panel, curve).map_err(|e| format!("{}: {e}", curve.name))?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    figure::write_png(path, width, height, &rgb).map_err(|e| format!("{}: {e}", path.display()))
}

fn draw_panel<DB: DrawingBackend>(
    panel: &DrawingArea<DB, plotters::coord::Shift>,
    curve: &Curve,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let finite: Vec<(f64, f64)> = curve
        .points
        .iter()
        .map(|&(s, v)| (s as f64, v))
        .filter(|p| p.1.is_finite())
        .collect();
    let (first, last) = (
        finite.first().map_or(0.0, |p| p.0),
        finite.last().map_or(1.0, |p| p.0),
    );
    let (lo, hi) = finite
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.1), hi.max(p.1))
        });
    let (lo, hi) = if lo < hi {
        (lo, hi)
    } else if lo.is_finite() {
        (lo - 0.5, lo + 0.5)
    } else {
        (0.0, 1.0)
    };
    let pad = 0.05 * (hi - lo);
    let mut chart = ChartBuilder::on(panel)
        .caption(&curve.name, (FONT, 15))
        .margin(8)
        .x_label_area_size(28)
        .y_label_area_size(56)
        .build_cartesian_2d(first..last.max(first + 1.0), (lo - pad)..(hi + pad))?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_desc("step")
        .x_labels(5)
        .y_labels(5)
        .x_label_formatter(&|s| format!("{s:.0}"))
        .y_label_formatter(&|v| format!("{v:.3}"))
        .label_style((FONT, 11))
        .draw()?;
    if curve.name.starts_with("held_out.") {
        chart.draw_series(LineSeries::new(
            finite.iter().copied(),
            HELD_OUT.stroke_width(2),
        ))?;
        chart.draw_series(finite.iter().map(|&p| Circle::new(p, 3, HELD_OUT.filled())))?;
    } else {
        chart.draw_series(LineSeries::new(
            finite.iter().copied(),
            TRAINING.mix(0.25).stroke_width(1),
        ))?;
        chart.draw_series(LineSeries::new(
            running_mean(&finite, (finite.len() / 100).max(1)),
            TRAINING.stroke_width(2),
        ))?;
    }
    Ok(())
}

/// The mean of each point's last `span` values (fewer at the start).
fn running_mean(points: &[(f64, f64)], span: usize) -> Vec<(f64, f64)> {
    let mut sum = 0.0;
    points
        .iter()
        .enumerate()
        .map(|(i, &(x, v))| {
            sum += v;
            if i >= span {
                sum -= points[i - span].1;
            }
            (x, sum / (i + 1).min(span) as f64)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn log_of(lines: &[&str]) -> tempfile::TempDir {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("log.jsonl"), lines.join("\n")).unwrap();
        dir
    }

    #[test]
    fn the_last_record_of_a_step_counts_and_held_out_scores_are_columns() {
        let dir = log_of(&[
            r#"{"step":1,"steps":3,"loss":4.0,"seconds":1.0}"#,
            r#"{"step":2,"steps":3,"loss":3.0,"seconds":1.0,"held_out":{"beat_f":0.2}}"#,
            // Killed after step 2's checkpoint at 1: resumed, step 2 again, then 3.
            r#"{"step":2,"steps":3,"loss":2.5,"seconds":1.5,"held_out":{"beat_f":0.3,"pieces":4}}"#,
            r#"{"step":3,"steps":3,"loss":2.0,"seconds":1.0,"held_out":{"beat_f":0.4}}"#,
            r#"{"step":4,"steps":"#,
        ]);
        let log = read_log(dir.path()).unwrap();
        assert_eq!((log.steps, log.unreadable_lines), (3, 1));
        assert!((log.seconds - 3.5).abs() < 1e-12);
        let names: Vec<&str> = log.curves.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["loss", "held_out.beat_f"]);
        assert_eq!(log.curves[0].points, [(1, 4.0), (2, 2.5), (3, 2.0)]);
        assert_eq!(log.held_out.len(), 2);
        assert_eq!(log.held_out[0].0, 2);
        assert_eq!(log.held_out[0].1["beat_f"], 0.3);
        // A count is the table's, not a curve.
        assert_eq!(log.held_out[0].1["pieces"], 4.0);

        let png = dir.path().join("curves.png");
        draw_curves(&log.curves, &png).unwrap();
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
    }

    #[test]
    fn a_folder_without_a_log_or_records_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let error = read_log(dir.path()).unwrap_err().to_string();
        assert!(error.contains("log.jsonl"), "{error}");
        let dir = log_of(&["not json"]);
        let error = read_log(dir.path()).unwrap_err().to_string();
        assert!(error.contains("no step's record"), "{error}");
    }

    #[test]
    fn the_running_mean_spans_the_last_values() {
        let points: Vec<(f64, f64)> = (0..5).map(|i| (i as f64, i as f64)).collect();
        let mean: Vec<f64> = running_mean(&points, 2).into_iter().map(|p| p.1).collect();
        assert_eq!(mean, [0.0, 0.5, 1.5, 2.5, 3.5]);
    }
}
