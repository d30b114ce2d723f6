//! Writes the generator as an ONNX graph that tract runs, straight from the burn module's weights.
//!
//! burn's own ONNX exporter lacks `ConvTranspose1d`, so the graph is assembled here from the
//! protobuf types that `tract-onnx` exposes. Inputs are `mel` `(1, 90·S, 128)` and `noise`
//! `(1, S, 8)`, the output `motion` `(1, 30·S, 13, 2)`, with `S` symbolic (seconds).
//!
//! The graph is the inference form of the network, with the same arithmetic up to rounding:
//! batch norms that follow a convolution are folded into it, weight normalisation is folded into
//! the kernels, and the TCN's output layer is merged with the first layer of the head (no
//! non-linearity sits between them). Everything stays channels-first, so the only transposes are
//! the ones the official code's layout needs.

use std::path::Path;

use burn::nn::BatchNorm;
use burn::nn::conv::ConvTranspose1d;
use burn::tensor::Tensor;
use tract_onnx::pb;

use super::Generator;
use super::music_encoder::ConvResLayer;
use super::pose_decoder::{TemporalBlock, WeightNormConv1d};
use crate::contract::{MEL_FRAME_HZ, N_MELS, NOISE_DIM};

pub use crate::onnx_graph::{ExportError, OPSET};
use crate::onnx_graph::{
    FoldedConv, GraphBuilder, batch_norm_affine, int, ints, max_abs_difference, model_proto, read,
    value_info, write_model,
};
/// Name of the mel input.
pub const MEL_INPUT: &str = "mel";
/// Name of the noise input.
pub const NOISE_INPUT: &str = "noise";
/// Name of the keypoint output.
pub const MOTION_OUTPUT: &str = "motion";

impl FoldedConv {
    /// A weight-normalised convolution with the batch norm that follows it folded in.
    fn weight_norm(
        name: &str,
        conv: &WeightNormConv1d,
        bn: &BatchNorm,
    ) -> Result<Self, ExportError> {
        let bias = read(name, conv.bias.val())?.values;
        Self::new(name, read(name, conv.weight())?, Some(bias), Some(bn))
    }
}

fn res_layer(
    g: &mut GraphBuilder,
    x: &str,
    layer: &ConvResLayer,
    name: &str,
) -> Result<String, ExportError> {
    let padded = g.reflect_pad(x, &[0, 0, 1, 1, 0, 0, 1, 1]);
    let conv = g.conv(
        &padded,
        FoldedConv::conv2d(name, &layer.conv, Some(&layer.bn))?,
        1,
    );
    let out = g.relu(&conv);
    Ok(match (&layer.residual, layer.skip) {
        (Some(p), _) => {
            let skip = g.conv(x, FoldedConv::conv2d(name, &p.conv, Some(&p.bn))?, 1);
            g.node("Add", &[&out, &skip], vec![])
        }
        (None, true) => g.node("Add", &[&out, x], vec![]),
        (None, false) => out,
    })
}

fn temporal_block(
    g: &mut GraphBuilder,
    x: &str,
    block: &TemporalBlock,
    name: &str,
) -> Result<String, ExportError> {
    let mut h = x.to_string();
    for (conv, bn) in [(&block.conv1, &block.bn1), (&block.conv2, &block.bn2)] {
        let pads = [0, 0, conv.pad_left as i64, 0, 0, conv.pad_right as i64];
        let padded = if conv.zero_padded {
            g.zero_pad(&h, &pads)
        } else {
            g.reflect_pad(&h, &pads)
        };
        let out = g.conv(
            &padded,
            FoldedConv::weight_norm(name, conv, bn)?,
            conv.dilation as i64,
        );
        h = g.relu(&out);
    }
    let pooled = if block.causal_pool {
        let padded = g.zero_pad(&h, &[0, 0, 2, 0, 0, 0]);
        g.node(
            "AveragePool",
            &[&padded],
            vec![ints("kernel_shape", &[3]), ints("strides", &[1])],
        )
    } else {
        g.node(
            "AveragePool",
            &[&h],
            vec![
                ints("kernel_shape", &[3]),
                ints("strides", &[1]),
                ints("pads", &[1, 1]),
                int("count_include_pad", 1),
            ],
        )
    };
    let skip = match &block.downsample {
        Some(conv) => g.conv(x, FoldedConv::conv1d(name, conv, None)?, 1),
        None => x.to_string(),
    };
    let sum = g.node("Add", &[&pooled, &skip], vec![]);
    Ok(g.relu(&sum))
}

