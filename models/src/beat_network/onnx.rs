//! Writes the beat network as an ONNX graph that tract runs whole or streamed: input `mel`
//! `(1, T, 128)`, output `beats` `(1, T, 29)` (beat, downbeat, then the 27 tempo bins'
//! probabilities), `T` symbolic. Each causal
//! convolution is a zero `Pad` before the sequence and an unpadded `Conv`, which tract-pulse
//! streams without delay.
//!
//! A network trained to hear past each beat (`train-beats --lookahead-frames N`: its activation
//! of frame `t` comes out at frame `t + N`) says so in the file's metadata,
//! [`LOOKAHEAD_PROPERTY`] = `N`, so that the runtime reads its activations that much later,
//! and only for whole files.

use std::path::Path;

use burn::tensor::{Device, TensorData};
use tract_onnx::pb;

use super::{
    BLOCK_KERNEL, BeatNetwork, INPUT_KERNEL, OUTPUTS, TEMPO_POOL_SPACING, TEMPO_POOL_TAPS,
    tempo_pool_weights,
};
use crate::beats::tempo::TEMPO_BINS;
use crate::contract::N_MELS;
use crate::onnx_graph::{
    ExportError, FoldedConv, GraphBuilder, Weight, int, max_abs_difference, model_proto,
    value_info, write_model,
};

/// Name of the mel input.
pub const MEL_INPUT: &str = "mel";
/// Name of the activation output.
pub const BEATS_OUTPUT: &str = "beats";
/// Name of the time symbol (90 Hz frames).
pub const FRAMES_SYMBOL: &str = "T";
/// The metadata key of a network's lookahead (90 Hz frames, a decimal integer); a file
/// without it has none.
pub const LOOKAHEAD_PROPERTY: &str = "lookahead_frames";

/// Builds the ONNX model of `net`, whose activation of each frame comes out `lookahead_frames`
/// frames after it.
pub fn to_onnx(net: &BeatNetwork, lookahead_frames: usize) -> Result<pb::ModelProto, ExportError> {
    let mut g = GraphBuilder::default();
    let causal =
        |g: &mut GraphBuilder, x: &str, reach: usize| g.zero_pad(x, &[0, 0, reach as i64, 0, 0, 0]);
    let h = g.transpose(MEL_INPUT, &[0, 2, 1]);
    let h = causal(&mut g, &h, INPUT_KERNEL - 1);
    let h = g.conv(&h, FoldedConv::conv1d("input", &net.input, None)?, 1);
    let mut h = g.relu(&h);
    for (i, block) in net.blocks.iter().enumerate() {
        let padded = causal(&mut g, &h, (BLOCK_KERNEL - 1) * block.dilation);
        let conv = FoldedConv::conv1d(&format!("blocks.{i}"), block, None)?;
        let y = g.conv(&padded, conv, block.dilation as i64);
        let y = g.relu(&y);
        h = g.node("Add", &[&h, &y], vec![]);
    }
    let beats = g.conv(&h, FoldedConv::conv1d("output", &net.output, None)?, 1);
    let beats = g.node("Sigmoid", &[&beats], vec![]);
    let tempo = g.conv(
        &h,
        FoldedConv::conv1d("tempo_hidden", &net.tempo_hidden, None)?,
        1,
    );
    let tempo = g.relu(&tempo);
    let tempo = g.conv(&tempo, FoldedConv::conv1d("tempo", &net.tempo, None)?, 1);
    let tempo = causal(&mut g, &tempo, (TEMPO_POOL_TAPS - 1) * TEMPO_POOL_SPACING);
    let pool = FoldedConv {
        weight: Weight {
            dims: vec![TEMPO_BINS, TEMPO_BINS, TEMPO_POOL_TAPS],
            values: tempo_pool_weights(),
        },
        bias: vec![0.0; TEMPO_BINS],
    };
    let tempo = g.conv(&tempo, pool, TEMPO_POOL_SPACING as i64);
    let tempo = g.node("Softmax", &[&tempo], vec![int("axis", 1)]);
    let h = g.node("Concat", &[&beats, &tempo], vec![int("axis", 1)]);
    let out = g.transpose(&h, &[0, 2, 1]);
    g.rename_output(&out, BEATS_OUTPUT);
    let graph = pb::GraphProto {
        name: "conductor_beat_network".into(),
        node: g.nodes,
        initializer: g.initializers,
        input: vec![value_info(
            MEL_INPUT,
            &["1", FRAMES_SYMBOL, &N_MELS.to_string()],
        )],
        output: vec![value_info(
            BEATS_OUTPUT,
            &["1", FRAMES_SYMBOL, &OUTPUTS.to_string()],
        )],
        ..Default::default()
    };
    let mut model = model_proto(
        graph,
        "conductor's causal beat network. mel: (1, T, 128) M²S-GAN features at 90 Hz; beats: (1, T, 29) beat and downbeat activations in [0, 1], then the probabilities of 27 tempo bins 1/12 octave apart from 40 BPM; each frame's are those of the frame lookahead_frames before it (metadata; 0 if absent).",
    );
    if lookahead_frames > 0 {
        model.metadata_props.push(pb::StringStringEntryProto {
            key: LOOKAHEAD_PROPERTY.into(),
            value: lookahead_frames.to_string(),
        });
    }
    Ok(model)
}

