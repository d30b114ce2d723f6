//! Widening a trained beat network without changing what it computes (Chen, Goodfellow &
//! Shlens' Net2Net, 2016, in the form a residual network allows), so that a wider network can
//! go on from a narrower one's training rather than start again.
//!
//! Every convolution of the wide network keeps the narrow one's weights from its old input
//! channels to its old output channels, takes nothing from the new input channels into the old
//! output channels (those weights are 0), and keeps its fresh weights into the new output
//! channels. So the old channels of the residual stream carry what they carried, the new ones
//! carry something of their own, and the outputs, which read only the old channels, are the
//! narrow network's exactly. The zeros are ordinary weights: the first step of training gives
//! the outputs a gradient towards the new channels, and from then on the new channels learn.

use burn::module::Param;
use burn::nn::conv::Conv1d;
use burn::tensor::{Device, Tensor, TensorData};

use super::BeatNetwork;

/// Why a network could not be widened.
#[derive(Debug, thiserror::Error)]
pub enum WidenError {
    /// The width asked for is not wider.
    #[error("a network of {from} channels cannot be widened to {to}")]
    Narrower {
        /// The network's channels.
        from: usize,
        /// The channels asked for.
        to: usize,
    },
    /// A weight's values could not be read.
    #[error("reading the weights of {layer}: {message}")]
    Weights {
        /// The layer's name.
        layer: String,
        /// What went wrong.
        message: String,
    },
}

/// `net` widened to `channels` hidden channels: the same outputs for every input, the new
/// channels' own weights freshly drawn on `device`.
pub fn widened(
    net: &BeatNetwork,
    channels: usize,
    device: &Device,
) -> Result<BeatNetwork, WidenError> {
    let from = net.channels();
    if channels < from {
        return Err(WidenError::Narrower { from, to: channels });
    }
    let mut wide = BeatNetwork::with_channels(channels, device);
    wide.input = merged("input", &net.input, &wide.input, device)?;
    for (i, (old, new)) in net.blocks.iter().zip(wide.blocks.iter_mut()).enumerate() {
        *new = merged(&format!("blocks.{i}"), old, new, device)?;
    }
    wide.output = merged("output", &net.output, &wide.output, device)?;
    wide.tempo_hidden = merged(
        "tempo_hidden",
        &net.tempo_hidden,
        &wide.tempo_hidden,
        device,
    )?;
    wide.tempo = merged("tempo", &net.tempo, &wide.tempo, device)?;
    Ok(wide)
}

/// `wide` with `narrow`'s weights between the channels both have, and 0 from the channels only
/// `wide` has into those both have.
fn merged(
    layer: &str,
    narrow: &Conv1d,
    wide: &Conv1d,
    device: &Device,
) -> Result<Conv1d, WidenError> {
    let values = |data: TensorData| {
        data.try_to_vec::<f32>().map_err(|e| WidenError::Weights {
            layer: layer.to_owned(),
            message: format!("{e:?}"),
        })
    };
    let [old_out, old_in, kernel] = narrow.weight.val().dims();
    let [new_out, new_in, _] = wide.weight.val().dims();
    let old = values(narrow.weight.val().into_data())?;
    let mut weight = values(wide.weight.val().into_data())?;
    for o in 0..old_out {
        for i in 0..new_in {
            for k in 0..kernel {
                weight[(o * new_in + i) * kernel + k] = if i < old_in {
                    old[(o * old_in + i) * kernel + k]
                } else {
                    0.0
                };
            }
        }
    }
    let mut conv = wide.clone();
    conv.weight = Param::from_tensor(Tensor::from_data(
        TensorData::new(weight, [new_out, new_in, kernel]),
        device,
    ));
    if let (Some(old), Some(new)) = (&narrow.bias, &wide.bias) {
        let old = values(old.val().into_data())?;
        let mut bias = values(new.val().into_data())?;
        bias[..old_out].copy_from_slice(&old);
        conv.bias = Some(Param::from_tensor(Tensor::from_data(
            TensorData::new(bias, [new_out]),
            device,
        )));
    }
    Ok(conv)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::beat_network::OUTPUTS;
    use crate::contract::N_MELS;

    #[test]
    fn a_widened_network_computes_what_the_narrow_one_did() {
        let device = Device::default();
        let turn = crate::seed_for_test(&device, 11);
        let narrow = BeatNetwork::with_channels(8, &device);
        let wide = widened(&narrow, 12, &device).expect("widens");
        let mel = Tensor::<3>::random(
            [2, 300, N_MELS],
            burn::tensor::Distribution::Uniform(0.0, 1.0),
            &device,
        );
        drop(turn);
        assert_eq!(wide.channels(), 12);
        let logits = |net: &BeatNetwork| {
            net.logits(mel.clone())
                .into_data()
                .try_to_vec::<f32>()
                .unwrap()
        };
        let (before, after) = (logits(&narrow), logits(&wide));
        assert_eq!(before.len(), 2 * OUTPUTS * 300);
        let worst = before
            .iter()
            .zip(&after)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        let scale = before.iter().map(|a| a.abs()).fold(0.0f32, f32::max);
        assert!(scale > 0.1, "the logits are not trivially 0 ({scale})");
        assert!(
            worst <= 1e-5 * scale.max(1.0),
            "the outputs moved by {worst}"
        );
        // The new channels carry something of their own: the residual stream's width is used.
        let hidden = |net: &BeatNetwork| {
            burn::tensor::activation::relu(crate::kernels::flex_ops::conv1d_module(
                &net.input,
                mel.clone().swap_dims(1, 2),
            ))
            .narrow(1, 8, 4)
            .abs()
            .sum()
            .into_scalar::<f32>()
        };
        assert!(hidden(&wide) > 0.0, "the new channels are silent");
        assert!(matches!(
            widened(&wide, 8, &device),
            Err(WidenError::Narrower { from: 12, to: 8 })
        ));
    }
}
