//! The beat-alignment plot (PNG), drawn with `plotters`: two panels on one time axis, the
//! keypoints' right-hand height (top) and the robot's measured hand height (bottom), each with
//! the music's beats (grey lines) and its ictus (red dots) — a late ictus sits right of its
//! beat line. Heights are drawn upwards, so an ictus is a trough.

use std::path::Path;

use conductor_models::figure::{self, FONT, register_font};
use conductor_models::metrics::ictus_times_in;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::record::analysis::uniform;

use super::recording::{RecordingData, RenderError};

/// The plot's height, px; its width follows the music at [`PX_PER_S`].
pub const HEIGHT_PX: u32 = 480;
const PX_PER_S: f64 = 60.0;
const BEAT: RGBColor = RGBColor(175, 175, 175);
/// The ictus dots' colour (tests look for it).
pub const ICTUS: RGBColor = RGBColor(192, 57, 43);

/// One panel's hand: its samples and their rate for the ictus, Hz.
pub struct HandTrace<'a> {
    /// The panel's title.
    pub title: &'a str,
    /// (time s, y) pairs, time increasing, y downwards in image units as the metrics take it
    /// (drawn upwards, as height).
    pub samples: Vec<(f64, f64)>,
    /// The rate the ictus are found at, Hz.
    pub rate_hz: f64,
    /// The line's colour.
    pub colour: RGBColor,
}

/// An RGB image, 8 bits per channel, row after row.
pub struct Image {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// `width × height × 3` bytes.
    pub rgb: Vec<u8>,
}

/// Writes the recording's plot to `path`.
pub fn write_plot(data: &RecordingData, path: &Path) -> Result<(), RenderError> {
    let traces = [
        HandTrace {
            title: "keypoints: right hand",
            samples: data.keypoint_hand(),
            rate_hz: 30.0,
            colour: RGBColor(31, 78, 156),
        },
        HandTrace {
            title: "robot: measured hand",
            samples: data.robot_hand(),
            rate_hz: 100.0,
            colour: RGBColor(45, 106, 79),
        },
    ];
    let beats = data.beats.as_deref().unwrap_or_default();
    let image = draw(beats, &traces).map_err(|reason| RenderError::Plot {
        path: path.to_path_buf(),
        reason,
    })?;
    write_png(&image, path)
}

/// Draws the panels, one per trace, over the `beats_s`.
pub fn draw(beats_s: &[f64], traces: &[HandTrace]) -> Result<Image, String> {
    register_font()?;
    let end_s = traces
        .iter()
        .filter_map(|t| t.samples.last().map(|s| s.0))
        .chain(beats_s.last().copied())
        .fold(1.0, f64::max);
    let width = ((end_s * PX_PER_S) as u32 + 120).clamp(480, 20_000);
    let mut rgb = vec![255; width as usize * HEIGHT_PX as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (width, HEIGHT_PX)).into_drawing_area();
        let panels = root.split_evenly((traces.len().max(1), 1));
        for (k, (trace, panel)) in traces.iter().zip(&panels).enumerate() {
            let last = k + 1 == traces.len();
            draw_panel(panel, trace, beats_s, end_s, last).map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(Image {
        width,
        height: HEIGHT_PX,
        rgb,
    })
}

fn draw_panel<DB: DrawingBackend>(
    panel: &DrawingArea<DB, Shift>,
    trace: &HandTrace,
    beats_s: &[f64],
    end_s: f64,
    time_axis: bool,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let height = |y_down: f64| -y_down;
    let (lo, hi) = trace
        .samples
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| {
            (lo.min(height(s.1)), hi.max(height(s.1)))
        });
    let (lo, hi) = if lo < hi { (lo, hi) } else { (-1.0, 1.0) };
    let pad = 0.08 * (hi - lo);
    let mut chart = ChartBuilder::on(panel)
        .caption(trace.title, (FONT, 16))
        .margin(8)
        .x_label_area_size(if time_axis { 34 } else { 8 })
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..end_s, (lo - pad)..(hi + pad))?;
    let mut mesh = chart.configure_mesh();
    mesh.disable_x_mesh()
        .disable_y_mesh()
        .y_desc("height (image units)")
        .y_label_formatter(&|v| format!("{v:.2}"))
        .y_labels(4)
        .x_labels((end_s / 5.0).ceil() as usize + 1)
        .label_style((FONT, 12));
    if time_axis {
        mesh.x_desc("time (s)")
            .x_label_formatter(&|t| format!("{t:.0}"));
    } else {
        mesh.x_label_formatter(&|_| String::new());
    }
    mesh.draw()?;

    let (y0, y1) = (lo - pad, hi + pad);
    chart
        .draw_series(
            beats_s
                .iter()
                .map(|&b| PathElement::new([(b, y0), (b, y1)], BEAT.stroke_width(1))),
        )?
        .label("beat")
        .legend(|(x, y)| PathElement::new([(x, y - 6), (x, y + 6)], BEAT.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(
            trace.samples.iter().map(|&(t, y)| (t, height(y))),
            trace.colour.stroke_width(2),
        ))?
        .label("hand height")
        .legend(move |(x, y)| PathElement::new([(x - 8, y), (x + 8, y)], trace.colour));
    let grid = uniform(&trace.samples, trace.rate_hz);
    let ictus = ictus_times_in(&grid, trace.rate_hz).into_iter().map(|t| {
        let k = ((t * trace.rate_hz).round() as usize).min(grid.len().saturating_sub(1));
        Circle::new((t, height(grid[k])), 4, ICTUS.filled())
    });
    chart
        .draw_series(ictus)?
        .label("ictus")
        .legend(|(x, y)| Circle::new((x, y), 4, ICTUS.filled()));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font((FONT, 12))
        .draw()
}

