//! The listening stage's thread: audio to stamped keypoint frames for the control loop.
//!
//! A file is read ahead ([`file`]); live input, a microphone or a file played in real time, is
//! captured through its ring ([`live`]).

mod file;
mod live;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

use conductor_models::beats::BeatTrack;

use crate::inference::KeypointStream;

pub use file::start_file;
pub use live::{LiveInput, LiveStageError, start_live};

/// What the stage measured.
#[derive(Clone, Debug, Default)]
pub struct StageTimings {
    /// Inference of each 30 Hz frame, s.
    pub inference_s: Vec<f64>,
    /// Live input: from the last sample each frame needed being captured to the frame being
    /// ready, s.
    pub processing_s: Vec<f64>,
    /// Samples the input ring could not hold (live input).
    pub overrun_samples: u64,
    /// Samples the input device gave that were not numbers, heard as silence (live input).
    pub non_finite_samples: u64,
    /// The file's beats as tracked for the lock (`sync.mode = "beats"`).
    pub tracked_beats: Option<BeatTrack>,
}

/// The running stage.
pub struct Stage {
    thread: JoinHandle<StageTimings>,
    done: Arc<AtomicBool>,
}

impl Stage {
    /// Asks the stage to stop and waits for it.
    pub fn finish(self) -> StageTimings {
        self.done.store(true, Ordering::Relaxed);
        self.thread.join().unwrap_or_default()
    }
}

pub(super) fn timings(
    listener: &dyn KeypointStream,
    processing_s: Vec<f64>,
    overruns: u64,
) -> StageTimings {
    StageTimings {
        inference_s: listener.inference_s().to_vec(),
        processing_s,
        overrun_samples: overruns,
        non_finite_samples: 0,
        tracked_beats: None,
    }
}
