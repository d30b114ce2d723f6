//! Helpers that assemble an ONNX graph from burn weights with the protobuf types `tract-onnx`
//! exposes (burn's own exporter lacks `ConvTranspose1d`): unique node names, initialisers,
//! attributes and the graph's typed inputs and outputs. Shared by the generator's and the beat
//! network's exports.

use burn::nn::conv::{Conv1d, Conv2d};
use burn::nn::{BatchNorm, Linear};
use std::path::Path;

use burn::tensor::Tensor;
use prost::Message;
use tract_onnx::pb;

/// The ONNX opset the graphs use.
pub const OPSET: i64 = 17;

/// Errors of the export.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// A weight could not be read back from burn.
    #[error("cannot read weight {name}: {reason}")]
    Weight {
        /// Which weight.
        name: String,
        /// burn's message.
        reason: String,
    },
    /// The file could not be written.
    #[error("{path}")]
    Io {
        /// The output file.
        path: std::path::PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// A weight read back from burn: shape and row-major values.
pub(crate) struct Weight {
    pub(crate) dims: Vec<usize>,
    pub(crate) values: Vec<f32>,
}

pub(crate) fn read<const D: usize>(name: &str, tensor: Tensor<D>) -> Result<Weight, ExportError> {
    let data = tensor.into_data();
    let dims = data.shape().to_vec();
    let values = data.try_to_vec::<f32>().map_err(|e| ExportError::Weight {
        name: name.to_string(),
        reason: format!("{e:?}"),
    })?;
    Ok(Weight { dims, values })
}

/// Per-channel `(scale, shift)` of a batch norm in inference mode.
pub(crate) fn batch_norm_affine(
    name: &str,
    bn: &BatchNorm,
) -> Result<(Vec<f32>, Vec<f32>), ExportError> {
    let gamma = read(name, bn.gamma.val())?.values;
    let beta = read(name, bn.beta.val())?.values;
    let mean = read(name, bn.running_mean.value())?.values;
    let var = read(name, bn.running_var.value())?.values;
    let mut scale = Vec::with_capacity(gamma.len());
    let mut shift = Vec::with_capacity(gamma.len());
    for i in 0..gamma.len() {
        let s = gamma[i] as f64 / (var[i] as f64 + bn.epsilon).sqrt();
        scale.push(s as f32);
        shift.push((beta[i] as f64 - mean[i] as f64 * s) as f32);
    }
    Ok((scale, shift))
}

/// A convolution kernel `(C_out, ...)` and bias, with an optional batch norm folded in.
pub(crate) struct FoldedConv {
    pub(crate) weight: Weight,
    pub(crate) bias: Vec<f32>,
}

impl FoldedConv {
    pub(crate) fn new(
        name: &str,
        weight: Weight,
        bias: Option<Vec<f32>>,
        bn: Option<&BatchNorm>,
    ) -> Result<Self, ExportError> {
        let out_channels = weight.dims[0];
        let mut weight = weight;
        let mut bias = bias.unwrap_or_else(|| vec![0.0; out_channels]);
        if let Some(bn) = bn {
            let (scale, shift) = batch_norm_affine(name, bn)?;
            let per_channel = weight.values.len() / out_channels;
            for (c, kernel) in weight.values.chunks_exact_mut(per_channel).enumerate() {
                kernel
                    .iter_mut()
                    .for_each(|w| *w = (*w as f64 * scale[c] as f64) as f32);
                bias[c] = (bias[c] as f64 * scale[c] as f64 + shift[c] as f64) as f32;
            }
        }
        Ok(Self { weight, bias })
    }

    /// A convolution's kernel `(C_out, ...)` and optional bias, with `bn` folded in.
    pub(crate) fn conv<const D: usize>(
        name: &str,
        weight: Tensor<D>,
        bias: Option<Tensor<1>>,
        bn: Option<&BatchNorm>,
    ) -> Result<Self, ExportError> {
        let bias = bias.map(|b| read(name, b)).transpose()?.map(|b| b.values);
        Self::new(name, read(name, weight)?, bias, bn)
    }

    pub(crate) fn conv2d(
        name: &str,
        conv: &Conv2d,
        bn: Option<&BatchNorm>,
    ) -> Result<Self, ExportError> {
        Self::conv(
            name,
            conv.weight.val(),
            conv.bias.as_ref().map(|b| b.val()),
            bn,
        )
    }

    pub(crate) fn conv1d(
        name: &str,
        conv: &Conv1d,
        bn: Option<&BatchNorm>,
    ) -> Result<Self, ExportError> {
        Self::conv(
            name,
            conv.weight.val(),
            conv.bias.as_ref().map(|b| b.val()),
            bn,
        )
    }

    /// A linear layer `y = W x + b` as a 1×1 convolution over channels-first sequences.
    pub(crate) fn linear(name: &str, linear: &Linear) -> Result<Self, ExportError> {
        // burn stores linear weights as (in, out).
        let w = read(name, linear.weight.val())?;
        let (inputs, outputs) = (w.dims[0], w.dims[1]);
        let mut values = vec![0.0; inputs * outputs];
        for i in 0..inputs {
            for o in 0..outputs {
                values[o * inputs + i] = w.values[i * outputs + o];
            }
        }
        let bias = match &linear.bias {
            Some(b) => read(name, b.val())?.values,
            None => vec![0.0; outputs],
        };
        Ok(Self {
            weight: Weight {
                dims: vec![outputs, inputs, 1],
                values,
            },
            bias,
        })
    }

    /// `second ∘ first` for two 1×1 convolutions with nothing between them.
    pub(crate) fn compose(first: Self, second: Self) -> Self {
        let (mid, inputs) = (first.weight.dims[0], first.weight.dims[1]);
        let outputs = second.weight.dims[0];
        let mut values = vec![0.0; outputs * inputs];
        let mut bias = second.bias.clone();
        for o in 0..outputs {
            for m in 0..mid {
                let w2 = second.weight.values[o * mid + m] as f64;
                bias[o] = (bias[o] as f64 + w2 * first.bias[m] as f64) as f32;
                for i in 0..inputs {
                    values[o * inputs + i] +=
                        (w2 * first.weight.values[m * inputs + i] as f64) as f32;
                }
            }
        }
        Self {
            weight: Weight {
                dims: vec![outputs, inputs, 1],
                values,
            },
            bias,
        }
    }
}

/// Assembles nodes and initialisers with unique names.
#[derive(Default)]
pub(crate) struct GraphBuilder {
    pub(crate) nodes: Vec<pb::NodeProto>,
    pub(crate) initializers: Vec<pb::TensorProto>,
    next_id: usize,
}

pub(crate) fn ints(name: &str, values: &[i64]) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.to_string(),
        r#type: pb::attribute_proto::AttributeType::Ints as i32,
        ints: values.to_vec(),
        ..Default::default()
    }
}

