//! Properties of the feature extractor that hold for any audio.

use conductor_models::MelExtractor;
use conductor_models::contract::{HOP_SAMPLES, N_MELS, SAMPLE_RATE_HZ, mel_frames_for_samples};
use rand::{Rng, SeedableRng};

#[test]
fn features_are_invariant_to_gain() {
    // ref=max makes the features relative to the file's peak: a quieter copy gives the same
    // features, until the quiet parts fall under the 1e-10 floor.
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let samples: Vec<f32> = (0..SAMPLE_RATE_HZ as usize * 2)
        .map(|_| rng.random_range(-0.5..0.5))
        .collect();
    let quiet: Vec<f32> = samples.iter().map(|v| v * 0.1).collect();
    let mut mel = MelExtractor::new();
    let a = mel.extract(&samples).expect("features");
    let b = mel.extract(&quiet).expect("features");
    let worst = a
        .as_flat()
        .iter()
        .zip(b.as_flat())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-5, "gain changed the features by {worst}");
}

#[test]
fn stft_frames_are_centred_on_hops() {
    // An impulse at sample 256·k shows up first in the frames whose window covers it.
    let mut samples = vec![0.0f32; SAMPLE_RATE_HZ as usize];
    let k = 40;
    samples[k * HOP_SAMPLES] = 1.0;
    let mut mel = MelExtractor::new();
    let power = mel.power_spectrogram(&samples);
    let frames = power.len() / N_MELS;
    assert_eq!(frames, 1 + samples.len() / HOP_SAMPLES);
    let energy: Vec<f32> = power.chunks_exact(N_MELS).map(|f| f.iter().sum()).collect();
    let loudest = energy
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, _)| i);
    assert_eq!(
        loudest,
        Some(k),
        "the frame centred on the impulse is the loudest"
    );
    // A 2048-sample window spans 8 hops: frames further than 4 hops away see nothing.
    assert_eq!(energy[k - 5], 0.0);
    assert_eq!(energy[k + 5], 0.0);
    assert_eq!(mel_frames_for_samples(samples.len()), 90);
}
