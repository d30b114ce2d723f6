//! Puts the music encoder's residual layers and max pools on conductor's own kernels inside
//! tract's plan.
//!
//! After tract has decluttered the ONNX graph, each residual layer is the chain
//! `Pad(reflect 1) → Conv(3×3, bias) → Max(·, 0) [→ Add(·, skip)]`, where the skip is the pad's
//! input or `EinSum(input, W) + bias` (a 1×1 convolution); each pool is a 1×k `MaxPool` followed
//! by a k×1 one. [`fuse_music_encoder`] replaces each layer chain by one [`ResidualLayerOp`]
//! running [`ResidualConv3x3`] and each pool (or separable pair) by one [`MaxPoolOp`]; the noise
//! branch, the TCN and the head stay tract's. A chain that does not match exactly (another
//! padding, strides, a kernel size, a width the kernel does not take; for the convolutions, a
//! CPU without AVX-512F or AVX2, or `CONDUCTOR_SIMD=none`) is left alone, so the rewrite changes speed, never results beyond
//! rounding.

use std::collections::HashSet;
use std::sync::Arc;

use tract_onnx::tract_core::internal::*;
use tract_onnx::tract_core::ops::array::{Pad, PadMode};
use tract_onnx::tract_core::ops::binary::{BinMiniOp, TypedBinOp};
use tract_onnx::tract_core::ops::cnn::{Conv, KernelFormat, MaxPool, PaddingSpec};
use tract_onnx::tract_core::ops::einsum::EinSum;
use tract_onnx::tract_core::ops::math::{Add, Max};
use tract_onnx::tract_core::ops::nn::DataFormat;
use tract_onnx::tract_core::{as_op, op_as_typed_op, op_out_of_plan};

use conductor_models::kernels::{MaxPool2d, ResidualConv3x3, Skip};

/// One residual layer `(N, C_in, T, F)` → `(N, C_out, T, F)` as a tract op.
#[derive(Debug, Clone, PartialEq)]
pub struct ResidualLayerOp {
    layer: Arc<ResidualConv3x3>,
}

// The weights are finite (NaN kernels are not fused), so equality is an equivalence.
impl Eq for ResidualLayerOp {}

impl Op for ResidualLayerOp {
    fn name(&self) -> StaticName {
        "ResidualConv3x3".into()
    }

    fn info(&self) -> TractResult<Vec<String>> {
        Ok(vec![format!(
            "{} → {} channels, {} bins (conductor's {} kernel)",
            self.layer.channels_in(),
            self.layer.channels_out(),
            self.layer.width(),
            self.layer.simd().name()
        )])
    }

    op_as_typed_op!();
}

impl EvalOp for ResidualLayerOp {
    op_out_of_plan!();

    fn eval(&self, _ctx: &EvalContext, inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
        let input = args_1!(inputs);
        let &[n, c, t, f] = input.shape() else {
            bail!("expected (N, C, T, F), got {:?}", input.shape());
        };
        let layer = &self.layer;
        if c != layer.channels_in() || f != layer.width() || t < 2 {
            bail!(
                "input ({n}, {c}, {t}, {f}) does not fit a {} → {} layer of width {} (T ≥ 2)",
                layer.channels_in(),
                layer.channels_out(),
                layer.width()
            );
        }
        let (in_len, out_len) = (c * t * f, layer.channels_out() * t * f);
        run_kernel(&input, &[n, layer.channels_out(), t, f], |input, output| {
            for (x, y) in input
                .chunks_exact(in_len)
                .zip(output.chunks_exact_mut(out_len))
            {
                layer.run(x, t, y)?;
            }
            Ok(())
        })
    }
}

impl TypedOp for ResidualLayerOp {
    fn output_facts(&self, inputs: &[&TypedFact]) -> TractResult<TVec<TypedFact>> {
        let shape = &inputs[0].shape;
        if shape.rank() != 4 {
            bail!("expected (N, C, T, F), got {shape:?}");
        }
        let mut dims = shape.to_tvec();
        dims[1] = self.layer.channels_out().into();
        Ok(tvec!(f32::fact(dims)))
    }

