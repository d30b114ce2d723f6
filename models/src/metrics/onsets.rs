//! How clearly music marks its beats: the features' spectral flux just after each beat against
//! the flux overall. Used to check rendered pieces against the beats they are said to have.

use crate::MelSpectrogram;
use crate::contract::{MEL_FRAME_HZ, N_MELS};

/// The mean, over beats, of the largest spectral flux in the three 90 Hz frames from each beat,
/// divided by the mean flux of all frames: about 1 when the beats are not where the music
/// changes, several times 1 when every beat has an onset. `None` without beats or frames.
pub fn beat_onset_contrast(mel: &MelSpectrogram, beats_s: &[f64]) -> Option<f64> {
    let values = mel.as_flat();
    let frames = mel.frames();
    // Positive change of every band from the frame before (the features are in [0, 1]).
    let flux = |t: usize| -> f64 {
        (0..N_MELS)
            .map(|b| f64::from((values[t * N_MELS + b] - values[(t - 1) * N_MELS + b]).max(0.0)))
            .sum()
    };
    if frames < 2 {
        return None;
    }
    let mean = (1..frames).map(flux).sum::<f64>() / (frames - 1) as f64;
    let on_beats: Vec<f64> = beats_s
        .iter()
        .map(|b| (b * f64::from(MEL_FRAME_HZ)).round() as usize)
        .filter(|&t| t >= 1 && t + 3 < frames)
        .map(|t| (t..t + 3).map(flux).fold(0.0, f64::max))
        .collect();
    if on_beats.is_empty() || mean <= 0.0 {
        return None;
    }
    Some(on_beats.iter().sum::<f64>() / on_beats.len() as f64 / mean)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clicks_on_the_beats_stand_out_and_elsewhere_do_not() {
        // A click (all bands up for one frame) every 45 frames (0.5 s) over 10 s.
        let frames = 900;
        let values: Vec<f32> = (0..frames)
            .flat_map(|t| std::iter::repeat_n(if t % 45 == 0 { 0.9 } else { 0.1 }, N_MELS))
            .collect();
        let mel = MelSpectrogram::from_flat(values).unwrap();
        let on: Vec<f64> = (0..20).map(|k| 0.5 * f64::from(k)).collect();
        let off: Vec<f64> = on.iter().map(|b| b + 0.25).collect();
        // The first frame has no flux: 19 clicks of flux 0.8 · 128 in 899 frames, and each of
        // the 19 beats after the first holds one: a contrast of 899 / 19.
        let contrast = beat_onset_contrast(&mel, &on).unwrap();
        assert!((contrast - 899.0 / 19.0).abs() < 1e-6, "{contrast}");
        assert_eq!(beat_onset_contrast(&mel, &off), Some(0.0));
        assert_eq!(beat_onset_contrast(&mel, &[]), None);
    }
}
