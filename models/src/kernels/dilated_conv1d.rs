//! The 1-D convolution for training (the pose decoder's dilated one, the critic's, the beat
//! network's and the motion encoder's frame-wise ones), with zero padding: the forward pass and
//! both backward passes on channels-first `(N, C, L)` batches, each one matrix product per tile
//! of positions ([`im2col`](super::im2col)) over an im2col of the dilated taps. The padding's
//! zeros are written into the im2col, never into a padded copy of the input.

use super::im2col::{self, Im2col};

/// Output positions of one tile.
const TILE_POSITIONS: usize = 4096;

/// One convolution: `(N, C_in, L)` zero-padded by `padding` → `(N, C_out, L + before + after −
/// (K − 1)·d)`, weights `(C_out, C_in / G, K)`, stride 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DilatedConv1d {
    /// Samples `N`.
    pub batch: usize,
    /// Input channels `C_in`.
    pub channels_in: usize,
    /// Output channels `C_out`.
    pub channels_out: usize,
    /// Input positions `L`.
    pub length: usize,
    /// Taps `K`.
    pub kernel: usize,
    /// Spacing of the taps `d`.
    pub dilation: usize,
    /// Groups `G` (1: an ordinary convolution): output channel `o` reads input channels
    /// `g · C_in / G ..` of its group `g = o / (C_out / G)` only.
    pub groups: usize,
    /// Zero positions before and after the input.
    pub padding: [usize; 2],
}

/// A convolution longer than its input, or a buffer of the wrong length.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Conv1dShapeError {
    /// The taps reach beyond the input, or there are none.
    #[error("{kernel} taps {dilation} apart do not fit {length} positions")]
    TooShort {
        /// Input positions.
        length: usize,
        /// Taps.
        kernel: usize,
        /// Their spacing.
        dilation: usize,
    },
    /// The groups do not divide the channels.
    #[error("{groups} groups do not divide {channels_in} → {channels_out} channels")]
    Groups {
        /// Groups.
        groups: usize,
        /// Input channels.
        channels_in: usize,
        /// Output channels.
        channels_out: usize,
    },
    /// A buffer of the wrong length.
    #[error("{what} holds {len} values where {expected} are needed")]
    Length {
        /// Which buffer.
        what: &'static str,
        /// Its length.
        len: usize,
        /// The length the shape needs.
        expected: usize,
    },
}

impl DilatedConv1d {
    /// Output positions `L + before + after − (K − 1)·d` (0 for a convolution that does not
    /// fit).
    pub fn output_length(&self) -> usize {
        self.padded_length().saturating_sub(self.reach())
    }

    /// `L + before + after`.
    fn padded_length(&self) -> usize {
        self.length + self.padding[0] + self.padding[1]
    }

    /// `(K − 1)·d`.
    fn reach(&self) -> usize {
        self.kernel.saturating_sub(1) * self.dilation
    }

    /// Values of the input.
    pub fn input_len(&self) -> usize {
        self.batch * self.channels_in * self.length
    }

    /// Values of the output.
    pub fn output_len(&self) -> usize {
        self.batch * self.channels_out * self.output_length()
    }

    /// Values of the weights.
    pub fn weight_len(&self) -> usize {
        self.channels_out * (self.channels_in / self.groups.max(1)) * self.kernel
    }

    /// Whether the groups divide both channel counts.
    fn grouped(&self) -> bool {
        self.groups > 0
            && self.channels_in.is_multiple_of(self.groups)
            && self.channels_out.is_multiple_of(self.groups)
    }

    /// Whether it fits: at least one tap, spaced at least 1 apart, within the padded input,
    /// and groups that divide the channels.
    pub fn fits(&self) -> bool {
        self.kernel > 0
            && self.dilation > 0
            && self.reach() < self.padded_length()
            && self.grouped()
    }