    fn cost(&self, inputs: &[&TypedFact]) -> TractResult<TVec<(Cost, TDim)>> {
        let shape = &inputs[0].shape;
        let frames = shape[0].clone() * shape[2].clone();
        Ok(tvec!((
            Cost::FMA(f32::datum_type()),
            frames * self.layer.macs_per_frame()
        )))
    }

    as_op!();
}

/// An f32 tensor for a kernel that writes every element of it: the residual layer's tiles cover
/// every channel block and bin of every frame (`new` checks the divisibility), and the pool
/// fills each output row before taking maxima into it. Zeroing the tensors first would cost a
/// twentieth of the generation.
#[allow(unsafe_code)]
fn output_tensor(shape: &[usize]) -> TractResult<Tensor> {
    // SAFETY: f32 has no invalid bit patterns, and the kernels overwrite every element before
    // the tensor is read (see above).
    unsafe { Tensor::uninitialized::<f32>(shape) }
}

/// Runs `kernel` from `input`'s values into a new f32 tensor of `shape`, which it must fill.
fn run_kernel(
    input: &TValue,
    shape: &[usize],
    kernel: impl FnOnce(&[f32], &mut [f32]) -> Result<(), String>,
) -> TractResult<TVec<TValue>> {
    let input = input.try_as_plain_ram()?;
    let mut output = output_tensor(shape)?;
    {
        let mut view = output.try_as_plain_ram_mut()?;
        kernel(input.as_slice::<f32>()?, view.as_slice_mut::<f32>()?)
            .map_err(|e| format_err!("{e}"))?;
    }
    Ok(tvec!(output.into_tvalue()))
}

/// What [`fuse_music_encoder`] replaced.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Fused {
    /// Residual layers now on [`ResidualConv3x3`].
    pub residual_layers: usize,
    /// Max pools (a separable pair counts once) now on [`MaxPool2d`].
    pub pools: usize,
}

/// Replaces every residual layer and max pool of `model` that conductor's kernels can run. The
/// model's lengths must be concrete (after `set_symbols`); symbolic layers are left alone.
pub fn fuse_music_encoder(model: &mut TypedModel) -> TractResult<Fused> {
    let mut fused = Fused::default();
    if ResidualConv3x3::available() {
        for conv in model.eval_order()? {
            let Some((input, last, layer)) = match_layer(model, conv)? else {
                continue;
            };
            let name = format!("{}.residual3x3", model.node(conv).name);
            replace(
                model,
                input,
                last,
                name,
                ResidualLayerOp {
                    layer: Arc::new(layer),
                },
            )?;
            fused.residual_layers += 1;
        }
    }
    let mut merged = HashSet::new();
    for node in model.eval_order()? {
        if merged.contains(&node) {
            continue;
        }
        let Some(pool) = match_pool(model, node)? else {
            continue;
        };
        let out = OutletId::new(node, 0);
        // A 1×k pool followed by a k×1 one runs as one k×k pool.
        let pair = match sole_successor(model, out) {
            Some(next) => match_pool(model, next)?
                .and_then(|second| pool.then(&second))
                .map(|pair| (pair, next)),
            None => None,
        };
        let (pool, last) = match pair {
            Some((pair, next)) => {
                merged.insert(next);
                (pair, OutletId::new(next, 0))
            }
            None => (pool, out),
        };
        let name = format!("{}.max_pool", model.node(node).name);
        replace(
            model,
            model.node(node).inputs[0],
            last,
            name,
            MaxPoolOp { pool },
        )?;
        fused.pools += 1;
    }
    if fused != Fused::default() {
        model.compact()?;
    }
    Ok(fused)
}

