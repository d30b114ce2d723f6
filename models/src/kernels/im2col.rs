//! A convolution's three training passes as matrix products over an im2col, shared by the
//! kernels whose convolutions differ only in which input value each tap reads
//! ([`ReflectConv3x3`](super::reflect_conv3x3::ReflectConv3x3),
//! [`DilatedConv1d`](super::dilated_conv1d::DilatedConv1d)).
//!
//! Per tile of output positions: the forward pass is `W · col`, the input's gradient scatters
//! `Wᵀ · dY` back through the same map (the exact adjoint, so an input read by several taps gets
//! the gradient of each), and the weights' gradient is `dWᵀ = col · dYᵀ` (its long reduction over
//! the tile runs along both operands' rows: 1.2–1.4× faster on `gemm` than `dW = dY · colᵀ`, and
//! contiguous rows for the AVX-512 dot products). Samples run in parallel (rayon); each tile's
//! product on one thread ([`product`](super::product)), one product per group for a grouped
//! convolution.

use rayon::prelude::*;

use super::product::{Kernels, Strided, product, product_transposed};

/// A convolution's im2col: row `ci · taps + tap`, one column per output position, holds the
/// input value that tap reads for that position.
pub(crate) trait Im2col: Sync {
    /// Output channels.
    fn channels_out(&self) -> usize;
    /// Input values of one sample.
    fn input_plane(&self) -> usize;
    /// Output positions of one channel.
    fn positions(&self) -> usize;
    /// Rows of the im2col: input channels × taps.
    fn depth(&self) -> usize;
    /// Groups: group `g`'s outputs read only its own input channels, so its products take the
    /// rows `g · depth / groups ..` of the im2col and its weights `(C_out / groups,
    /// depth / groups)` (a grouped convolution's own layout).
    fn groups(&self) -> usize {
        1
    }
    /// `(first position, positions)` of each tile, in order, covering every output position.
    fn tiles(&self) -> Vec<(usize, usize)>;
    /// One sample's im2col for the tile's positions, `depth × count`.
    fn im2col(&self, x: &[f32], first: usize, count: usize, col: &mut [f32]);
    /// Its adjoint: each column value added to the input place it was read from.
    fn col2im_add(&self, col: &[f32], first: usize, count: usize, dx: &mut [f32]);

    /// Values of one sample's output.
    fn output_plane(&self) -> usize {
        self.channels_out() * self.positions()
    }

    /// The largest tile.
    fn largest_tile(&self) -> usize {
        self.tiles().iter().map(|t| t.1).max().unwrap_or(0)
    }
}