fn write_png(image: &Image, path: &Path) -> Result<(), RenderError> {
    figure::write_png(path, image.width, image.height, &image.rgb).map_err(|source| {
        RenderError::Io {
            path: path.to_path_buf(),
            source,
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn is(image: &Image, x: u32, y: u32, colour: RGBColor) -> bool {
        let i = ((y * image.width + x) * 3) as usize;
        image.rgb[i..i + 3] == [colour.0, colour.1, colour.2]
    }

    /// Columns (x px) where some pixel has `colour`, grouped into runs: the runs' centres.
    fn runs_of(image: &Image, colour: RGBColor, rows: std::ops::Range<u32>) -> Vec<f64> {
        let inked: Vec<bool> = (0..image.width)
            .map(|x| rows.clone().any(|y| is(image, x, y, colour)))
            .collect();
        let mut centres = Vec::new();
        let mut start = None;
        for (x, &on) in inked.iter().chain([&false]).enumerate() {
            match (on, start) {
                (true, None) => start = Some(x),
                (false, Some(s)) => {
                    centres.push((s + x - 1) as f64 / 2.0);
                    start = None;
                }
                _ => {}
            }
        }
        centres
    }

    #[test]
    fn each_ictus_is_a_red_dot_on_its_beat_line_and_the_text_is_drawn() {
        // A hand bouncing at 2 Hz: its lowest point (an ictus) every 0.5 s, on the beats.
        let beats: Vec<f64> = (0..=20).map(|k| 0.5 * f64::from(k)).collect();
        let hand = |rate: f64| -> Vec<(f64, f64)> {
            (0..=(10.0 * rate) as usize)
                .map(|i| {
                    let t = i as f64 / rate;
                    (t, 0.1 * (1.0 - (std::f64::consts::TAU * t).sin().abs()))
                })
                .collect()
        };
        let traces = [
            HandTrace {
                title: "top",
                samples: hand(30.0),
                rate_hz: 30.0,
                colour: RGBColor(31, 78, 156),
            },
            HandTrace {
                title: "bottom",
                samples: hand(100.0),
                rate_hz: 100.0,
                colour: RGBColor(45, 106, 79),
            },
        ];
        let image = draw(&beats, &traces).expect("drawn");
        assert_eq!(image.rgb.len(), (image.width * image.height * 3) as usize);
        // The troughs lie in each panel's lower half, the legend in its upper right.
        let half = HEIGHT_PX / 2;
        for rows in [half / 2..half, half + half / 2..HEIGHT_PX] {
            let dots = runs_of(&image, ICTUS, rows.clone());
            let beat_lines = runs_of(&image, BEAT, rows);
            // Every trough but the two at the trace's ends is an ictus.
            assert_eq!(dots.len(), beats.len() - 2, "{dots:?}");
            // Each dot is centred on a beat line, within 2 px (31 ms at 65 px/s).
            for dot in &dots {
                let nearest = beat_lines
                    .iter()
                    .map(|b| (b - dot).abs())
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    nearest <= 2.0,
                    "a dot at x {dot} is {nearest} px off its beat"
                );
            }
        }
        // Text (titles, labels, legend) is drawn in dark anti-aliased grey/black.
        let dark = image
            .rgb
            .chunks_exact(3)
            .filter(|p| p.iter().all(|&c| c < 80))
            .count();
        assert!(dark > 2_000, "only {dark} dark pixels: no text?");
    }

    #[test]
    fn a_flat_or_empty_hand_still_draws() {
        let flat = HandTrace {
            title: "flat",
            samples: vec![(0.0, 1.0), (1.0, 1.0)],
            rate_hz: 30.0,
            colour: BLACK,
        };
        let empty = HandTrace {
            title: "empty",
            samples: Vec::new(),
            rate_hz: 100.0,
            colour: BLACK,
        };
        let image = draw(&[], &[flat, empty]).expect("drawn");
        assert_eq!(image.height, HEIGHT_PX);
    }
}
