//! Linear resizing of a frame sequence along time, as OpenCV's `cv2.resize(..., INTER_LINEAR)`
//! does it for float images: half-pixel centres, source coordinates clamped at the edges.

///
/// Row `d` of the output samples the source at `(d + 0.5) * src_rows / dst_rows - 0.5`,
/// interpolating linearly between the two nearest rows and repeating the first and last rows
/// beyond the ends. Returns an empty vector when either row count is zero.
/// The two source rows and the weight of the second for output row `d` at `scale` source rows
/// per output row, as OpenCV computes them (the position in double precision, the fraction in
/// single): `(lower, lower + 1, fraction)`, `lower` clamped at 0 (with no fraction) and, where
/// the source has a known `last` row, both rows clamped to it.
pub fn source_rows(d: usize, scale: f64, last: Option<usize>) -> (usize, usize, f32) {
    let position = ((d as f64 + 0.5) * scale - 0.5) as f32;
    let floor = position.floor();
    let (lower, fraction) = if floor < 0.0 {
        (0, 0.0)
    } else {
        (floor as usize, position - floor)
    };
    match last {
        Some(last) => (lower.min(last), (lower.min(last) + 1).min(last), fraction),
        None => (lower, lower + 1, fraction),
    }
}

/// Resizes `src`, `src_rows` rows of `cols` values each (row-major), to `dst_rows` rows.
pub fn resize_rows_linear(src: &[f32], src_rows: usize, cols: usize, dst_rows: usize) -> Vec<f32> {
    debug_assert_eq!(src.len(), src_rows * cols);
    let mut dst = vec![0.0; dst_rows * cols];
    if src_rows == 0 || cols == 0 {
        return if src_rows == 0 { Vec::new() } else { dst };
    }
    // OpenCV computes the scale in double precision and the fraction in single precision.
    let scale = 1.0 / (dst_rows as f64 / src_rows as f64);
    for (d, out) in dst.chunks_exact_mut(cols).enumerate() {
        let (lower, upper, fraction) = source_rows(d, scale, Some(src_rows - 1));
        let (a, b) = (&src[lower * cols..][..cols], &src[upper * cols..][..cols]);
        let (wa, wb) = (1.0 - fraction, fraction);
        for ((o, &x), &y) in out.iter_mut().zip(a).zip(b) {
            *o = x * wa + y * wb;
        }
    }
    dst
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_size_is_identity() {
        let src: Vec<f32> = (0..12).map(|v| v as f32).collect();
        assert_eq!(resize_rows_linear(&src, 4, 3, 4), src);
    }

    #[test]
    fn upsampling_uses_half_pixel_centres() {
        // Two rows [0] and [1] resized to four: sample points -0.25, 0.25, 0.75, 1.25.
        let out = resize_rows_linear(&[0.0, 1.0], 2, 1, 4);
        assert_eq!(out, vec![0.0, 0.25, 0.75, 1.0]);
    }

    #[test]
    fn downsampling_by_two_averages_neighbours() {
        let out = resize_rows_linear(&[0.0, 2.0, 4.0, 6.0], 4, 1, 2);
        assert_eq!(out, vec![1.0, 5.0]);
    }
}