fn conv_transpose(
    g: &mut GraphBuilder,
    x: &str,
    layer: &ConvTranspose1d,
    name: &str,
) -> Result<String, ExportError> {
    let weight = read(name, layer.weight.val())?;
    let out_channels = weight.dims[1];
    let bias = match &layer.bias {
        Some(b) => read(name, b.val())?.values,
        None => vec![0.0; out_channels],
    };
    let w = g.float_constant("w", &weight.dims, weight.values);
    let b = g.float_constant("b", &[out_channels], bias);
    let pad = layer.padding as i64;
    Ok(g.node(
        "ConvTranspose",
        &[x, &w, &b],
        vec![
            ints("kernel_shape", &[layer.kernel_size as i64]),
            ints("strides", &[layer.stride as i64]),
            ints("pads", &[pad, pad]),
        ],
    ))
}

/// Builds the ONNX model of `generator`.
pub fn to_onnx(generator: &Generator) -> Result<pb::ModelProto, ExportError> {
    let mut g = GraphBuilder::default();

    // Music encoder: (1, T90, 128) → (1, 1, T90, 128) → ... → (1, 32, T30, 16).
    let axes = g.int_constant("axes", &[1]);
    let mut h = g.node("Unsqueeze", &[MEL_INPUT, &axes], vec![]);
    let enc = &generator.music_encoder;
    for (group, (layers, pool)) in [&enc.conv1, &enc.conv2, &enc.conv3]
        .into_iter()
        .zip(&enc.pools)
        .enumerate()
    {
        for (i, layer) in layers.iter().enumerate() {
            h = res_layer(
                &mut g,
                &h,
                layer,
                &format!("music_encoder.conv{}.{i}", group + 1),
            )?;
        }
        // A k×k max pool is a 1×k pool followed by a k×1 one (the maximum is separable, and
        // padding counts as −∞ in both), with 2k instead of k² comparisons per output; the
        // frequency pool goes first because it halves the width the time pool then scans.
        // Pads are (time begin, frequency begin, time end, frequency end). The time-striding pool
        // never reaches its end padding (the last window ends on the last frame), so it is left
        // out: the output length is then (90·S − 3)/3 + 1 = 30·S exactly, which tract can prove.
        let [kernel_t, kernel_f] = pool.kernel_size.map(|k| k as i64);
        let [stride_t, stride_f] = pool.stride.map(|s| s as i64);
        let (half_t, half_f) = (kernel_t / 2, kernel_f / 2);
        let time_end = if stride_t > 1 { 0 } else { half_t };
        for (kernel, stride, pad) in [
            ([1, kernel_f], [1, stride_f], [0, half_f, 0, half_f]),
            ([kernel_t, 1], [stride_t, 1], [half_t, 0, time_end, 0]),
        ] {
            h = g.node(
                "MaxPool",
                &[&h],
                vec![
                    ints("kernel_shape", &kernel),
                    ints("strides", &stride),
                    ints("pads", &pad),
                ],
            );
        }
    }
    // (1, 32, T30, 16) → (1, 32, 16, T30) → (1, 512, T30): channel index c · 16 + f, as the
    // official flatten of (N, T, C, F) gives.
    let h = g.transpose(&h, &[0, 1, 3, 2]);
    let h = g.reshape(&h, &[0, super::music_encoder::FLAT_FEATURES as i64, -1]);
    let projection = FoldedConv::conv1d(
        "music_encoder.projection",
        &enc.projection.conv,
        Some(&enc.projection.bn),
    )?;
    let music = g.conv(&h, projection, 1);

    // Noise: (1, S, 8) → (1, 8, S) → (1, 64, 30·S).
    let mut n = g.transpose(NOISE_INPUT, &[0, 2, 1]);
    for (i, layer) in generator.noise.upsample.iter().enumerate() {
        let up = conv_transpose(&mut g, &n, layer, &format!("noise.upsample.{i}"))?;
        n = g.relu(&up);
    }
    let (scale, shift) = batch_norm_affine("noise.bn", &generator.noise.bn)?;
    let scale = g.float_constant("bn_scale", &[scale.len(), 1], scale);
    let shift = g.float_constant("bn_shift", &[shift.len(), 1], shift);
    let n = g.node("Mul", &[&n, &scale], vec![]);
    let noise = g.node("Add", &[&n, &shift], vec![]);

    // Pose decoder on (1, 128, L).
    let mut h = g.node("Concat", &[&music, &noise], vec![int("axis", 1)]);
    let dec = &generator.decoder;
    for (i, block) in dec.blocks.iter().enumerate() {
        h = temporal_block(&mut g, &h, block, &format!("decoder.blocks.{i}"))?;
    }
    let mut head = dec.head.iter().enumerate();
    let merged = match head.next() {
        Some((_, first)) => FoldedConv::compose(
            FoldedConv::linear("decoder.linear", &dec.linear)?,
            FoldedConv::linear("decoder.head.0", first)?,
        ),
        None => FoldedConv::linear("decoder.linear", &dec.linear)?,
    };
    h = g.conv(&h, merged, 1);
    h = g.relu(&h);
    let last = dec.head.len() - 1;
    for (i, layer) in head {
        h = g.conv(
            &h,
            FoldedConv::linear(&format!("decoder.head.{i}"), layer)?,
            1,
        );
        h = if i == last {
            g.node("Sigmoid", &[&h], vec![])
        } else {
            g.relu(&h)
        };
    }
    // (1, 26, L) → (1, L, 26) → (1, L, 13, 2)
    let h = g.transpose(&h, &[0, 2, 1]);
    let out = g.reshape(&h, &[0, 0, firmware_shared::KEYPOINT_COUNT as i64, 2]);
    g.rename_output(&out, MOTION_OUTPUT);

    let mel_frames = format!("{MEL_FRAME_HZ}*S");
    let motion_frames = format!("{}*S", crate::contract::MOTION_FRAME_HZ);
    let graph = pb::GraphProto {
        name: "m2sgan_generator".into(),
        node: g.nodes,
        initializer: g.initializers,
        input: vec![
            value_info(MEL_INPUT, &["1", &mel_frames, &N_MELS.to_string()]),
            value_info(NOISE_INPUT, &["1", "S", &NOISE_DIM.to_string()]),
        ],
        output: vec![value_info(MOTION_OUTPUT, &["1", &motion_frames, "13", "2"])],
        ..Default::default()
    };
    Ok(model_proto(
        graph,
        "M²S-GAN generator (Liu, Chen et al., JCST 2022). mel: (1, 90*S, 128) official features; noise: (1, S, 8) standard normal, one vector per second; motion: (1, 30*S, 13, 2) COCO upper-body keypoints in [0, 1].",
    ))
}

