//! The beat network: a small causal temporal convolution network (after Böck & Davies' TCN beat
//! tracker, 2019/2020) that reads the generator's own 90 Hz mel frames and says, for every
//! frame, how likely it is to hold a beat and a downbeat, and how likely each tempo is (a
//! [`TempoBelief`](crate::beats::tempo::TempoBelief), which steers the trackers to the beat's
//! metrical level).
//!
//! Causal throughout (every convolution is zero-padded in the past only), so that the same
//! weights run on a whole file and streamed frame by frame on the live path, with the same
//! result. An input convolution over three frames (where spectral flux comes from), then
//! [`BLOCKS`] residual blocks of a dilated convolution with dilations 1, 2, 4, …, and a 1×1 output
//! layer with sigmoids. The receptive field, [`RECEPTIVE_FIELD_FRAMES`] (≈ 11 s), holds several
//! bars at any tracked tempo, which is what lets the network tell beats from strong off-beats.

pub mod onnx;
mod widen;

pub use widen::{WidenError, widened};

use burn::module::Module;
use burn::nn::conv::{Conv1d, Conv1dConfig};
use burn::nn::{Dropout, DropoutConfig, PaddingConfig1d};
use burn::tensor::activation::{relu, sigmoid, softmax};
use burn::tensor::{Device, Tensor};

use crate::beats::tempo::TEMPO_BINS;
use crate::contract::N_MELS;
use crate::kernels::flex_ops::{conv1d_module, grouped_conv1d};

/// Channels of every hidden layer of a network made by [`BeatNetwork::new`] (the bundled one's).
pub const CHANNELS: usize = 32;
/// The hidden widths a module file is looked for at by [`BeatNetwork::load_file`].
pub const WIDTHS: [usize; 5] = [32, 48, 64, 96, 128];
/// Frames the input convolution spans (the frame and the two before it).
pub const INPUT_KERNEL: usize = 3;
/// Kernel size of the blocks' dilated convolutions.
pub const BLOCK_KERNEL: usize = 5;
/// Residual blocks; block `i` has dilation `2^i`.
pub const BLOCKS: usize = 8;
/// Frames of the past that one output frame depends on, itself included.
pub const RECEPTIVE_FIELD_FRAMES: usize = INPUT_KERNEL + (BLOCK_KERNEL - 1) * ((1 << BLOCKS) - 1);
/// Activations per frame: the beat and the downbeat.
pub const BEAT_OUTPUTS: usize = 2;
/// Outputs per frame: the beat and downbeat activations, then the tempo belief's bins.
pub const OUTPUTS: usize = BEAT_OUTPUTS + TEMPO_BINS;
/// Frames of the trunk's past whose tempo logits each frame's tempo belief averages: one every
/// [`TEMPO_POOL_SPACING`] frames. The trunk's features change with the phase of the beat; their
/// average over several beats does not. (So the tempo belief reaches
/// `(TEMPO_POOL_TAPS − 1) · TEMPO_POOL_SPACING` = 260 frames further back than
/// [`RECEPTIVE_FIELD_FRAMES`].)
pub const TEMPO_POOL_TAPS: usize = 27;
/// Frames between the averaged frames (27 taps 10 frames apart span 2.9 s).
pub const TEMPO_POOL_SPACING: usize = 10;
/// Dropout of the blocks while training.
const DROPOUT: f64 = 0.1;

/// The beat network.
#[derive(Module, Debug)]
pub struct BeatNetwork {
    /// Mel bands → hidden channels, over [`INPUT_KERNEL`] frames.
    pub input: Conv1d,
    /// The dilated residual blocks.
    pub blocks: Vec<Conv1d>,
    /// Hidden channels → beat and downbeat logits.
    pub output: Conv1d,
    /// Hidden channels → the tempo branch's hidden channels.
    pub tempo_hidden: Conv1d,
    /// The tempo branch's channels → the tempo bins' logits (then averaged over
    /// [`TEMPO_POOL_TAPS`] frames of the past).
    pub tempo: Conv1d,
    dropout: Dropout,
}

/// A causal convolution: zero padding of its whole reach before the sequence, none after.
fn causal(
    channels_in: usize,
    channels_out: usize,
    kernel: usize,
    dilation: usize,
    device: &Device,
) -> Conv1d {
    Conv1dConfig::new(channels_in, channels_out, kernel)
        .with_dilation(dilation)
        .with_padding(PaddingConfig1d::Explicit((kernel - 1) * dilation, 0))
        .init(device)
}

impl BeatNetwork {
    /// A freshly initialised network of [`CHANNELS`] hidden channels on `device`.
    pub fn new(device: &Device) -> Self {
        Self::with_channels(CHANNELS, device)
    }

    /// A freshly initialised network of `channels` hidden channels on `device`.
    pub fn with_channels(channels: usize, device: &Device) -> Self {
        Self {
            input: causal(N_MELS, channels, INPUT_KERNEL, 1, device),
            blocks: (0..BLOCKS)
                .map(|i| causal(channels, channels, BLOCK_KERNEL, 1 << i, device))
                .collect(),
            output: Conv1dConfig::new(channels, BEAT_OUTPUTS, 1).init(device),
            tempo_hidden: Conv1dConfig::new(channels, channels, 1).init(device),
            tempo: Conv1dConfig::new(channels, TEMPO_BINS, 1).init(device),
            dropout: DropoutConfig::new(DROPOUT).init(),
        }
    }

    /// Its hidden channels.
    pub fn channels(&self) -> usize {
        self.input.weight.val().dims()[0]
    }

