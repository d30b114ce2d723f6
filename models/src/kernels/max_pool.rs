//! 2-D max pooling of channels-first planes, done as a maximum over the window's rows (whole
//! rows at a time, which vectorises) followed by a maximum along each pooled row.
//!
//! The music encoder's k×k pools are exported as a 1×k pool followed by a k×1 one (see the
//! exporter); the runtime runs such a pair as one k×k pool here ([`MaxPool2d::then`]), with no
//! intermediate tensor. Padding is −∞: a window counts only the values inside the plane.

/// A max pool over `(H, W)` planes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MaxPool2d {
    /// Window `(height, width)`.
    pub kernel: [usize; 2],
    /// Step `(height, width)`.
    pub stride: [usize; 2],
    /// Padding before `(top, left)`.
    pub pad_before: [usize; 2],
    /// Padding after `(bottom, right)`.
    pub pad_after: [usize; 2],
}

impl MaxPool2d {
    /// The output size along `axis` (0: height, 1: width) of an input `size` long, if every
    /// window holds at least one value of the input.
    pub fn output_len(&self, axis: usize, size: usize) -> Option<usize> {
        let (k, s) = (self.kernel[axis], self.stride[axis]);
        let (before, after) = (self.pad_before[axis], self.pad_after[axis]);
        if k == 0 || s == 0 || before >= k || after >= k || size + before + after < k {
            return None;
        }
        Some((size + before + after - k) / s + 1)
    }

    /// Pools `planes` planes of `(height, width)` values into `output`.
    pub fn run(
        &self,
        input: &[f32],
        planes: usize,
        [height, width]: [usize; 2],
        output: &mut [f32],
    ) -> Result<(), String> {
        let (Some(out_h), Some(out_w)) = (self.output_len(0, height), self.output_len(1, width))
        else {
            return Err(format!(
                "a {:?} pool with pads {:?}/{:?} does not fit a {height}×{width} plane",
                self.kernel, self.pad_before, self.pad_after
            ));
        };
        if input.len() != planes * height * width || output.len() != planes * out_h * out_w {
            return Err(format!(
                "buffers of {} and {} values for {planes} planes {height}×{width} → {out_h}×{out_w}",
                input.len(),
                output.len()
            ));
        }
        let mut rows_max = vec![f32::NEG_INFINITY; width];
        let mut phases = Vec::new();
        for (plane, out) in input
            .chunks_exact(height * width)
            .zip(output.chunks_exact_mut(out_h * out_w))
        {
            for (i, out_row) in out.chunks_exact_mut(out_w).enumerate() {
                let (first, last) = self.window(0, i, height);
                rows_max.copy_from_slice(&plane[first * width..][..width]);
                for row in first + 1..last {
                    for (m, &x) in rows_max.iter_mut().zip(&plane[row * width..][..width]) {
                        *m = if x > *m { x } else { *m };
                    }
                }
                self.pool_row(&rows_max, &mut phases, out_row);
            }
        }
        Ok(())
    }

    /// Pools one row along the width. The padded row is split into its `s` phases (every
    /// `s`-th value from `p`), so that offset `k = q·s + p` of every window is phase `p` shifted
    /// by `q`: each offset is then one contiguous, vectorised pass. `phases` is scratch.
    fn pool_row(&self, row: &[f32], phases: &mut Vec<f32>, out: &mut [f32]) {
        let (s, k, before) = (self.stride[1], self.kernel[1], self.pad_before[1]);
        let phase_len = out.len() + (k - 1) / s;
        phases.clear();
        phases.resize(s * phase_len, f32::NEG_INFINITY);
        for (p, phase) in phases.chunks_exact_mut(phase_len).enumerate() {
            // Positions i of phase p are padded index i·s + p, row index i·s + p − before.
            let first = before.saturating_sub(p).div_ceil(s);
            let start = first * s + p - before;
            if first < phase_len && start < row.len() {
                for (slot, &v) in phase[first..]
                    .iter_mut()
                    .zip(row[start..].iter().step_by(s))
                {
                    *slot = v;
                }
            }
        }
        out.fill(f32::NEG_INFINITY);
        for offset in 0..k {
            let phase = &phases[(offset % s) * phase_len + offset / s..][..out.len()];
            for (o, &x) in out.iter_mut().zip(phase) {
                *o = if x > *o { x } else { *o };
            }
        }
    }

    /// The input indices `first..last` that output `i` along `axis` covers, clipped to the plane.
    fn window(&self, axis: usize, i: usize, size: usize) -> (usize, usize) {
        let start = (i * self.stride[axis]) as isize - self.pad_before[axis] as isize;
        let end = start + self.kernel[axis] as isize;
        (start.max(0) as usize, (end.max(0) as usize).min(size))
    }

