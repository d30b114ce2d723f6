//! The music encoder's 2-D and the critic's 1-D max pools for training: the maximum of each window and where it is,
//! and the gradient sent back to that place, on channels-first `(N, C, T, F)` batches with the
//! windows' zero-free padding (padded places never win).
//!
//! The window's maximum is found in two passes, along the bins and then along the frames (the
//! window is a product of the two ranges), so each value is compared `k_T + k_F` times instead of
//! `k_T · k_F` (one pass, along the frames, where the window is one bin wide: the critic's 1-D
//! pools). The place kept is the window's first maximum in row-major order — the earliest
//! frame holding the maximum, and in it the first bin — as burn's and PyTorch's pools keep it,
//! so ties send the gradient where theirs do. A NaN never wins.

use rayon::prelude::*;

/// The shape of one pool: `(N·C)` planes of `T × F` → `T' × F'`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ArgmaxPool2d {
    /// Planes `N · C`.
    pub planes: usize,
    /// Frames `T` and bins `F` of the input.
    pub size: [usize; 2],
    /// Window `[k_T, k_F]`.
    pub kernel: [usize; 2],
    /// Step `[s_T, s_F]`.
    pub stride: [usize; 2],
    /// Padding on both sides `[p_T, p_F]`, at most half the window.
    pub padding: [usize; 2],
}

/// A pool the kernel does not take, or a buffer of the wrong length.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PoolShapeError {
    /// A zero window or step, padding beyond half the window, or an input shorter than it.
    #[error("pool {0:?} does not fit its input")]
    Pool(ArgmaxPool2d),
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

impl ArgmaxPool2d {
    /// Output frames and bins `[T', F']`: `(n + 2p − k) / s + 1` on each axis (meaningless, but
    /// no overflow, for a pool that does not [`fit`](Self::fits)).
    pub fn output_size(&self) -> [usize; 2] {
        [0, 1].map(|a| {
            (self.size[a] + 2 * self.padding[a]).saturating_sub(self.kernel[a])
                / self.stride[a].max(1)
                + 1
        })
    }

    /// Values of the input.
    pub fn input_len(&self) -> usize {
        self.planes * self.size[0] * self.size[1]
    }

    /// Values of the output.
    pub fn output_len(&self) -> usize {
        let [t, f] = self.output_size();
        self.planes * t * f
    }

    /// Whether the kernel takes this pool: a window and step of at least one, padding at most
    /// half the window, and an input (padded) at least a window long on each axis.
    pub fn fits(&self) -> bool {
        (0..2).all(|a| {
            self.kernel[a] > 0
                && self.stride[a] > 0
                && 2 * self.padding[a] <= self.kernel[a]
                && self.size[a] + 2 * self.padding[a] >= self.kernel[a]
        })
    }