thread_local! {
    /// Each thread's im2col buffer, kept between calls: every pass writes the part it reads
    /// before reading it, so zeroing a fresh buffer per sample (≈ 4 % of a GAN step's time in
    /// a profile) bought nothing.
    static SCRATCH: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Runs `f` on this thread's scratch buffer of at least `len` values (whatever they hold).
fn with_scratch<R>(len: usize, f: impl FnOnce(&mut [f32]) -> R) -> R {
    SCRATCH.with(|scratch| match scratch.try_borrow_mut() {
        Ok(mut buffer) => {
            if buffer.len() < len {
                buffer.resize(len, 0.0);
            }
            f(&mut buffer[..len])
        }
        // Only a nested call from within `f` finds it taken: that one gets a buffer of its own.
        Err(_) => f(&mut vec![0.0; len]),
    })
}

/// One group's share of a convolution: its output channels and its im2col rows.
struct Group {
    outputs: usize,
    depth_g: usize,
}

impl Group {
    /// The caller has checked that the groups divide the channels.
    fn of<C: Im2col>(c: &C) -> Self {
        let groups = c.groups().max(1);
        Self {
            outputs: c.channels_out() / groups,
            depth_g: c.depth() / groups,
        }
    }
}

/// `y = W · col + bias` for every sample. The caller has checked every length.
pub(crate) fn forward<C: Im2col>(
    c: &C,
    x: &[f32],
    weight: &[f32],
    bias: Option<&[f32]>,
    y: &mut [f32],
) {
    let (depth, positions) = (c.depth(), c.positions());
    let kernels = Kernels::chosen();
    let Group { outputs, depth_g } = Group::of(c);
    x.par_chunks(c.input_plane())
        .zip(y.par_chunks_mut(c.output_plane()))
        .for_each(|(x, y)| {
            with_scratch(depth * c.largest_tile(), |col| {
                for (first, count) in c.tiles() {
                    c.im2col(x, first, count, &mut col[..depth * count]);
                    for g in 0..c.groups() {
                        // Group g's weights `(outputs, depth_g)` times its rows of `col`
                        // `(depth_g, count)` into its rows of `y`, columns first .. first + count.
                        product(
                            kernels,
                            (outputs, count, depth_g),
                            Strided {
                                data: &weight[g * outputs * depth_g..],
                                row: depth_g,
                                col: 1,
                            },
                            &col[g * depth_g * count..],
                            count,
                            &mut y[g * outputs * positions + first..],
                            positions,
                        );
                    }
                }
            });
            if let Some(bias) = bias {
                for (row, b) in y.chunks_mut(positions).zip(bias) {
                    row.iter_mut().for_each(|v| *v += b);
                }
            }
        });
}

/// The input's gradient: `Wᵀ · dY` scattered back through the im2col. The caller has checked
/// every length.
pub(crate) fn backward_input<C: Im2col>(c: &C, weight: &[f32], dy: &[f32], dx: &mut [f32]) {
    let (depth, positions) = (c.depth(), c.positions());
    let kernels = Kernels::chosen();
    let Group { outputs, depth_g } = Group::of(c);
    dy.par_chunks(c.output_plane())
        .zip(dx.par_chunks_mut(c.input_plane()))
        .for_each(|(dy, dx)| {
            dx.fill(0.0);
            with_scratch(depth * c.largest_tile(), |col| {
                for (first, count) in c.tiles() {
                    for g in 0..c.groups() {
                        // Group g's weights read transposed `(depth_g, outputs)` times its rows of
                        // `dy`, columns first .. first + count, into its rows of `col`.
                        product(
                            kernels,
                            (depth_g, count, outputs),
                            Strided {
                                data: &weight[g * outputs * depth_g..],
                                row: 1,
                                col: depth_g,
                            },
                            &dy[g * outputs * positions + first..],
                            positions,
                            &mut col[g * depth_g * count..],
                            count,
                        );
                    }
                    c.col2im_add(&col[..depth * count], first, count, dx);
                }
            });
        });
}

/// The weights' gradient `(C_out, depth / groups)` and the bias's `(C_out)`, summed over the
/// batch; the
/// bias's in f64 (a bias that a batch norm follows has a gradient of ~0: tens of thousands of
/// values that cancel, which an f32 sum leaves at ~1e-6). The caller has checked every length.
pub(crate) fn backward_weight<C: Im2col>(
    c: &C,
    x: &[f32],
    dy: &[f32],
    dweight: &mut [f32],
    dbias: Option<&mut [f32]>,
) {
    let (depth, positions) = (c.depth(), c.positions());
    let kernels = Kernels::chosen();
    let Group { outputs, depth_g } = Group::of(c);
    let per_sample = x
        .par_chunks(c.input_plane())
        .zip(dy.par_chunks(c.output_plane()))
        .map(|(x, dy)| {
            let mut dw = vec![0.0; c.channels_out() * depth_g];
            with_scratch(depth * c.largest_tile(), |col| {
                for (i, (first, count)) in c.tiles().into_iter().enumerate() {
                    c.im2col(x, first, count, &mut col[..depth * count]);
                    for g in 0..c.groups() {
                        // Group g's weight gradient `(outputs, depth_g)`, written transposed: its
                        // rows of `col` dotted with its rows of `dy` (columns first .. first + count).
                        product_transposed(
                            kernels,
                            (depth_g, outputs, count),
                            &col[g * depth_g * count..],
                            count,
                            &dy[g * outputs * positions + first..],
                            positions,
                            &mut dw[g * outputs * depth_g..],
                            (1, depth_g),
                            i > 0,
                        );
                    }
                }
            });
            let db: Vec<f64> = dy
                .chunks(positions)
                .map(|row| row.iter().map(|&v| f64::from(v)).sum())
                .collect();
            (dw, db)
        })
        .collect::<Vec<_>>();
    dweight.fill(0.0);
    let mut bias_sum = vec![0.0f64; c.channels_out()];
    for (dw, db) in per_sample {
        dweight.iter_mut().zip(&dw).for_each(|(a, b)| *a += b);
        bias_sum.iter_mut().zip(&db).for_each(|(a, b)| *a += b);
    }
    if let Some(dbias) = dbias {
        dbias
            .iter_mut()
            .zip(&bias_sum)
            .for_each(|(d, s)| *d = *s as f32);
    }
}