/// Writes the ONNX model of `generator` to `path`.
pub fn write_onnx(generator: &Generator, path: &Path) -> Result<(), ExportError> {
    write_model(&to_onnx(generator)?, path)
}

/// Runs `generator` with burn and the ONNX file at `path` with tract on the same input, and
/// returns the largest absolute difference of their keypoints.
pub fn max_difference_with_tract(
    generator: &Generator,
    path: &Path,
    mel: Tensor<3>,
    noise: Tensor<3>,
) -> anyhow::Result<f32> {
    use tract_onnx::prelude::*;
    let [_, frames, _] = mel.dims();
    let [_, seconds, _] = noise.dims();
    let mel_values = read("mel", mel.clone())?.values;
    let noise_values = read("noise", noise.clone())?.values;
    let expected = read("motion", generator.forward(mel, noise))?.values;
    let model = tract_onnx::onnx()
        .model_for_path(path)?
        .into_optimized()?
        .into_runnable()?;
    let outputs = model.run(tvec![
        tract_onnx::prelude::Tensor::from_shape(&[1, frames, N_MELS], &mel_values)?.into_tvalue(),
        tract_onnx::prelude::Tensor::from_shape(&[1, seconds, NOISE_DIM], &noise_values)?
            .into_tvalue(),
    ])?;
    let view = outputs[0].try_as_plain_ram()?;
    max_abs_difference(view.as_slice::<f32>()?, &expected)
}