pub(crate) fn int(name: &str, value: i64) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.to_string(),
        r#type: pb::attribute_proto::AttributeType::Int as i32,
        i: value,
        ..Default::default()
    }
}

pub(crate) fn string(name: &str, value: &str) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.to_string(),
        r#type: pb::attribute_proto::AttributeType::String as i32,
        s: value.as_bytes().to_vec(),
        ..Default::default()
    }
}

impl GraphBuilder {
    pub(crate) fn fresh(&mut self, hint: &str) -> String {
        self.next_id += 1;
        format!("{hint}_{}", self.next_id)
    }

    pub(crate) fn float_constant(
        &mut self,
        hint: &str,
        dims: &[usize],
        values: Vec<f32>,
    ) -> String {
        let name = self.fresh(hint);
        self.initializers.push(pb::TensorProto {
            name: name.clone(),
            dims: dims.iter().map(|&d| d as i64).collect(),
            data_type: pb::tensor_proto::DataType::Float as i32,
            raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
            ..Default::default()
        });
        name
    }

    pub(crate) fn int_constant(&mut self, hint: &str, values: &[i64]) -> String {
        let name = self.fresh(hint);
        self.initializers.push(pb::TensorProto {
            name: name.clone(),
            dims: vec![values.len() as i64],
            data_type: pb::tensor_proto::DataType::Int64 as i32,
            raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
            ..Default::default()
        });
        name
    }

