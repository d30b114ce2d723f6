//! The music encoder frozen, as the GAN stage runs it on every batch: its batch norms folded
//! into the convolutions (their running statistics, as burn's inference reads them), each
//! residual layer one pass of the runtime's direct 3×3 kernel ([`ResidualConv3x3`]), the pools
//! the runtime's max pool. The same arithmetic as [`MusicEncoder::forward`] on a module that is
//! not training, up to f32 summation order, in about half its time: half of a `train-gan` step
//! was this encoding of the batch's music.

use burn::nn::PaddingConfig2d;
use burn::nn::pool::MaxPool2d as BurnMaxPool2d;
use rayon::prelude::*;

use super::music_encoder::{ConvResLayer, FLAT_FEATURES, MusicEncoder};
use crate::contract::N_MELS;
use crate::kernels::max_pool::MaxPool2d;
use crate::kernels::residual_conv::{ResidualConv3x3, Skip, Unsupported};
use crate::onnx_graph::{ExportError, FoldedConv};

/// Channels of the music codes.
const CODE_CHANNELS: usize = 64;

/// Why the frozen encoder cannot be built or run.
#[derive(Debug, thiserror::Error)]
pub enum FrozenEncoderError {
    /// The CPU lacks the kernel, or a layer does not fit it.
    #[error("the direct 3×3 kernel cannot run the music encoder: {0}")]
    Unsupported(#[from] Unsupported),
    /// A weight could not be read from burn.
    #[error(transparent)]
    Weights(#[from] ExportError),
    /// A pool the kernel does not run (asymmetric padding, dilation, ceil mode).
    #[error("music encoder pool {0}: {1}")]
    Pool(usize, String),
    /// The input does not fit.
    #[error("{0}")]
    Input(String),
}

/// One group of residual layers and the pool after it.
#[derive(Debug, Clone)]
struct Group {
    layers: Vec<ResidualConv3x3>,
    pool: MaxPool2d,
}

/// The frozen music encoder, packed for the kernels.
#[derive(Debug, Clone)]
pub struct FrozenMusicEncoder {
    groups: Vec<Group>,
    /// `(64, 512)` row-major, the projection's batch norm folded in.
    projection: Vec<f32>,
    /// `(64)`.
    projection_bias: Vec<f32>,
}

impl FrozenMusicEncoder {
    /// Packs `encoder`'s weights as they are now (later training of `encoder` does not reach
    /// the copy). Fails where the CPU has neither AVX-512F nor AVX2 (burn's forward is then
    /// the way) or the encoder's shape is not the paper's.
    pub fn new(encoder: &MusicEncoder) -> Result<Self, FrozenEncoderError> {
        let mut width = N_MELS;
        let mut groups = Vec::new();
        for (g, (group, pool)) in [&encoder.conv1, &encoder.conv2, &encoder.conv3]
            .into_iter()
            .zip(&encoder.pools)
            .enumerate()
        {
            let layers = group
                .iter()
                .enumerate()
                .map(|(i, layer)| pack(layer, width, &format!("music_encoder.conv{}.{i}", g + 1)))
                .collect::<Result<Vec<_>, _>>()?;
            let pool = kernel_pool(pool).map_err(|why| FrozenEncoderError::Pool(g, why))?;
            width = pool
                .output_len(1, width)
                .ok_or_else(|| FrozenEncoderError::Pool(g, format!("{width} bins")))?;
            groups.push(Group { layers, pool });
        }
        let projection = FoldedConv::conv1d(
            "music_encoder.projection",
            &encoder.projection.conv,
            Some(&encoder.projection.bn),
        )?;
        let expected = CODE_CHANNELS * FLAT_FEATURES;
        if projection.weight.values.len() != expected {
            return Err(FrozenEncoderError::Input(format!(
                "projection of {} weights, expected {expected}",
                projection.weight.values.len()
            )));
        }
        Ok(Self {
            groups,
            projection: projection.weight.values,
            projection_bias: projection.bias,
        })
    }

    /// Music codes of `items` windows of `frames` 90 Hz mel frames, `(N, T, 128)` row-major →
    /// `(N, T30, 64)` row-major (`T30` as the encoder's time pool gives), the windows in
    /// parallel.
    pub fn encode(
        &self,
        mel: &[f32],
        items: usize,
        frames: usize,
    ) -> Result<(Vec<f32>, usize), FrozenEncoderError> {
        if mel.len() != items * frames * N_MELS || frames < 2 {
            return Err(FrozenEncoderError::Input(format!(
                "{} values for {items} windows of {frames} frames × {N_MELS} bands (at least 2 \
                 frames)",
                mel.len()
            )));
        }
        let out_frames = self.frames_out(frames)?;
        let per_item = out_frames * CODE_CHANNELS;
        let mut codes = vec![0.0; items * per_item];
        codes
            .par_chunks_mut(per_item)
            .zip(mel.par_chunks(frames * N_MELS))
            .try_for_each(|(out, window)| self.encode_one(window, frames, out))?;
        Ok((codes, out_frames))
    }

    /// The frames after the pools for `frames` input frames.
    fn frames_out(&self, frames: usize) -> Result<usize, FrozenEncoderError> {
        let mut t = frames;
        for (g, group) in self.groups.iter().enumerate() {
            if t < 2 {
                return Err(FrozenEncoderError::Input(format!(
                    "{frames} frames leave {t} before group {g}: reflect padding needs 2"
                )));
            }
            t = group
                .pool
                .output_len(0, t)
                .ok_or_else(|| FrozenEncoderError::Input(format!("{frames} frames")))?;
        }
        Ok(t)
    }

    /// One window `(T, 128)` → `(T30, 64)`.
    fn encode_one(
        &self,
        window: &[f32],
        frames: usize,
        out: &mut [f32],
    ) -> Result<(), FrozenEncoderError> {
        // Channels first: one channel of (T, 128), as the mel window already is.
        let (mut h, mut t, mut width) = (window.to_vec(), frames, N_MELS);
        let mut next = Vec::new();
        for group in &self.groups {
            for layer in &group.layers {
                next.resize(layer.channels_out() * t * width, 0.0);
                layer
                    .run(&h, t, &mut next)
                    .map_err(FrozenEncoderError::Input)?;
                std::mem::swap(&mut h, &mut next);
            }
            let channels = h.len() / (t * width);
            let (Some(pooled_t), Some(pooled_w)) =
                (group.pool.output_len(0, t), group.pool.output_len(1, width))
            else {
                return Err(FrozenEncoderError::Input(format!("{t}×{width} plane")));
            };
            next.resize(channels * pooled_t * pooled_w, 0.0);
            group
                .pool
                .run(&h, channels, [t, width], &mut next)
                .map_err(FrozenEncoderError::Input)?;
            std::mem::swap(&mut h, &mut next);
            (t, width) = (pooled_t, pooled_w);
        }
        // (C, T30, F) flattened per frame as c · F + f, then the 1×1 projection.
        let channels = h.len() / (t * width);
        if channels * width != FLAT_FEATURES || out.len() != t * CODE_CHANNELS {
            return Err(FrozenEncoderError::Input(format!(
                "{channels} channels × {width} bins after the pools, expected {FLAT_FEATURES}"
            )));
        }
        let mut features = vec![0.0; FLAT_FEATURES];
        for (frame, codes) in out.chunks_exact_mut(CODE_CHANNELS).enumerate() {
            for c in 0..channels {
                let row = &h[(c * t + frame) * width..][..width];
                features[c * width..][..width].copy_from_slice(row);
            }
            for ((code, weights), bias) in codes
                .iter_mut()
                .zip(self.projection.chunks_exact(FLAT_FEATURES))
                .zip(&self.projection_bias)
            {
                *code = bias
                    + weights
                        .iter()
                        .zip(&features)
                        .map(|(w, x)| w * x)
                        .sum::<f32>();
            }
        }
        Ok(())
    }
}

/// A residual layer with its batch norms folded, packed for inputs `width` bins wide.
fn pack(
    layer: &ConvResLayer,
    width: usize,
    name: &str,
) -> Result<ResidualConv3x3, FrozenEncoderError> {
    let conv = FoldedConv::conv2d(name, &layer.conv, Some(&layer.bn))?;
    let [channels_out, channels_in] = [conv.weight.dims[0], conv.weight.dims[1]];
    let skip = match (&layer.residual, layer.skip) {
        (Some(projection), _) => {
            let p = FoldedConv::conv2d(name, &projection.conv, Some(&projection.bn))?;
            Skip::Projection {
                weights: p.weight.values,
                bias: p.bias,
            }
        }
        (None, true) => Skip::Identity,
        (None, false) => Skip::None,
    };
    Ok(ResidualConv3x3::new(
        channels_in,
        channels_out,
        width,
        &conv.weight.values,
        &conv.bias,
        skip,
    )?)
}

/// burn's pool as the kernel's, where the kernel runs it.
fn kernel_pool(pool: &BurnMaxPool2d) -> Result<MaxPool2d, String> {
    let pad = match pool.padding {
        PaddingConfig2d::Valid => [0, 0],
        PaddingConfig2d::Explicit(top, left, bottom, right) if top == bottom && left == right => {
            [top, left]
        }
        ref other => return Err(format!("padding {other:?}")),
    };
    if pool.dilation != [1, 1] || pool.ceil_mode {
        return Err("dilated or ceil-mode pool".into());
    }
    Ok(MaxPool2d {
        kernel: pool.kernel_size,
        stride: pool.stride,
        pad_before: pad,
        pad_after: pad,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::module::{Param, RunningState};
    use burn::tensor::{Device, Distribution, Tensor};

    /// Every batch norm of `encoder` given running statistics and an affine away from the
    /// fresh 0, 1, 1 and 0, so that the fold is tested rather than skipped.
    fn with_statistics(mut encoder: MusicEncoder, device: &Device) -> MusicEncoder {
        let uniform = |n: usize, low: f64, high: f64| {
            Tensor::<1>::random([n], Distribution::Uniform(low, high), device)
        };
        let set = |bn: &mut burn::nn::BatchNorm| {
            let n = bn.gamma.dims()[0];
            bn.running_mean = RunningState::new(uniform(n, -0.5, 0.5));
            bn.running_var = RunningState::new(uniform(n, 0.5, 2.0));
            bn.gamma = Param::from_tensor(uniform(n, 0.5, 1.5));
            bn.beta = Param::from_tensor(uniform(n, -0.3, 0.3));
        };
        for layer in encoder
            .conv1
            .iter_mut()
            .chain(&mut encoder.conv2)
            .chain(&mut encoder.conv3)
        {
            set(&mut layer.bn);
            if let Some(projection) = &mut layer.residual {
                set(&mut projection.bn);
            }
        }
        set(&mut encoder.projection.bn);
        encoder
    }

    #[test]
    fn the_frozen_encoder_gives_burn_s_inference_codes() {
        if !ResidualConv3x3::available() {
            eprintln!("skipped: the CPU has neither AVX-512F nor AVX2 with FMA");
            return;
        }
        let device = Device::default();
        let turn = crate::seed_for_test(&device, 11);
        let encoder = with_statistics(MusicEncoder::new(&device), &device);
        // Levels like the features' (dB under the reference), 3 windows of 1 s.
        let mel = Tensor::<3>::random([3, 90, N_MELS], Distribution::Normal(-30.0, 10.0), &device);
        drop(turn);
        let want = encoder.forward(mel.clone()).into_data();
        let frozen = FrozenMusicEncoder::new(&encoder).expect("packs");
        let values = mel.into_data().try_to_vec::<f32>().expect("f32");
        let (got, frames) = frozen.encode(&values, 3, 90).expect("encodes");
        assert_eq!(want.shape().to_vec(), vec![3, frames, CODE_CHANNELS]);
        let want = want.try_to_vec::<f32>().expect("f32");
        let scale = want.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let worst = got
            .iter()
            .zip(&want)
            .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
        assert!(scale > 1.0, "codes of size {scale}");
        // 2e-6 of the largest code here: f32 summation order.
        assert!(worst <= 1e-5 * scale, "max difference {worst} of {scale}");
        // A window too short for the pools is an error, not a panic.
        assert!(frozen.encode(&values[..N_MELS], 1, 1).is_err());
    }
}