/// Wires `op` on `input` in place of what computed `last`.
fn replace(
    model: &mut TypedModel,
    input: OutletId,
    last: OutletId,
    name: String,
    op: impl TypedOp,
) -> TractResult<()> {
    let mut patch = TypedModelPatch::new(format!("conductor kernel for {name}"));
    let tap = patch.tap_model(model, input)?;
    let out = patch.wire_node(name, op, &[tap])?;
    patch.shunt_outside(model, last, out[0])?;
    patch.apply(model)
}

/// If `node` is a max pool [`MaxPool2d`] runs (no indices, NCHW, f32, concrete plane size),
/// that pool.
fn match_pool(model: &TypedModel, node: usize) -> TractResult<Option<MaxPool2d>> {
    let node = model.node(node);
    let Some(op) = node.op_as::<MaxPool>() else {
        return Ok(None);
    };
    let spec = &op.pool_spec;
    let fact = model.outlet_fact(node.inputs[0])?;
    let dilated = spec
        .dilations
        .as_ref()
        .is_some_and(|d| d.iter().any(|&d| d != 1));
    if op.with_index_outputs.is_some()
        || spec.data_format != DataFormat::NCHW
        || spec.kernel_shape.len() != 2
        || dilated
        || fact.datum_type != f32::datum_type()
        || fact.shape.rank() != 4
    {
        return Ok(None);
    }
    let (Ok(height), Ok(width)) = (fact.shape[2].to_usize(), fact.shape[3].to_usize()) else {
        return Ok(None);
    };
    let kernel = [spec.kernel_shape[0], spec.kernel_shape[1]];
    let stride = match spec.strides.as_deref() {
        None => [1, 1],
        Some(&[h, w]) => [h, w],
        Some(_) => return Ok(None),
    };
    let padded = spec
        .padding
        .compute(&[height, width], &kernel, &[1, 1], &stride);
    let pool = MaxPool2d {
        kernel,
        stride,
        pad_before: [padded[0].pad_before, padded[1].pad_before],
        pad_after: [padded[0].pad_after, padded[1].pad_after],
    };
    // Only where the output is the one tract computes for the same pool.
    let same = pool.output_len(0, height) == Some(padded[0].convoluted)
        && pool.output_len(1, width) == Some(padded[1].convoluted);
    Ok(same.then_some(pool))
}

/// A max pool of `(N, C, H, W)` planes as a tract op.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MaxPoolOp {
    pool: MaxPool2d,
}

impl MaxPoolOp {
    fn output_plane(&self, height: usize, width: usize) -> TractResult<[usize; 2]> {
        match (
            self.pool.output_len(0, height),
            self.pool.output_len(1, width),
        ) {
            (Some(h), Some(w)) => Ok([h, w]),
            _ => bail!("{:?} does not fit a {height}×{width} plane", self.pool),
        }
    }
}

impl Op for MaxPoolOp {
    fn name(&self) -> StaticName {
        "MaxPool2d".into()
    }

    fn info(&self) -> TractResult<Vec<String>> {
        Ok(vec![format!("{:?} (conductor's kernel)", self.pool)])
    }

    op_as_typed_op!();
}

impl EvalOp for MaxPoolOp {
    op_out_of_plan!();

    fn eval(&self, _ctx: &EvalContext, inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
        let input = args_1!(inputs);
        let &[n, c, h, w] = input.shape() else {
            bail!("expected (N, C, H, W), got {:?}", input.shape());
        };
        let [oh, ow] = self.output_plane(h, w)?;
        run_kernel(&input, &[n, c, oh, ow], |input, output| {
            self.pool.run(input, n * c, [h, w], output)
        })
    }
}

