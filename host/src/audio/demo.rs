//! The bundled demo piece: J. S. Bach's chorale BWV 101.7 from music21's corpus (public
//! domain), rendered by the project's synthesiser with its beats known (provenance in
//! `models/README.md`). Compiled into the binary, so that `conductor conduct` works anywhere.

use std::path::Path;

use conductor_models::dataset::BeatTimes;

use crate::audio::{self, AudioError};

/// The demo's name, as messages give it.
pub const DEMO_NAME: &str = "bach-bwv101.7.flac (bundled demo)";

const AUDIO: &[u8] = include_bytes!("../../../models/demo/bach-bwv101.7.flac");
const BEATS: &str = include_str!("../../../models/demo/bach-bwv101.7.beats.json");

/// The demo's samples at the feature rate and its beats, s.
pub fn demo() -> Result<(Vec<f32>, Vec<f64>), AudioError> {
    let label = Path::new(DEMO_NAME);
    let samples = audio::to_feature_rate(audio::decode_bytes(AUDIO, label)?, label)?;
    // Checked by the test below; an empty list would only leave the beat report out.
    let beats = serde_json::from_str::<BeatTimes>(BEATS).map_or_else(|_| Vec::new(), |b| b.beats);
    Ok((samples, beats))
}

/// The demo's downbeats, s (the first beat of every bar).
pub fn demo_downbeats() -> Vec<f64> {
    serde_json::from_str::<BeatTimes>(BEATS).map_or_else(|_| Vec::new(), |b| b.downbeats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_demo_decodes_with_its_beats() {
        let (samples, beats) = demo().expect("the bundled demo decodes");
        let seconds = samples.len() as f64 / 22_050.0;
        assert!((31.0..33.0).contains(&seconds), "{seconds} s");
        assert_eq!(beats.len(), 48);
        assert!(
            beats
                .windows(2)
                .all(|w| (w[1] - w[0] - 2.0 / 3.0).abs() < 1e-3)
        );
        let peak = samples.iter().fold(0.0f32, |m, s| m.max(s.abs()));
        assert!(peak > 0.1, "the demo is silent ({peak})");
    }
}