    fn check(&self, buffers: &[(&'static str, usize, usize)]) -> Result<(), Conv1dShapeError> {
        if !self.grouped() {
            return Err(Conv1dShapeError::Groups {
                groups: self.groups,
                channels_in: self.channels_in,
                channels_out: self.channels_out,
            });
        }
        if !self.fits() {
            return Err(Conv1dShapeError::TooShort {
                length: self.length,
                kernel: self.kernel,
                dilation: self.dilation,
            });
        }
        for &(what, len, expected) in buffers {
            if len != expected {
                return Err(Conv1dShapeError::Length {
                    what,
                    len,
                    expected,
                });
            }
        }
        Ok(())
    }

    /// `y = conv(x, w) + bias`.
    pub fn forward(
        &self,
        x: &[f32],
        weight: &[f32],
        bias: Option<&[f32]>,
        y: &mut [f32],
    ) -> Result<(), Conv1dShapeError> {
        self.check(&[
            ("input", x.len(), self.input_len()),
            ("weights", weight.len(), self.weight_len()),
            ("output", y.len(), self.output_len()),
        ])?;
        if let Some(bias) = bias {
            self.check(&[("bias", bias.len(), self.channels_out)])?;
        }
        im2col::forward(self, x, weight, bias, y);
        Ok(())
    }

    /// The input's gradient.
    pub fn backward_input(
        &self,
        weight: &[f32],
        dy: &[f32],
        dx: &mut [f32],
    ) -> Result<(), Conv1dShapeError> {
        self.check(&[
            ("weights", weight.len(), self.weight_len()),
            ("output gradient", dy.len(), self.output_len()),
            ("input gradient", dx.len(), self.input_len()),
        ])?;
        im2col::backward_input(self, weight, dy, dx);
        Ok(())
    }

    /// The weights' gradient `(C_out, C_in / G, K)` and the bias's `(C_out)`, summed over the
    /// batch.
    pub fn backward_weight(
        &self,
        x: &[f32],
        dy: &[f32],
        dweight: &mut [f32],
        dbias: &mut [f32],
    ) -> Result<(), Conv1dShapeError> {
        self.check(&[
            ("input", x.len(), self.input_len()),
            ("output gradient", dy.len(), self.output_len()),
            ("weight gradient", dweight.len(), self.weight_len()),
            ("bias gradient", dbias.len(), self.channels_out),
        ])?;
        im2col::backward_weight(self, x, dy, dweight, Some(dbias));
        Ok(())
    }
}

impl DilatedConv1d {
    /// For tap `k` over the tile's output positions `t0 .. t0 + p`: the columns whose input
    /// position `t + k·d − before` lies within the input (empty where none does), and the
    /// first of those input positions.
    fn inside(&self, k: usize, t0: usize, p: usize) -> (std::ops::Range<usize>, usize) {
        let (shift, before) = (k * self.dilation, self.padding[0]);
        // Output t reads input t + shift − before: inside for before − shift ≤ t < L + before − shift.
        let first = before.saturating_sub(shift).max(t0).min(t0 + p);
        let end = (self.length + before)
            .saturating_sub(shift)
            .min(t0 + p)
            .max(first);
        let from = (first + shift).saturating_sub(before).min(self.length);
        (first - t0..end - t0, from)
    }
}

impl Im2col for DilatedConv1d {
    fn channels_out(&self) -> usize {
        self.channels_out
    }

    fn input_plane(&self) -> usize {
        self.channels_in * self.length
    }

    fn positions(&self) -> usize {
        self.output_length()
    }

    fn depth(&self) -> usize {
        self.channels_in * self.kernel
    }

    fn groups(&self) -> usize {
        self.groups
    }

    fn tiles(&self) -> Vec<(usize, usize)> {
        let n = self.output_length();
        (0..n)
            .step_by(TILE_POSITIONS)
            .map(|t0| (t0, TILE_POSITIONS.min(n - t0)))
            .collect()
    }

    /// Row `ci·K + k`, column `t − t0` holds `x[ci][t + k·d − before]`, zero outside the
    /// input.
    fn im2col(&self, x: &[f32], t0: usize, p: usize, col: &mut [f32]) {
        for ci in 0..self.channels_in {
            let x = &x[ci * self.length..][..self.length];
            for k in 0..self.kernel {
                let row = &mut col[(ci * self.kernel + k) * p..][..p];
                let (inside, from) = self.inside(k, t0, p);
                row[..inside.start].fill(0.0);
                row[inside.clone()].copy_from_slice(&x[from..][..inside.len()]);
                row[inside.end..].fill(0.0);
            }
        }
    }

    fn col2im_add(&self, col: &[f32], t0: usize, p: usize, dx: &mut [f32]) {
        for ci in 0..self.channels_in {
            let dx = &mut dx[ci * self.length..][..self.length];
            for k in 0..self.kernel {
                let row = &col[(ci * self.kernel + k) * p..][..p];
                let (inside, from) = self.inside(k, t0, p);
                let dst = &mut dx[from..][..inside.len()];
                dst.iter_mut().zip(&row[inside]).for_each(|(d, s)| *d += s);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(s: &DilatedConv1d, x: &[f32], w: &[f32]) -> Vec<f64> {
        let out = s.output_length();
        let (group_in, group_out) = (s.channels_in / s.groups, s.channels_out / s.groups);
        let mut y = vec![0.0; s.output_len()];
        for n in 0..s.batch {
            for o in 0..s.channels_out {
                let first_in = o / group_out * group_in;
                for t in 0..out {
                    let mut acc = 0.0f64;
                    for i in 0..group_in {
                        let ci = first_in + i;
                        for k in 0..s.kernel {
                            // Input position t + k·d − before; the padding's zeros add nothing.
                            let Some(at) = (t + k * s.dilation).checked_sub(s.padding[0]) else {
                                continue;
                            };
                            if at >= s.length {
                                continue;
                            }
                            acc += w[(o * group_in + i) * s.kernel + k] as f64
                                * x[(n * s.channels_in + ci) * s.length + at] as f64;
                        }
                    }
                    y[(n * s.channels_out + o) * out + t] = acc;
                }
            }
        }
        y
    }

    fn values(len: usize, seed: usize) -> Vec<f32> {
        (0..len)
            .map(|i| ((i * 7919 + seed * 104_729) % 1000) as f32 / 500.0 - 1.0)
            .collect()
    }

    fn close(got: &[f32], want: &[f64], what: &str) {
        let scale = want.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            assert!(
                (*g as f64 - w).abs() <= 1e-5 * scale,
                "{what}[{i}]: {g} vs {w}"
            );
        }
    }

    #[test]
    fn forward_and_gradients_match_the_definition() {
        for (batch, ci, co, length, kernel, dilation, groups, padding) in [
            (2, 3, 4, 40, 5, 4, 1, [0, 0]),
            (1, 2, 3, 9, 5, 2, 1, [0, 0]),
            (2, 1, 2, 4200, 3, 1, 1, [0, 0]),
            // The critic's joint branch in small: two channels a group in, three out.
            (2, 6, 9, 30, 5, 1, 3, [2, 2]),
            (1, 4, 4, 12, 3, 2, 4, [0, 0]),
            // Causal (the beat network's), look-ahead only, more padding than the taps reach,
            // and a padded input shorter than the taps' reach.
            (2, 3, 2, 20, 5, 2, 1, [8, 0]),
            (1, 2, 3, 15, 3, 3, 1, [0, 6]),
            (1, 2, 2, 10, 3, 1, 1, [4, 3]),
            (1, 1, 2, 3, 5, 2, 1, [4, 4]),
            // A padded input longer than a tile.
            (1, 2, 2, 4200, 3, 13, 1, [13, 13]),
        ] {
            let s = DilatedConv1d {
                batch,
                channels_in: ci,
                channels_out: co,
                length,
                kernel,
                dilation,
                groups,
                padding,
            };
            let (x, w, dy) = (
                values(s.input_len(), 1),
                values(s.weight_len(), 2),
                values(s.output_len(), 3),
            );
            let mut y = vec![f32::NAN; s.output_len()];
            s.forward(&x, &w, None, &mut y).unwrap();
            close(&y, &naive(&s, &x, &w), "y");
            let dot = |y: &[f64]| y.iter().zip(&dy).map(|(a, b)| a * *b as f64).sum::<f64>();
            if s.input_len() <= 400 {
                let mut dx = vec![f32::NAN; s.input_len()];
                s.backward_input(&w, &dy, &mut dx).unwrap();
                let want: Vec<f64> = (0..s.input_len())
                    .map(|i| {
                        let mut unit = vec![0.0; s.input_len()];
                        unit[i] = 1.0;
                        dot(&naive(&s, &unit, &w))
                    })
                    .collect();
                close(&dx, &want, "dx");
            }
            let (mut dw, mut db) = (vec![f32::NAN; s.weight_len()], vec![f32::NAN; co]);
            s.backward_weight(&x, &dy, &mut dw, &mut db).unwrap();
            let want: Vec<f64> = (0..s.weight_len())
                .map(|i| {
                    let mut unit = vec![0.0; s.weight_len()];
                    unit[i] = 1.0;
                    dot(&naive(&s, &x, &unit))
                })
                .collect();
            close(&dw, &want, "dw");
            let out = s.output_length();
            let want_db: Vec<f64> = (0..co)
                .map(|o| {
                    (0..batch)
                        .flat_map(|n| dy[(n * co + o) * out..][..out].iter())
                        .map(|&v| v as f64)
                        .sum()
                })
                .collect();
            close(&db, &want_db, "db");
        }
    }

    #[test]
    fn taps_beyond_the_input_and_uneven_groups_are_refused() {
        let s = DilatedConv1d {
            batch: 1,
            channels_in: 1,
            channels_out: 1,
            length: 8,
            kernel: 5,
            dilation: 2,
            groups: 1,
            padding: [0, 0],
        };
        assert!(!s.fits());
        assert!(
            DilatedConv1d {
                padding: [1, 0],
                ..s
            }
            .fits()
        );
        assert!(matches!(
            s.forward(&[0.0; 8], &[0.0; 5], None, &mut []),
            Err(Conv1dShapeError::TooShort { .. })
        ));
        let uneven = DilatedConv1d {
            channels_in: 3,
            channels_out: 4,
            groups: 2,
            length: 20,
            ..s
        };
        assert!(!uneven.fits());
        assert!(matches!(
            uneven.forward(&[0.0; 60], &[0.0; 20], None, &mut [0.0; 48]),
            Err(Conv1dShapeError::Groups { .. })
        ));
    }
}