    fn check(&self, buffers: &[(&'static str, usize, usize)]) -> Result<(), PoolShapeError> {
        if !self.fits() {
            return Err(PoolShapeError::Pool(*self));
        }
        for &(what, len, expected) in buffers {
            if len != expected {
                return Err(PoolShapeError::Length {
                    what,
                    len,
                    expected,
                });
            }
        }
        Ok(())
    }

    /// The input places `lo..hi` of output place `o`'s window along axis `a`.
    fn window(&self, a: usize, o: usize) -> std::ops::Range<usize> {
        let start = (o * self.stride[a]) as isize - self.padding[a] as isize;
        let lo = start.max(0) as usize;
        let hi = ((start + self.kernel[a] as isize).max(0) as usize).min(self.size[a]);
        lo..hi
    }

    /// Each window's maximum into `y` and its place in the plane (`t · F + f`) into `argmax`.
    pub fn forward(
        &self,
        x: &[f32],
        y: &mut [f32],
        argmax: &mut [u32],
    ) -> Result<(), PoolShapeError> {
        self.check(&[
            ("input", x.len(), self.input_len()),
            ("output", y.len(), self.output_len()),
            ("places", argmax.len(), self.output_len()),
        ])?;
        let [t_n, f_n] = self.size;
        let [to_n, fo_n] = self.output_size();
        x.par_chunks(t_n * f_n)
            .zip(y.par_chunks_mut(to_n * fo_n))
            .zip(argmax.par_chunks_mut(to_n * fo_n))
            .for_each(|((x, y), argmax)| {
                // A window one bin wide needs no pass along the bins (the critic's 1-D pools).
                if self.kernel[1] == 1 && self.stride[1] == 1 && self.padding[1] == 0 {
                    self.along_frames(x, None, y, argmax);
                    return;
                }
                // Pass 1, along the bins: each frame's maximum per output bin, and its bin.
                let mut row_max = vec![f32::NEG_INFINITY; t_n * fo_n];
                let mut row_arg = vec![0u32; t_n * fo_n];
                for t in 0..t_n {
                    let row = &x[t * f_n..][..f_n];
                    for fo in 0..fo_n {
                        let window = self.window(1, fo);
                        let (mut best, mut at) = (f32::NEG_INFINITY, window.start);
                        for f in window {
                            if row[f] > best {
                                (best, at) = (row[f], f);
                            }
                        }
                        row_max[t * fo_n + fo] = best;
                        row_arg[t * fo_n + fo] = at as u32;
                    }
                }
                self.along_frames(&row_max, Some(&row_arg), y, argmax);
            });
        Ok(())
    }

    /// Pass 2, along the frames: the first frame holding each window's maximum, from one
    /// plane's per-frame maxima `(T, F')` and their bins (`None`: each output bin is its own
    /// input bin, as in a window one bin wide).
    fn along_frames(
        &self,
        maxima: &[f32],
        bins: Option<&[u32]>,
        y: &mut [f32],
        argmax: &mut [u32],
    ) {
        let f_n = self.size[1];
        let [to_n, fo_n] = self.output_size();
        for to in 0..to_n {
            let window = self.window(0, to);
            if fo_n == 1 && bins.is_none() {
                // One bin (the critic's 1-D pools): the window's values lie together.
                let (mut best, mut at) = (f32::NEG_INFINITY, window.start);
                for (t, &v) in maxima[window.clone()].iter().enumerate() {
                    if v > best {
                        (best, at) = (v, window.start + t);
                    }
                }
                y[to] = best;
                argmax[to] = at as u32;
                continue;
            }
            for fo in 0..fo_n {
                let (mut best, mut at) = (f32::NEG_INFINITY, window.start);
                for t in window.clone() {
                    let v = maxima[t * fo_n + fo];
                    if v > best {
                        (best, at) = (v, t);
                    }
                }
                y[to * fo_n + fo] = best;
                let bin = bins.map_or(fo as u32, |bins| bins[at * fo_n + fo]);
                argmax[to * fo_n + fo] = (at * f_n) as u32 + bin;
            }
        }
    }

    /// The input's gradient: each output's gradient added at its window's maximum.
    pub fn backward(
        &self,
        dy: &[f32],
        argmax: &[u32],
        dx: &mut [f32],
    ) -> Result<(), PoolShapeError> {
        self.check(&[
            ("output gradient", dy.len(), self.output_len()),
            ("places", argmax.len(), self.output_len()),
            ("input gradient", dx.len(), self.input_len()),
        ])?;
        let plane_in = self.size[0] * self.size[1];
        let plane_out = self.output_len() / self.planes.max(1);
        dx.par_chunks_mut(plane_in)
            .zip(dy.par_chunks(plane_out))
            .zip(argmax.par_chunks(plane_out))
            .for_each(|((dx, dy), argmax)| {
                dx.fill(0.0);
                for (g, &at) in dy.iter().zip(argmax) {
                    // In range: `forward` wrote every place from a window inside the plane.
                    if let Some(d) = dx.get_mut(at as usize) {
                        *d += g;
                    }
                }
            });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition: the first maximum of each window in row-major order.
    fn naive(p: &ArgmaxPool2d, x: &[f32]) -> (Vec<f32>, Vec<u32>) {
        let [t_n, f_n] = p.size;
        let [to_n, fo_n] = p.output_size();
        let (mut y, mut arg) = (Vec::new(), Vec::new());
        for plane in 0..p.planes {
            for to in 0..to_n {
                for fo in 0..fo_n {
                    let (mut best, mut at) = (f32::NEG_INFINITY, 0);
                    for dt in 0..p.kernel[0] {
                        for df in 0..p.kernel[1] {
                            let t = (to * p.stride[0] + dt) as isize - p.padding[0] as isize;
                            let f = (fo * p.stride[1] + df) as isize - p.padding[1] as isize;
                            if t < 0 || f < 0 || t as usize >= t_n || f as usize >= f_n {
                                continue;
                            }
                            let i = t as usize * f_n + f as usize;
                            if x[plane * t_n * f_n + i] > best {
                                (best, at) = (x[plane * t_n * f_n + i], i as u32);
                            }
                        }
                    }
                    y.push(best);
                    arg.push(at);
                }
            }
        }
        (y, arg)
    }

    #[test]
    fn maxima_and_places_are_the_windows_first_maxima() {
        // The encoder's three pools, the critic's 1-D ones (a window one bin wide) and values
        // with many ties (a ReLU's zeros, small integers).
        for (kernel, stride, padding) in [
            ([5, 5], [1, 2], [2, 2]),
            ([5, 5], [3, 2], [2, 2]),
            ([3, 3], [1, 2], [1, 1]),
            ([5, 1], [3, 1], [0, 0]),
            ([5, 1], [2, 1], [2, 0]),
        ] {
            let p = ArgmaxPool2d {
                planes: 3,
                size: [23, 16],
                kernel,
                stride,
                padding,
            };
            let x: Vec<f32> = (0..p.input_len())
                .map(|i| ((i * 7919) % 11) as f32 - 5.0)
                .map(|v| v.max(0.0))
                .collect();
            let (mut y, mut arg) = (vec![0.0; p.output_len()], vec![0; p.output_len()]);
            p.forward(&x, &mut y, &mut arg).unwrap();
            let (want_y, want_arg) = naive(&p, &x);
            assert_eq!(y, want_y, "{kernel:?} {stride:?}");
            assert_eq!(arg, want_arg, "{kernel:?} {stride:?}");
            let dy: Vec<f32> = (0..p.output_len()).map(|i| i as f32).collect();
            let mut dx = vec![f32::NAN; p.input_len()];
            p.backward(&dy, &arg, &mut dx).unwrap();
            let plane = p.size[0] * p.size[1];
            let mut want = vec![0.0; p.input_len()];
            for (o, &at) in want_arg.iter().enumerate() {
                want[o / (p.output_len() / p.planes) * plane + at as usize] += dy[o];
            }
            assert_eq!(dx, want);
        }
    }

    #[test]
    fn pools_that_do_not_fit_are_refused() {
        let p = ArgmaxPool2d {
            planes: 1,
            size: [4, 4],
            kernel: [5, 5],
            stride: [1, 1],
            padding: [0, 0],
        };
        assert!(matches!(
            p.forward(&[0.0; 16], &mut [], &mut []),
            Err(PoolShapeError::Pool(_))
        ));
        let p = ArgmaxPool2d {
            padding: [3, 3],
            ..p
        };
        assert!(matches!(
            p.forward(&[0.0; 16], &mut [], &mut []),
            Err(PoolShapeError::Pool(_))
        ));
    }
}