    pub(crate) fn node(
        &mut self,
        op: &str,
        inputs: &[&str],
        attributes: Vec<pb::AttributeProto>,
    ) -> String {
        let output = self.fresh(&op.to_lowercase());
        self.nodes.push(pb::NodeProto {
            name: output.clone(),
            op_type: op.to_string(),
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: vec![output.clone()],
            attribute: attributes,
            ..Default::default()
        });
        output
    }

    pub(crate) fn reflect_pad(&mut self, x: &str, pads: &[i64]) -> String {
        let pads = self.int_constant("pads", pads);
        self.node("Pad", &[x, &pads], vec![string("mode", "reflect")])
    }

    pub(crate) fn zero_pad(&mut self, x: &str, pads: &[i64]) -> String {
        let pads = self.int_constant("pads", pads);
        self.node("Pad", &[x, &pads], vec![string("mode", "constant")])
    }

    pub(crate) fn conv(&mut self, x: &str, conv: FoldedConv, dilation: i64) -> String {
        let spatial = conv.weight.dims.len() - 2;
        let out_channels = conv.weight.dims[0];
        let kernel: Vec<i64> = conv.weight.dims[2..].iter().map(|&d| d as i64).collect();
        let w = self.float_constant("w", &conv.weight.dims, conv.weight.values);
        let b = self.float_constant("b", &[out_channels], conv.bias);
        self.node(
            "Conv",
            &[x, &w, &b],
            vec![
                ints("kernel_shape", &kernel),
                ints("dilations", &vec![dilation; spatial]),
            ],
        )
    }

    pub(crate) fn relu(&mut self, x: &str) -> String {
        self.node("Relu", &[x], vec![])
    }

    pub(crate) fn transpose(&mut self, x: &str, perm: &[i64]) -> String {
        self.node("Transpose", &[x], vec![ints("perm", perm)])
    }

    pub(crate) fn reshape(&mut self, x: &str, shape: &[i64]) -> String {
        let shape = self.int_constant("shape", shape);
        self.node("Reshape", &[x, &shape], vec![])
    }

    pub(crate) fn rename_output(&mut self, from: &str, to: &str) {
        if let Some(node) = self
            .nodes
            .iter_mut()
            .find(|n| n.output.first().is_some_and(|o| o == from))
        {
            node.output = vec![to.to_string()];
        }
    }
}

pub(crate) fn value_info(name: &str, dims: &[&str]) -> pb::ValueInfoProto {
    use pb::tensor_shape_proto::{Dimension, dimension::Value};
    let dim = dims
        .iter()
        .map(|d| Dimension {
            value: Some(match d.parse::<i64>() {
                Ok(v) => Value::DimValue(v),
                Err(_) => Value::DimParam(d.to_string()),
            }),
            ..Default::default()
        })
        .collect();
    pb::ValueInfoProto {
        name: name.to_string(),
        r#type: Some(pb::TypeProto {
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type: pb::tensor_proto::DataType::Float as i32,
                shape: Some(pb::TensorShapeProto { dim }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// The model around `graph`: [`OPSET`], conductor-train as its producer, `doc` as its
/// description.
pub(crate) fn model_proto(graph: pb::GraphProto, doc: &str) -> pb::ModelProto {
    pb::ModelProto {
        ir_version: 8,
        opset_import: vec![pb::OperatorSetIdProto {
            domain: String::new(),
            version: OPSET,
        }],
        producer_name: "conductor-train".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        doc_string: doc.into(),
        graph: Some(graph),
        ..Default::default()
    }
}

/// Writes `model` to `path`.
pub(crate) fn write_model(model: &pb::ModelProto, path: &Path) -> Result<(), ExportError> {
    std::fs::write(path, model.encode_to_vec()).map_err(|source| ExportError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// The largest absolute difference between tract's output `got` and burn's `expected`.
pub(crate) fn max_abs_difference(got: &[f32], expected: &[f32]) -> anyhow::Result<f32> {
    anyhow::ensure!(
        got.len() == expected.len(),
        "tract gave {} values, burn {}",
        got.len(),
        expected.len()
    );
    Ok(got
        .iter()
        .zip(expected)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max))
}