impl TypedOp for MaxPoolOp {
    fn output_facts(&self, inputs: &[&TypedFact]) -> TractResult<TVec<TypedFact>> {
        let shape = &inputs[0].shape;
        if shape.rank() != 4 {
            bail!("expected (N, C, H, W), got {shape:?}");
        }
        let [oh, ow] = self.output_plane(shape[2].to_usize()?, shape[3].to_usize()?)?;
        Ok(tvec!(f32::fact([
            shape[0].clone(),
            shape[1].clone(),
            oh.into(),
            ow.into()
        ])))
    }

    as_op!();
}

/// The constant f32 values of `outlet`, if it is a constant.
fn constant(model: &TypedModel, outlet: OutletId) -> TractResult<Option<(TVec<usize>, Vec<f32>)>> {
    let fact = model.outlet_fact(outlet)?;
    let Some(konst) = &fact.konst else {
        return Ok(None);
    };
    if konst.datum_type() != f32::datum_type() {
        return Ok(None);
    }
    let values = konst.try_as_plain_ram()?.as_slice::<f32>()?.to_vec();
    if values.iter().any(|v| !v.is_finite()) {
        return Ok(None);
    }
    Ok(Some((konst.shape().into(), values)))
}

/// The single node reading `outlet`, if exactly one does.
fn sole_successor(model: &TypedModel, outlet: OutletId) -> Option<usize> {
    match model.outlet_successors(outlet) {
        [only] if !model.output_outlets().is_ok_and(|o| o.contains(&outlet)) => Some(only.node),
        _ => None,
    }
}

/// If `node` is a binary op of kind `M`, its other input than `from`.
fn other_operand<M: BinMiniOp>(
    model: &TypedModel,
    node: usize,
    from: OutletId,
) -> Option<OutletId> {
    let node = model.node(node);
    let bin = node.op_as::<TypedBinOp>()?;
    if !bin.0.is::<M>() || node.inputs.len() != 2 {
        return None;
    }
    match node.inputs.as_slice() {
        [a, b] if *a == from => Some(*b),
        [a, b] if *b == from => Some(*a),
        _ => None,
    }
}

/// The letters of an einsum's axes renamed in order of appearance: `NIHW,OI->NOHW` and any
/// renaming of it read `abcd,eb->aecd`.
fn canonical_axes(axes: &str) -> String {
    let mut seen = Vec::new();
    axes.chars()
        .map(|c| {
            if !c.is_alphabetic() {
                return c;
            }
            let index = seen.iter().position(|&s| s == c).unwrap_or_else(|| {
                seen.push(c);
                seen.len() - 1
            });
            (b'a' + index as u8) as char
        })
        .collect()
}

/// A 1×1 convolution of `x` to `channels_out` channels written as `EinSum(x, W) + bias` ending at
/// `outlet`, as tract declutters ONNX's 1×1 `Conv`.
fn match_projection(
    model: &TypedModel,
    outlet: OutletId,
    x: OutletId,
    (channels_in, channels_out): (usize, usize),
) -> TractResult<Option<Skip>> {
    let add = model.node(outlet.node);
    let Some(add_op) = add.op_as::<TypedBinOp>() else {
        return Ok(None);
    };
    if !add_op.0.is::<Add>() || add.inputs.len() != 2 {
        return Ok(None);
    }
    for (product, bias) in [
        (add.inputs[0], add.inputs[1]),
        (add.inputs[1], add.inputs[0]),
    ] {
        let Some((bias_shape, bias)) = constant(model, bias)? else {
            continue;
        };
        let einsum = model.node(product.node);
        let Some(einsum_op) = einsum.op_as::<EinSum>() else {
            continue;
        };
        if einsum_op.q_params.is_some()
            || einsum.inputs.len() != 2
            || einsum.inputs[0] != x
            || canonical_axes(&einsum_op.axes.to_string()) != "abcd,eb->aecd"
            || sole_successor(model, product) != Some(outlet.node)
            || bias_shape.as_slice() != [1, channels_out, 1, 1]
        {
            continue;
        }
        let Some((w_shape, weights)) = constant(model, einsum.inputs[1])? else {
            continue;
        };
        if w_shape.as_slice() == [channels_out, channels_in] {
            return Ok(Some(Skip::Projection { weights, bias }));
        }
    }
    Ok(None)
}