    /// This pool followed by `next`, as one pool, where the two are the halves of a separable
    /// pool: `self` pools along the width only and `next` along the height only. The maximum
    /// over a rectangle is the maximum over its rows of the maxima along them, so the result is
    /// the same.
    pub fn then(&self, next: &MaxPool2d) -> Option<MaxPool2d> {
        let width_only = self.kernel[0] == 1
            && self.stride[0] == 1
            && self.pad_before[0] == 0
            && self.pad_after[0] == 0;
        let height_only = next.kernel[1] == 1
            && next.stride[1] == 1
            && next.pad_before[1] == 0
            && next.pad_after[1] == 0;
        (width_only && height_only).then_some(MaxPool2d {
            kernel: [next.kernel[0], self.kernel[1]],
            stride: [next.stride[0], self.stride[1]],
            pad_before: [next.pad_before[0], self.pad_before[1]],
            pad_after: [next.pad_after[0], self.pad_after[1]],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference(pool: &MaxPool2d, plane: &[f32], [h, w]: [usize; 2]) -> Vec<f32> {
        let (oh, ow) = (
            pool.output_len(0, h).unwrap(),
            pool.output_len(1, w).unwrap(),
        );
        let mut out = Vec::new();
        for i in 0..oh {
            for j in 0..ow {
                let mut m = f32::NEG_INFINITY;
                for di in 0..pool.kernel[0] {
                    for dj in 0..pool.kernel[1] {
                        let r = (i * pool.stride[0] + di) as isize - pool.pad_before[0] as isize;
                        let c = (j * pool.stride[1] + dj) as isize - pool.pad_before[1] as isize;
                        if (0..h as isize).contains(&r) && (0..w as isize).contains(&c) {
                            m = m.max(plane[r as usize * w + c as usize]);
                        }
                    }
                }
                out.push(m);
            }
        }
        out
    }

    #[test]
    fn pools_match_the_definition_and_pairs_merge_exactly() {
        let values: Vec<f32> = (0..2 * 13 * 20)
            .map(|i| ((i * 7919) % 101) as f32 - 50.0)
            .collect();
        let width_pool = MaxPool2d {
            kernel: [1, 5],
            stride: [1, 2],
            pad_before: [0, 2],
            pad_after: [0, 2],
        };
        let height_pool = MaxPool2d {
            kernel: [5, 1],
            stride: [3, 1],
            pad_before: [2, 0],
            pad_after: [0, 0],
        };
        let merged = width_pool.then(&height_pool).expect("separable pair");
        assert_eq!(height_pool.then(&width_pool), None);
        for pool in [width_pool, height_pool, merged] {
            let (oh, ow) = (
                pool.output_len(0, 13).unwrap(),
                pool.output_len(1, 20).unwrap(),
            );
            let mut out = vec![0.0; 2 * oh * ow];
            pool.run(&values, 2, [13, 20], &mut out).expect("runs");
            for (plane, got) in values.chunks(13 * 20).zip(out.chunks(oh * ow)) {
                assert_eq!(got, reference(&pool, plane, [13, 20]), "{pool:?}");
            }
        }
        // The pair, one after the other, gives exactly the merged pool.
        let (h1, w1) = (13, width_pool.output_len(1, 20).unwrap());
        let mut first = vec![0.0; 2 * h1 * w1];
        width_pool.run(&values, 2, [13, 20], &mut first).unwrap();
        let h2 = height_pool.output_len(0, h1).unwrap();
        let mut second = vec![0.0; 2 * h2 * w1];
        height_pool.run(&first, 2, [h1, w1], &mut second).unwrap();
        let mut direct = vec![0.0; second.len()];
        merged.run(&values, 2, [13, 20], &mut direct).unwrap();
        assert_eq!(second, direct);
    }

    #[test]
    fn windows_that_miss_the_plane_and_wrong_buffers_are_refused() {
        let pool = MaxPool2d {
            kernel: [3, 3],
            stride: [1, 1],
            pad_before: [3, 0],
            pad_after: [0, 0],
        };
        assert_eq!(pool.output_len(0, 10), None);
        let mut out = vec![0.0; 4];
        assert!(pool.run(&[0.0; 16], 1, [4, 4], &mut out).is_err());
        let fine = MaxPool2d {
            pad_before: [1, 1],
            ..pool
        };
        assert!(fine.run(&[0.0; 15], 1, [4, 4], &mut [0.0; 16]).is_err());
    }
}
