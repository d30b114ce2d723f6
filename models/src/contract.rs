//! Rates and shapes of the network's input and output, fixed by the official M²S-GAN code.

/// Sample rate the features are computed at, in Hz (librosa's default).
pub const SAMPLE_RATE_HZ: u32 = 22_050;
/// STFT window length and FFT size, in samples.
pub const N_FFT: usize = 2048;
/// STFT hop, in samples (22 050 / 256 ≈ 86.13 frames per second).
pub const HOP_SAMPLES: usize = 256;
/// Number of mel bands.
pub const N_MELS: usize = 128;
/// Rate of the mel frames fed to the network, in Hz (after resizing the time axis).
pub const MEL_FRAME_HZ: u32 = 90;
/// Rate of the keypoint frames the network emits, in Hz.
pub const MOTION_FRAME_HZ: u32 = 30;
/// Mel frames per motion frame (the music encoder's time stride).
pub const MEL_FRAMES_PER_MOTION_FRAME: usize = (MEL_FRAME_HZ / MOTION_FRAME_HZ) as usize;
/// Dimension of the generator's noise vector; one vector is drawn per second of music.
pub const NOISE_DIM: usize = 8;
/// Values per keypoint frame: (x, y) for each of the 13 joints.
pub const MOTION_VALUES_PER_FRAME: usize = 2 * firmware_shared::KEYPOINT_COUNT;

/// Number of 90 Hz mel frames for `samples` samples at [`SAMPLE_RATE_HZ`], as the official code
/// computes it: `int(len / sr * 90)`.
pub fn mel_frames_for_samples(samples: usize) -> usize {
    (samples as f64 / SAMPLE_RATE_HZ as f64 * MEL_FRAME_HZ as f64) as usize
}