/// If `conv` starts a residual layer the kernel runs: the layer's input, the outlet its result
/// replaces, and the packed layer.
fn match_layer(
    model: &TypedModel,
    conv: usize,
) -> TractResult<Option<(OutletId, OutletId, ResidualConv3x3)>> {
    let node = model.node(conv);
    let Some(op) = node.op_as::<Conv>() else {
        return Ok(None);
    };
    let spec = &op.pool_spec;
    let ones = |v: &Option<TVec<usize>>| v.as_ref().is_none_or(|v| v.iter().all(|&d| d == 1));
    let unpadded = match &spec.padding {
        PaddingSpec::Valid => true,
        PaddingSpec::Explicit(before, after) => before.iter().chain(after).all(|&p| p == 0),
        _ => false,
    };
    if op.group != 1
        || op.q_params.is_some()
        || op.kernel_fmt != KernelFormat::OIHW
        || spec.data_format != DataFormat::NCHW
        || spec.kernel_shape.as_slice() != [3, 3]
        || !unpadded
        || !ones(&spec.dilations)
        || !ones(&spec.strides)
        || node.inputs.len() != 3
    {
        return Ok(None);
    }
    let (channels_in, channels_out) = (spec.input_channels, spec.output_channels);
    let padded = node.inputs[0];
    let pad = model.node(padded.node);
    let Some(pad_op) = pad.op_as::<Pad>() else {
        return Ok(None);
    };
    if !matches!(pad_op.mode, PadMode::Reflect)
        || pad_op.pads != [(0, 0), (0, 0), (1, 1), (1, 1)]
        || sole_successor(model, padded) != Some(conv)
    {
        return Ok(None);
    }
    let x = pad.inputs[0];
    let fact = model.outlet_fact(x)?;
    if fact.datum_type != f32::datum_type() || fact.shape.rank() != 4 {
        return Ok(None);
    }
    let Ok(width) = fact.shape[3].to_usize() else {
        return Ok(None);
    };
    let (Some((k_shape, kernel)), Some((_, bias))) = (
        constant(model, node.inputs[1])?,
        constant(model, node.inputs[2])?,
    ) else {
        return Ok(None);
    };
    if k_shape.as_slice() != [channels_out, channels_in, 3, 3] || bias.len() != channels_out {
        return Ok(None);
    }
    // Max(conv, 0).
    let conv_out = OutletId::new(conv, 0);
    let Some(relu) = sole_successor(model, conv_out) else {
        return Ok(None);
    };
    let Some(zero) = other_operand::<Max>(model, relu, conv_out) else {
        return Ok(None);
    };
    let zero_is_scalar = constant(model, zero)?
        .is_some_and(|(shape, v)| shape.iter().all(|&d| d == 1) && v == [0.0]);
    if !zero_is_scalar {
        return Ok(None);
    }
    let relu_out = OutletId::new(relu, 0);
    // An Add right after it is the skip connection, if its other operand is one.
    let mut skip = (Skip::None, relu_out);
    if let Some(add) = sole_successor(model, relu_out)
        && let Some(other) = other_operand::<Add>(model, add, relu_out)
    {
        if other == x && channels_in == channels_out {
            skip = (Skip::Identity, OutletId::new(add, 0));
        } else if let Some(projection) =
            match_projection(model, other, x, (channels_in, channels_out))?
        {
            skip = (projection, OutletId::new(add, 0));
        }
    }
    let (skip, last) = skip;
    match ResidualConv3x3::new(channels_in, channels_out, width, &kernel, &bias, skip) {
        Ok(layer) => Ok(Some((x, last, layer))),
        Err(_) => Ok(None),
    }
}
