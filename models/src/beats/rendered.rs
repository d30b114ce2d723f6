//! A piece with known beats, rendered: for checking beat trackers against the truth.

use crate::contract::SAMPLE_RATE_HZ;

/// Mono samples at [`SAMPLE_RATE_HZ`], `seconds` long: on each of `beats_s` a melody note and
/// a C major chord (plucked: 2 ms attack, exponential decay), a softer note halfway to the next
/// beat, the bass G on every `beats_per_bar`-th beat, and a quiet held chord throughout (so the
/// music is never silent between notes).
pub fn render_beats(beats_s: &[f64], beats_per_bar: usize, seconds: f64) -> Vec<f32> {
    let rate = f64::from(SAMPLE_RATE_HZ);
    let mut audio = vec![0.0f32; (seconds * rate) as usize];
    let mut note = |start_s: f64, hz: f64, gain: f64, decay_s: f64| {
        let start = (start_s * rate) as usize;
        for (k, sample) in audio
            .iter_mut()
            .skip(start)
            .take((4.0 * decay_s * rate) as usize)
            .enumerate()
        {
            let t = k as f64 / rate;
            let envelope = gain * (-t / decay_s).exp() * (t / 0.002).min(1.0);
            let tone: f64 = (1..=6)
                .map(|h| (2.0 * std::f64::consts::PI * hz * h as f64 * t).sin() / h as f64)
                .sum();
            *sample += (envelope * tone) as f32;
        }
    };
    let melody = [392.0, 440.0, 494.0, 523.0, 587.0, 523.0, 494.0, 440.0];
    for (j, b) in beats_s.iter().enumerate() {
        note(*b, melody[j % melody.len()], 0.25, 0.15);
        for hz in [130.8, 164.8, 196.0] {
            note(*b, hz, 0.12, 0.2);
        }
        if j % beats_per_bar.max(1) == 0 {
            note(*b, 98.0, 0.35, 0.4);
        }
        if let Some(next) = beats_s.get(j + 1) {
            note(0.5 * (b + next), melody[(j + 3) % melody.len()], 0.08, 0.1);
        }
    }
    // A held chord, so that the music is never silent between notes.
    let chord = [261.6, 329.6, 392.0];
    for (k, sample) in audio.iter_mut().enumerate() {
        let t = k as f64 / rate;
        let pad: f64 = chord
            .iter()
            .map(|hz| (2.0 * std::f64::consts::PI * hz * t).sin())
            .sum();
        *sample += (0.02 * pad) as f32;
    }
    audio
}

/// Clicks (5 ms of a 2 kHz tone) every `interval_s` from 0.25 s, `seconds` long, mono at
/// [`SAMPLE_RATE_HZ`]: a beat too fast or too slow to conduct, for the trackers' bad-input
/// checks.
pub fn render_clicks(interval_s: f64, seconds: f64) -> Vec<f32> {
    let rate = f64::from(SAMPLE_RATE_HZ);
    let mut audio = vec![0.0f32; (seconds * rate) as usize];
    let mut t = 0.25;
    while t < seconds && interval_s > 0.0 {
        let start = (t * rate) as usize;
        for (k, s) in audio
            .iter_mut()
            .skip(start)
            .take((0.005 * rate) as usize)
            .enumerate()
        {
            *s = (0.8 * (2.0 * std::f64::consts::PI * 2000.0 * k as f64 / rate).sin()) as f32;
        }
        t += interval_s;
    }
    audio
}

/// White noise in ±0.5, `seconds` long at [`SAMPLE_RATE_HZ`] (a fixed linear congruential
/// sequence, so every run hears the same): music without a beat.
pub fn render_noise(seconds: f64) -> Vec<f32> {
    let mut state = 12345u32;
    (0..(seconds * f64::from(SAMPLE_RATE_HZ)) as usize)
        .map(|_| {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 8) as f32 / (1u32 << 24) as f32 - 0.5
        })
        .collect()
}

/// Two sine tones (220 and 277.2 Hz, 0.2 each) held for `seconds` at [`SAMPLE_RATE_HZ`]: a
/// chord with no onset after its first.
pub fn render_held_chord(seconds: f64) -> Vec<f32> {
    let rate = SAMPLE_RATE_HZ as f32;
    (0..(seconds * f64::from(SAMPLE_RATE_HZ)) as usize)
        .map(|k| {
            let t = k as f32 / rate;
            0.2 * ((2.0 * std::f32::consts::PI * 220.0 * t).sin()
                + (2.0 * std::f32::consts::PI * 277.2 * t).sin())
        })
        .collect()
}
