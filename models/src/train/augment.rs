//! Making rendered music sound like other rooms, microphones and gains (and, for the beat
//! network, like slower instruments), on the features themselves (levels in dB below the
//! reference), so that one rendered piece serves many conditions. The beat network and the
//! generator's stages train on it.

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

/// With probability ½, makes every note of `db` (`frames` × 128 levels in dB) speak as slowly
/// as a bowed string or a pad: each band's power rises towards the music's with a time constant
/// of 20–150 ms, and falls with it at once. The beats stay where the notes begin, so a network
/// learns that a slow swell's beat is at its start, not where its flux peaks (FluidR3's strings
/// made the onset trackers 0.2 s late).
pub(super) fn slow_attacks(db: &mut [f32], frames: usize, rng: &mut impl Rng) {
    if !rng.random_bool(0.5) {
        return;
    }
    let rise_s = rng.random_range(0.02f32..0.15);
    let follow = 1.0 - (-1.0 / (rise_s * MEL_FRAME_HZ as f32)).exp();
    for b in 0..N_MELS {
        // The window starts where the music already sounds.
        let mut heard = db.get(b).copied().unwrap_or(0.0);
        for t in 0..frames {
            let slot = &mut db[t * N_MELS + b];
            heard = if *slot > heard {
                // The swell follows the power, then back to dB.
                let (p, h) = (10f32.powf(*slot / 10.0), 10f32.powf(heard / 10.0));
                10.0 * (h + follow * (p - h)).max(1e-12).log10()
            } else {
                *slot
            };
            *slot = heard;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn slow_attacks_delay_each_rise_and_keep_each_fall() {
        // Every band: silence, a note 20 dB under the reference for 0.5 s, then silence.
        let frames = 135;
        let level = |t: usize| {
            if (45..90).contains(&t) {
                -20.0f32
            } else {
                -80.0
            }
        };
        let clean: Vec<f32> = (0..frames * N_MELS).map(|i| level(i / N_MELS)).collect();
        let slowed = (0..64u64)
            .find_map(|seed| {
                let mut db = clean.clone();
                slow_attacks(&mut db, frames, &mut ChaCha8Rng::seed_from_u64(seed));
                (db != clean).then_some(db)
            })
            .expect("half the windows are slowed");
        let at = |t: usize| slowed[t * N_MELS + 7];
        // Before the note and after it, nothing moves; the note starts lower and swells.
        assert_eq!(at(44), -80.0);
        assert_eq!(at(90), -80.0);
        assert!(at(45) < -21.0, "the first frame is already {}", at(45));
        assert!((45..89).all(|t| at(t + 1) >= at(t)));
        // The slowest rise (150 ms) has come within 0.5 dB of the note 0.4 s into it.
        assert!(at(81) > -20.5, "{}", at(81));
    }
}
