//! Beat tracking in the runtime: the beat network's activations (tract) followed by the
//! bar-pointer trackers of [`conductor_models::beats`], for whole files and for streams.

pub mod network;

use conductor_models::MelSpectrogram;
use conductor_models::beats::{
    Activation, BeatEstimate, BeatTrack, Evidence, OnlineTracker, StateSpace,
    track_offline_activations, track_online_activations,
};
use conductor_models::contract::N_MELS;

pub use network::{BeatNetwork, BeatNetworkError, BeatNetworkStream};

use crate::inference::model_file::{Bundled, ModelFile};

/// The bundled beat network.
pub fn bundled_network() -> ModelFile {
    ModelFile::Bundled(Bundled::BeatNetwork)
}

/// The beats of a whole piece, offline (Viterbi over the whole piece, see
/// [`track_offline_activations`]).
pub fn track_offline(
    network: &BeatNetwork,
    mel: &MelSpectrogram,
) -> Result<BeatTrack, BeatNetworkError> {
    Ok(track_offline_activations(
        &network.activations(mel)?,
        Evidence::Network,
    ))
}

/// The beats of a whole piece as the causal tracker reports them frame by frame, and its
/// estimate after every frame.
pub fn track_online(
    network: &BeatNetwork,
    mel: &MelSpectrogram,
) -> Result<(BeatTrack, Vec<BeatEstimate>), BeatNetworkError> {
    Ok(track_online_activations(
        &network.activations(mel)?,
        Evidence::Network,
    ))
}

/// Beat tracking of a stream, frame by frame: the streamed network and the causal tracker.
pub struct BeatStream {
    network: BeatNetworkStream,
    tracker: OnlineTracker,
}

impl BeatStream {
    /// A stream on the beat network `model` that has heard nothing.
    pub fn new(model: impl Into<ModelFile>) -> Result<Self, BeatNetworkError> {
        Ok(Self {
            network: BeatNetworkStream::load(model)?,
            tracker: OnlineTracker::with_space(StateSpace::with_evidence(Evidence::Network)),
        })
    }

    /// The next 90 Hz frame's bands ([`N_MELS`], highest first): the frame's activation and
    /// what the tracker knows after it.
    pub fn push(
        &mut self,
        bands: &[f32; N_MELS],
    ) -> Result<(Activation, BeatEstimate), BeatNetworkError> {
        let activation = self.network.push(bands)?;
        Ok((activation, self.tracker.push(activation)))
    }
}
