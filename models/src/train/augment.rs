//! Making rendered music sound like other rooms, microphones and gains, on the features
//! themselves (levels in dB below the reference), so that one rendered piece serves many
//! conditions. The beat network and the generator's stages train on it.

use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::contract::{MEL_FRAME_HZ, N_MELS};

/// The features span this many dB below their reference (a value of 0).
pub(super) const FEATURE_RANGE_DB: f32 = 80.0;

/// [`room`] on features (`frames` × 128 values in 0–1, as `mel.npy` holds them), in place.
pub(super) fn features(mel: &mut [f32], frames: usize, rng: &mut impl Rng) {
    for v in mel.iter_mut() {
        *v = FEATURE_RANGE_DB * (*v - 1.0);
    }
    room(mel, frames, rng);
    for v in mel.iter_mut() {
        *v = (*v / FEATURE_RANGE_DB + 1.0).clamp(0.0, 1.0);
    }
}

/// Makes `db` (`frames` × 128 levels in dB, highest band first) sound like another room,
/// microphone and gain, each with probability ½.
pub(super) fn room(db: &mut [f32], frames: usize, rng: &mut impl Rng) {
    let fps = MEL_FRAME_HZ as f32;
    let power = |d: f32| 10f32.powf(d / 10.0);
    let level = |p: f32| 10.0 * p.max(1e-12).log10();
    if rng.random_bool(0.5) {
        // Reverberation: a tail of 0.3–2 s (60 dB) added to each band's power.
        let rt60 = rng.random_range(0.3f32..2.0);
        let keep = (-6.9 / (rt60 * fps)).exp();
        let wet = rng.random_range(0.2f32..1.5);
        for b in 0..N_MELS {
            let mut tail = 0.0;
            for t in 0..frames {
                let p = power(db[t * N_MELS + b]);
                tail = keep * tail + (1.0 - keep) * p;
                db[t * N_MELS + b] = level(p + wet * tail);
            }
        }
    }
    if rng.random_bool(0.5) {
        // Colour: a tilt of ±12 dB across the bands and a bump of ±9 dB somewhere.
        let tilt = rng.random_range(-12.0f32..12.0);
        let bump = rng.random_range(-9.0f32..9.0);
        let centre = rng.random_range(0.0f32..N_MELS as f32);
        let width = rng.random_range(5.0f32..30.0);
        for t in 0..frames {
            for b in 0..N_MELS {
                let x = b as f32 / (N_MELS - 1) as f32 - 0.5;
                let z = (b as f32 - centre) / width;
                db[t * N_MELS + b] += tilt * x + bump * (-0.5 * z * z).exp();
            }
        }
    }
    if rng.random_bool(0.5) {
        // Background noise 30–70 dB under the reference, fluctuating by ±30 % per frame.
        let floor = power(rng.random_range(-70.0f32..-30.0));
        let slope = rng.random_range(-10.0f32..10.0);
        let jitter = Normal::new(1.0f32, 0.3).unwrap_or_else(|_| unreachable!());
        for t in 0..frames {
            for b in 0..N_MELS {
                let x = b as f32 / (N_MELS - 1) as f32 - 0.5;
                let noise = floor * power(slope * x) * jitter.sample(rng).max(0.0);
                let slot = &mut db[t * N_MELS + b];
                *slot = level(power(*slot) + noise);
            }
        }
    }
    if rng.random_bool(0.5) {
        let gain = rng.random_range(-6.0f32..6.0);
        db.iter_mut().for_each(|d| *d += gain);
    }
}
