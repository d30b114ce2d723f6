//! Beat tracking in the runtime: the beat network's activations (tract) followed by the
//! bar-pointer trackers of [`conductor_models::beats`], for whole files and for streams.

pub mod network;

use std::path::Path;

use conductor_models::MelSpectrogram;
use conductor_models::beats::{
    Activation, BeatEstimate, BeatTrack, Evidence, OnlineTracker, StateSpace, TempoRange,
    onset_activations, track_offline_activations, track_online_activations,
};
use conductor_models::contract::N_MELS;

pub use network::{BeatNetwork, BeatNetworkError, BeatNetworkStream};

use crate::inference::model_file::{Bundled, ModelFile};

/// The bundled beat network (causal).
pub fn bundled_network() -> ModelFile {
    ModelFile::Bundled(Bundled::BeatNetwork)
}

/// The trackers on the activations chosen: the onset function, or a beat network's, over a
/// range of tempi.
pub struct Tracker {
    /// The causal network and its file, when a network's activations are followed: the
    /// causal tracker's, live and on files.
    network: Option<(BeatNetwork, ModelFile)>,
    /// The network the offline tracker follows, where it is another one: one that hears past
    /// each beat ([`BeatNetwork::lookahead_frames`]).
    offline_network: Option<BeatNetwork>,
    /// The states the trackers search: what the activations are, and the tempi.
    space: StateSpace,
}

impl Tracker {
    /// The trackers on the onset function (no network), over their own tempo range.
    pub fn onsets() -> Self {
        Self {
            network: None,
            offline_network: None,
            space: StateSpace::with_evidence(Evidence::Onsets),
        }
    }

    /// The trackers on the activations of the beat network `model`, over their own tempo
    /// range. A causal network serves both trackers; one that hears past each beat
    /// ([`BeatNetwork::lookahead_frames`]) serves the offline tracker, and the bundled causal
    /// network the causal tracker.
    pub fn network(model: impl Into<ModelFile>) -> Result<Self, BeatNetworkError> {
        let model = model.into();
        let network = BeatNetwork::load(model.clone())?;
        let (causal, offline) = if network.lookahead_frames() == 0 {
            ((network, model), None)
        } else {
            let bundled = bundled_network();
            (
                (BeatNetwork::load(bundled.clone())?, bundled),
                Some(network),
            )
        };
        Ok(Self {
            network: Some(causal),
            offline_network: offline,
            space: StateSpace::with_evidence(Evidence::Network),
        })
    }

    /// The trackers on the activations `evidence` names, over `range`: for
    /// [`Evidence::Network`], the beat network in `network` (ONNX, as `conductor-train
    /// export-beats` writes it: see [`Tracker::network`]) or, without it, the bundled one. A
    /// network file given with [`Evidence::Onsets`] is refused rather than ignored.
    pub fn load(
        evidence: Evidence,
        network: Option<&Path>,
        range: TempoRange,
    ) -> Result<Self, BeatNetworkError> {
        let tracker = match (evidence, network) {
            (Evidence::Onsets, None) => Self::onsets(),
            (Evidence::Onsets, Some(path)) => {
                return Err(BeatNetworkError::NotFollowed {
                    path: path.to_path_buf(),
                });
            }
            (Evidence::Network, path) => {
                Self::network(ModelFile::from_arg(path, Bundled::BeatNetwork))?
            }
        };
        Ok(tracker.within(range))
    }

    /// The same trackers over the tempi of `range` only.
    pub fn within(self, range: TempoRange) -> Self {
        let space = StateSpace::with_range(self.space.evidence, range);
        Self { space, ..self }
    }

    /// Every frame's activation of the piece, as the causal tracker hears them.
    fn activations(&self, mel: &MelSpectrogram) -> Result<Vec<Activation>, BeatNetworkError> {
        match &self.network {
            Some((network, _)) => network.activations(mel),
            None => Ok(onset_activations(mel)),
        }
    }

    /// Every frame's activation of the piece, as the offline tracker hears them.
    fn offline_activations(
        &self,
        mel: &MelSpectrogram,
    ) -> Result<Vec<Activation>, BeatNetworkError> {
        match &self.offline_network {
            Some(network) => network.activations(mel),
            None => self.activations(mel),
        }
    }

    /// The beats of a whole piece, offline (Viterbi over the whole piece).
    pub fn offline(&self, mel: &MelSpectrogram) -> Result<BeatTrack, BeatNetworkError> {
        Ok(track_offline_activations(
            &self.offline_activations(mel)?,
            &self.space,
        ))
    }

    /// The beats of a whole piece as the causal tracker reports them frame by frame, and its
    /// estimate after every frame.
    pub fn online(
        &self,
        mel: &MelSpectrogram,
    ) -> Result<(BeatTrack, Vec<BeatEstimate>), BeatNetworkError> {
        Ok(track_online_activations(
            &self.activations(mel)?,
            &self.space,
        ))
    }

    /// A stream of the same trackers that has heard nothing.
    pub fn stream(&self) -> Result<TrackerStream, BeatNetworkError> {
        let space = self.space.clone();
        Ok(match &self.network {
            Some((_, model)) => {
                TrackerStream::Network(Box::new(BeatStream::with_space(model.clone(), space)?))
            }
            None => TrackerStream::Onsets(Box::new(
                conductor_models::beats::BeatStream::with_space(space),
            )),
        })
    }
}

/// A [`Tracker`]'s stream, frame by frame.
pub enum TrackerStream {
    /// The onset function and the causal tracker.
    Onsets(Box<conductor_models::beats::BeatStream>),
    /// The streamed network and the causal tracker (both boxed: their states differ in size
    /// by kilobytes).
    Network(Box<BeatStream>),
}

impl TrackerStream {
    /// The next 90 Hz frame's bands ([`N_MELS`], highest first): the frame's activation and
    /// what the tracker knows after it.
    pub fn push(
        &mut self,
        bands: &[f32; N_MELS],
    ) -> Result<(Activation, BeatEstimate), BeatNetworkError> {
        match self {
            TrackerStream::Onsets(stream) => Ok(stream.push(bands)),
            TrackerStream::Network(stream) => stream.push(bands),
        }
    }

    /// The states the stream's tracker searches.
    pub fn space(&self) -> &StateSpace {
        match self {
            TrackerStream::Onsets(stream) => stream.space(),
            TrackerStream::Network(stream) => stream.tracker.space(),
        }
    }
}

/// Beat tracking of a stream, frame by frame: the streamed network and the causal tracker.
pub struct BeatStream {
    network: BeatNetworkStream,
    tracker: OnlineTracker,
}

impl BeatStream {
    /// A stream on the beat network `model` that has heard nothing.
    pub fn new(model: impl Into<ModelFile>) -> Result<Self, BeatNetworkError> {
        Self::with_space(model, StateSpace::with_evidence(Evidence::Network))
    }

    /// A stream on the beat network `model` whose tracker searches `space`, that has heard
    /// nothing.
    pub fn with_space(
        model: impl Into<ModelFile>,
        space: StateSpace,
    ) -> Result<Self, BeatNetworkError> {
        Ok(Self {
            network: BeatNetworkStream::load(model)?,
            tracker: OnlineTracker::with_space(space),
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