/// Writes the ONNX model of `net` (its lookahead as [`to_onnx`] takes it) to `path`.
pub fn write_onnx(
    net: &BeatNetwork,
    lookahead_frames: usize,
    path: &Path,
) -> Result<(), ExportError> {
    write_model(&to_onnx(net, lookahead_frames)?, path)
}

/// Runs `net` with burn and the ONNX file at `path` with tract on the same `mel` (`(T, 128)`
/// flat), and returns the largest absolute difference of their activations.
pub fn max_difference_with_tract(
    net: &BeatNetwork,
    path: &Path,
    mel: &[f32],
) -> anyhow::Result<f32> {
    use tract_onnx::prelude::*;
    let frames = mel.len() / N_MELS;
    let input = burn::tensor::Tensor::<3>::from_data(
        TensorData::new(mel.to_vec(), [1, frames, N_MELS]),
        &Device::default(),
    );
    let expected: Vec<f32> = net
        .forward(input)
        .into_data()
        .try_to_vec::<f32>()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let model = tract_onnx::onnx()
        .model_for_path(path)?
        .into_optimized()?
        .into_runnable()?;
    let outputs = model.run(tvec![
        tract_onnx::prelude::Tensor::from_shape(&[1, frames, N_MELS], mel)?.into_tvalue()
    ])?;
    let view = outputs[0].try_as_plain_ram()?;
    max_abs_difference(view.as_slice::<f32>()?, &expected)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tract_runs_the_exported_network_as_burn_does() {
        let device = Device::default();
        let turn = crate::seed_for_test(&device, 5);
        let net = BeatNetwork::new(&device);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("beats.onnx");
        write_onnx(&net, 0, &path).unwrap();
        let mel: Vec<f32> = burn::tensor::Tensor::<2>::random(
            [700, N_MELS],
            burn::tensor::Distribution::Uniform(0.0, 1.0),
            &device,
        )
        .into_data()
        .try_to_vec()
        .unwrap();
        drop(turn);
        let worst = max_difference_with_tract(&net, &path, &mel).unwrap();
        assert!(worst < 1e-5, "burn and tract differ by {worst}");
    }

    #[test]
    fn a_lookahead_is_written_in_the_metadata_that_tract_reads() {
        let net = BeatNetwork::new(&Device::default());
        let property = |model: &pb::ModelProto| {
            model
                .metadata_props
                .iter()
                .find(|p| p.key == LOOKAHEAD_PROPERTY)
                .map(|p| p.value.clone())
        };
        assert_eq!(property(&to_onnx(&net, 0).unwrap()), None);
        assert_eq!(property(&to_onnx(&net, 72).unwrap()).as_deref(), Some("72"));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ahead.onnx");
        write_onnx(&net, 72, &path).unwrap();
        let model =
            tract_onnx::prelude::Framework::model_for_path(&tract_onnx::onnx(), &path).unwrap();
        let value = &model.properties[&format!("onnx.metadata_props.{LOOKAHEAD_PROPERTY}")];
        let view = value.try_as_plain_ram().unwrap();
        assert_eq!(view.as_slice::<String>().unwrap(), ["72".to_string()]);
    }
}
