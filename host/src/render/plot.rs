//! The beat-alignment plot (PNG): the music's beats (grey lines), the keypoints' right-hand
//! height (blue, top) and the robot's measured hand height (green, bottom), each with its
//! ictus marked (dots) — late ictus sit right of their beat line. Seconds along the bottom.

use std::io::BufWriter;
use std::path::Path;

use conductor_models::metrics::ictus_times_in;

use crate::record::analysis::uniform;

use super::recording::{RecordingData, RenderError};

const HEIGHT: usize = 320;
const MARGIN: usize = 20;
const PX_PER_S: f64 = 60.0;

struct Canvas {
    width: usize,
    rgb: Vec<u8>,
}

impl Canvas {
    fn new(width: usize) -> Self {
        Self {
            width,
            rgb: vec![255; width * HEIGHT * 3],
        }
    }

    fn put(&mut self, x: i64, y: i64, colour: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < HEIGHT {
            let i = (y as usize * self.width + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&colour);
        }
    }

    fn line(&mut self, (x0, y0): (f64, f64), (x1, y1): (f64, f64), colour: [u8; 3]) {
        let steps = (x1 - x0).abs().max((y1 - y0).abs()).ceil().max(1.0) as usize;
        for s in 0..=steps {
            let w = s as f64 / steps as f64;
            let (x, y) = (x0 + w * (x1 - x0), y0 + w * (y1 - y0));
            // Two pixels thick.
            self.put(x.round() as i64, y.round() as i64, colour);
            self.put(x.round() as i64, y.round() as i64 + 1, colour);
        }
    }

    fn dot(&mut self, (x, y): (f64, f64), colour: [u8; 3]) {
        for dy in -3i64..=3 {
            for dx in -3i64..=3 {
                if dx * dx + dy * dy <= 9 {
                    self.put(x.round() as i64 + dx, y.round() as i64 + dy, colour);
                }
            }
        }
    }

    /// Digits in a 3×5 pixel font, scaled ×2.
    fn number(&mut self, x: i64, y: i64, value: usize, colour: [u8; 3]) {
        const DIGITS: [u16; 10] = [
            0o75557, 0o22222, 0o71747, 0o71717, 0o55711, 0o74717, 0o74757, 0o71111, 0o75757,
            0o75717,
        ];
        for (k, c) in value.to_string().bytes().enumerate() {
            let glyph = DIGITS[usize::from(c - b'0')];
            for row in 0..5 {
                let bits = (glyph >> (3 * (4 - row))) & 0o7;
                for col in 0..3 {
                    if bits & (1 << (2 - col)) != 0 {
                        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                            self.put(x + k as i64 * 8 + col * 2 + dx, y + row * 2 + dy, colour);
                        }
                    }
                }
            }
        }
    }
}

/// Writes the plot to `path`.
pub fn write_plot(data: &RecordingData, path: &Path) -> Result<(), RenderError> {
    let keypoints = data.keypoint_hand();
    let robot = data.robot_hand();
    let end = keypoints
        .last()
        .map_or(0.0, |k| k.0)
        .max(robot.last().map_or(0.0, |r| r.0))
        .max(1.0);
    let width = ((end * PX_PER_S) as usize + 2 * MARGIN).clamp(400, 20_000);
    let x_of = |t: f64| MARGIN as f64 + t * PX_PER_S;
    let mut canvas = Canvas::new(width);
    for beat in data.beats.iter().flatten() {
        let x = x_of(*beat);
        canvas.line((x, 8.0), (x, (HEIGHT - 30) as f64), [190, 190, 190]);
    }
    let band_height = (HEIGHT - 40 - 3 * MARGIN) as f64 / 2.0;
    for (band, series, colour, rate) in [
        (0, &keypoints, [31, 78, 156], 30.0),
        (1, &robot, [45, 106, 79], 100.0),
    ] {
        if series.len() < 2 {
            continue;
        }
        let (lo, hi) = series
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| {
                (lo.min(s.1), hi.max(s.1))
            });
        let top = MARGIN as f64 + f64::from(band) * (band_height + MARGIN as f64);
        let y_of = |v: f64| top + (v - lo) / (hi - lo).max(1e-9) * band_height;
        for w in series.windows(2) {
            canvas.line(
                (x_of(w[0].0), y_of(w[0].1)),
                (x_of(w[1].0), y_of(w[1].1)),
                colour,
            );
        }
        let grid = uniform(series, rate);
        for ictus in ictus_times_in(&grid, rate) {
            let k = ((ictus * rate).round() as usize).min(grid.len().saturating_sub(1));
            canvas.dot((x_of(ictus), y_of(grid[k])), [192, 57, 43]);
        }
    }
    let axis = (HEIGHT - 28) as f64;
    canvas.line((x_of(0.0), axis), (x_of(end), axis), [60, 60, 60]);
    let mut second = 0;
    while second as f64 <= end {
        let x = x_of(second as f64);
        canvas.line((x, axis - 4.0), (x, axis + 4.0), [60, 60, 60]);
        if second % 5 == 0 {
            canvas.number(x as i64 - 3, axis as i64 + 8, second, [60, 60, 60]);
        }
        second += 1;
    }
    let file = std::fs::File::create(path).map_err(|source| RenderError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut encoder = png::Encoder::new(BufWriter::new(file), width as u32, HEIGHT as u32);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let io = |e: png::EncodingError| RenderError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other(e.to_string()),
    };
    let mut writer = encoder.write_header().map_err(io)?;
    writer.write_image_data(&canvas.rgb).map_err(io)?;
    writer.finish().map_err(io)
}
