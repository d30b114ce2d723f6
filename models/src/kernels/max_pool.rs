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
        if height == 0 || width == 0 {
            return Err(format!("an empty {height}×{width} plane"));
        }
        if input.len() != planes * height * width || output.len() != planes * out_h * out_w {
            return Err(format!(
                "buffers of {} and {} values for {planes} planes {height}×{width} → {out_h}×{out_w}",
                input.len(),
                output.len()
            ));
        }
        // The window's rows maxed together at full width (contiguous, read-only input), then
        // that row pooled along the width: a time-striding pool pools only the rows it keeps.
        let mut rows_max = vec![0.0; width];
        let padded_width = self.pad_before[1] + width + self.pad_after[1];
        let (mut a, mut b) = (vec![0.0; padded_width], vec![0.0; padded_width]);
        for (plane, out) in input
            .chunks_exact(height * width)
            .zip(output.chunks_exact_mut(out_h * out_w))
        {
            for (i, out_row) in out.chunks_exact_mut(out_w).enumerate() {
                let (first, last) = self.window(0, i, height);
                rows_max.copy_from_slice(&plane[first * width..][..width]);
                for row in plane[(first + 1) * width..last * width].chunks_exact(width) {
                    for (m, &x) in rows_max.iter_mut().zip(row) {
                        *m = max(*m, x);
                    }
                }
                self.pool_row(&rows_max, &mut a, &mut b, out_row);
            }
        }
        Ok(())
    }

    /// Pools one row along the width. The row is laid between −∞ pads in `a`; passes of
    /// `b[x] = max(a[x], a[x + d])` (from one buffer into the other, so each is contiguous and
    /// vectorises) widen what each position covers from 1 to `k` values in about log₂ k
    /// passes; the outputs are then every `s`-th position. `a` and `b` are the padded width.
    fn pool_row<'a>(
        &self,
        row: &[f32],
        mut a: &'a mut [f32],
        mut b: &'a mut [f32],
        out: &mut [f32],
    ) {
        let (k, s, before) = (self.kernel[1], self.stride[1], self.pad_before[1]);
        let (pad, rest) = a.split_at_mut(before);
        pad.fill(f32::NEG_INFINITY);
        let (values, pad) = rest.split_at_mut(row.len());
        values.copy_from_slice(row);
        pad.fill(f32::NEG_INFINITY);
        let (mut len, mut covered) = (a.len(), 1);
        while covered < k {
            let d = covered.min(k - covered);
            for ((m, &x), &y) in b[..len - d].iter_mut().zip(&a[..len - d]).zip(&a[d..len]) {
                *m = max(x, y);
            }
            std::mem::swap(&mut a, &mut b);
            len -= d;
            covered += d;
        }
        for (o, &m) in out.iter_mut().zip(a.iter().step_by(s)) {
            *o = m;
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

/// `x` if it is larger than `m`, else `m`: NaN never replaces a maximum, as in tract's pool.
#[inline(always)]
fn max(m: f32, x: f32) -> f32 {
    if x > m { x } else { m }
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