    /// The network in a module file (`.bpk`) of any of the [`WIDTHS`]. With `partial`, a file
    /// that lacks some of the network's tensors loads too (a network saved before the tempo
    /// output: those keep fresh weights); every tensor of the file must still land in it.
    pub fn load_file(
        path: &std::path::Path,
        partial: bool,
        device: &Device,
    ) -> Result<Self, burn::store::RecordError> {
        let record = burn::store::ModuleRecord::load(path)?.allow_partial(partial);
        let mut failure = None;
        for channels in WIDTHS {
            match Self::with_channels(channels, device).try_load_record(record.clone()) {
                Ok(net) => return Ok(net),
                Err(e) => failure = Some(e),
            }
        }
        Err(failure.unwrap_or_else(|| burn::store::RecordError::Io("no width to try".into())))
    }

    /// `(N, T, 128)` mel frames → `(N, OUTPUTS, T)` logits: the beat, the downbeat, then the
    /// tempo bins.
    pub fn logits(&self, mel: Tensor<3>) -> Tensor<3> {
        let mut h = relu(conv1d_module(&self.input, mel.swap_dims(1, 2)));
        for block in &self.blocks {
            h = h.clone() + self.dropout.forward(relu(conv1d_module(block, h)));
        }
        let tempo = relu(conv1d_module(&self.tempo_hidden, h.clone()));
        let tempo = tempo_pool(conv1d_module(&self.tempo, tempo));
        Tensor::cat(vec![conv1d_module(&self.output, h), tempo], 1)
    }

    /// `(N, T, 128)` mel frames → `(N, T, OUTPUTS)`: the beat and downbeat activations in
    /// [0, 1], then the tempo bins' probabilities (summing to 1).
    pub fn forward(&self, mel: Tensor<3>) -> Tensor<3> {
        let logits = self.logits(mel);
        let [n, _, t] = logits.dims();
        let beats = sigmoid(logits.clone().slice([0..n, 0..BEAT_OUTPUTS, 0..t]));
        let tempo = softmax(logits.slice([0..n, BEAT_OUTPUTS..OUTPUTS, 0..t]), 1);
        Tensor::cat(vec![beats, tempo], 1).swap_dims(1, 2)
    }
}

/// Each bin's logits `(N, TEMPO_BINS, T)` averaged over the [`TEMPO_POOL_TAPS`] frames
/// [`TEMPO_POOL_SPACING`] apart up to each frame (the frames before the start count as 0).
fn tempo_pool(logits: Tensor<3>) -> Tensor<3> {
    let device = logits.device();
    let weight =
        Tensor::<3>::ones([TEMPO_BINS, 1, TEMPO_POOL_TAPS], &device) / TEMPO_POOL_TAPS as f32;
    let reach = (TEMPO_POOL_TAPS - 1) * TEMPO_POOL_SPACING;
    let bias = Tensor::zeros([TEMPO_BINS], &device);
    grouped_conv1d(
        logits,
        weight,
        bias,
        TEMPO_POOL_SPACING,
        TEMPO_BINS,
        [reach, 0],
    )
}

/// The weights of the tempo average as one convolution over all bins `(TEMPO_BINS, TEMPO_BINS,
/// TEMPO_POOL_TAPS)` flat (each bin averages itself only), for the ONNX graph.
pub(crate) fn tempo_pool_weights() -> Vec<f32> {
    let mut w = vec![0.0; TEMPO_BINS * TEMPO_BINS * TEMPO_POOL_TAPS];
    for k in 0..TEMPO_BINS {
        let at = (k * TEMPO_BINS + k) * TEMPO_POOL_TAPS;
        w[at..at + TEMPO_POOL_TAPS].fill(1.0 / TEMPO_POOL_TAPS as f32);
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_network_is_causal_and_its_reach_is_the_receptive_field() {
        let device = Device::default();
        let turn = crate::seed_for_test(&device, 3);
        let net = BeatNetwork::new(&device);
        let frames = RECEPTIVE_FIELD_FRAMES + 40;
        let mel = Tensor::<3>::random(
            [1, frames, N_MELS],
            burn::tensor::Distribution::Uniform(0.0, 1.0),
            &device,
        );
        drop(turn);
        // The logits, `(1, OUTPUTS, T)`, not the sigmoids: a far frame's reach through eight layers
        // of small random weights can be below one ulp of a saturating sigmoid.
        let logits = |mel: Tensor<3>| net.logits(mel).into_data().try_to_vec::<f32>().unwrap();
        // A frame set far outside the input's range, so that its effect is well above rounding.
        let loud_at = |frame: usize| {
            mel.clone().slice_assign(
                [0..1, frame..frame + 1, 0..N_MELS],
                Tensor::ones([1, 1, N_MELS], &device) * 1000.0,
            )
        };
        let before = logits(mel.clone());
        let last = frames - 1; // the beat logit of the last frame
        // Change the last frame: no earlier output may move.
        let after = logits(loud_at(frames - 1));
        for k in 0..OUTPUTS {
            for t in 0..frames - 1 {
                assert_eq!(
                    before[k * frames + t],
                    after[k * frames + t],
                    "output {k} frame {t}"
                );
            }
        }
        assert_ne!(before[last], after[last]);
        // The first frame of the receptive field reaches the last output; one frame earlier
        // would not.
        let moved = logits(loud_at(40));
        assert_ne!(moved[last], before[last]);
        let still = logits(loud_at(39));
        assert_eq!(still[last], before[last]);
    }
}
