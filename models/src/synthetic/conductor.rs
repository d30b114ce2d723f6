//! A rule-based conductor: the 13 keypoints beating a score's known beats.
//!
//! The right hand beats the standard patterns (2: down, out; 3: down, out, up; 4: down, in, out,
//! up; 6/8 in two), its lowest point — the ictus — exactly on each beat, with a rebound between
//! beats and a higher preparation before each downbeat; the size of the beat follows the
//! loudness and shrinks at fast tempi. The left hand rests, mirrors the right when the music is
//! loud, rises through crescendos and cues the start of phrases. The body sways with the bars
//! and the head nods on downbeats. Coordinates are the dataset's: image `x` right, `y` down,
//! shoulders 0.2 apart, the hips' midpoint at (0.5, 0.75); the conductor faces the camera, so
//! their right is the image's left. The arms are solved in 3-D and projected. A little
//! pose-estimation jitter is added.

use firmware_shared::{Joint, KEYPOINT_COUNT};
use rand::Rng;
use rand_distr::{Distribution, Normal};

use super::score::Score;
use crate::Motion;
use crate::contract::MOTION_FRAME_HZ;

/// Upper-arm length, in normalised image units.
const UPPER_ARM: f64 = 0.13;
/// Forearm length (wrist to elbow).
const FOREARM: f64 = 0.13;

/// How one conductor differs from another: drawn per piece.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Style {
    /// Overall size of the beat, about 1.
    pub size: f64,
    /// Height of the ictus line (image `y`).
    pub ictus_y: f64,
    /// How much the left hand mirrors the right at forte, 0–1.
    pub mirroring: f64,
    /// Amplitude of the body's sway.
    pub sway: f64,
    /// Standard deviation of the keypoint jitter.
    pub jitter: f64,
}

impl Style {
    /// A random conductor.
    pub fn draw(rng: &mut impl Rng) -> Self {
        Self {
            size: rng.random_range(0.8..1.2),
            ictus_y: rng.random_range(0.6..0.66),
            mirroring: rng.random_range(0.5..1.0),
            sway: rng.random_range(0.008..0.025),
            jitter: rng.random_range(0.001..0.003),
        }
    }
}

/// Horizontal position of each beat's ictus in the bar, in beat widths (image `x`; negative is
/// the conductor's right, outwards).
fn pattern(beats_per_bar: usize) -> &'static [f64] {
    match beats_per_bar {
        2 => &[0.0, -0.7],
        3 => &[0.0, -1.0, -0.3],
        4 => &[0.0, 0.8, -1.0, -0.3],
        _ => &[0.0],
    }
}

/// Conducts `score` at 30 Hz for its whole duration.
pub fn conduct(score: &Score, style: &Style, rng: &mut impl Rng) -> Motion {
    let rate = f64::from(MOTION_FRAME_HZ);
    let frames = (score.duration_s * rate).round() as usize;
    let beats = &score.beats.beats;
    let per_bar = score.metre.beats_per_bar.max(1);
    let pattern = pattern(per_bar);
    let bar_s = score.duration_s / score.beats.downbeats.len().max(1) as f64;
    let jitter = Normal::new(0.0, style.jitter).unwrap_or(Normal::new(0.0, 0.0).expect("σ = 0"));
    let sway_phase = rng.random_range(0.0..std::f64::consts::TAU);
    // Phrases (4 bars) the left hand cues.
    let cued: Vec<f64> = score
        .beats
        .downbeats
        .iter()
        .step_by(4)
        .filter(|_| rng.random_bool(0.5))
        .copied()
        .collect();

    let mut values = Vec::with_capacity(frames * 2 * KEYPOINT_COUNT);
    for f in 0..frames {
        let t = f as f64 / rate;
        let level = heard_level(score, t);
        let scale = style.size * (0.55 + 0.65 * level);

        // Where in the beat grid t falls; the end of the piece closes the last beat.
        let k = beats.partition_point(|b| *b <= t).saturating_sub(1);
        let start = beats.get(k).copied().unwrap_or(0.0);
        let end = beats.get(k + 1).copied().unwrap_or(score.duration_s);
        let phase = ((t - start) / (end - start)).clamp(0.0, 1.0);
        // Fast beats are beaten smaller.
        let scale = scale * ((end - start) / 0.5).clamp(0.5, 1.0).sqrt();
        let in_bar = k % per_bar;
        let next_in_bar = (k + 1) % per_bar;
        let width = 0.14 * scale;
        // Bars of more than four beats (5/4, 6/4) cycle the pattern.
        let x_from = pattern[in_bar % pattern.len()] * width;
        let x_to = pattern[next_in_bar % pattern.len()] * width;
        let ease = 0.5 - 0.5 * (std::f64::consts::PI * phase).cos();
        // The rebound: |sin| has a corner at each ictus, as a beat has; the preparation of
        // the downbeat rises higher.
        let height = 0.2 * scale * if next_in_bar == 0 { 1.25 } else { 1.0 };
        let rebound = height * (std::f64::consts::PI * phase).sin().powf(0.8);

        // The body: sway with the bars, lean into loud music, nod on downbeats.
        let sway = style.sway * (std::f64::consts::TAU * t / (2.0 * bar_s) + sway_phase).sin();
        let lean = 0.01 * (level - 0.5);
        let last_down = score
            .beats
            .downbeats
            .iter()
            .rev()
            .find(|d| **d <= t)
            .copied();
        let nod = last_down.map_or(0.0, |d| 0.015 * (-((t - d - 0.05) / 0.08).powi(2)).exp());
        let body = |x: f64, y: f64| [x + sway, y + lean];
        let head = |x: f64, y: f64| [x + 1.5 * sway, y + lean + nod];

        let mut xy = [[0.0f64; 2]; KEYPOINT_COUNT];
        xy[Joint::Nose.index()] = head(0.505, 0.37);
        xy[Joint::LeftEye.index()] = head(0.525, 0.353);
        xy[Joint::RightEye.index()] = head(0.49, 0.352);
        xy[Joint::LeftEar.index()] = head(0.545, 0.358);
        xy[Joint::RightEar.index()] = head(0.45, 0.36);
        let left_shoulder = body(0.6, 0.45);
        let right_shoulder = body(0.4, 0.45);
        xy[Joint::LeftShoulder.index()] = left_shoulder;
        xy[Joint::RightShoulder.index()] = right_shoulder;
        // The hips turn a little with the sway; their midpoint stays at (0.5, 0.75).
        xy[Joint::LeftHip.index()] = [0.56 + 0.3 * sway, 0.75];
        xy[Joint::RightHip.index()] = [0.44 - 0.3 * sway, 0.75];

        let right_wrist = [
            right_shoulder[0] + x_from + (x_to - x_from) * ease,
            style.ictus_y + lean - rebound,
        ];
        // The left hand: rest, mirror at forte, rise through a crescendo, cue phrases.
        let rest = [0.6 + sway, 0.64];
        let mirrored = [1.0 - right_wrist[0] + 2.0 * sway, right_wrist[1]];
        let forte = smoothstep((level - 0.3) / 0.4) * style.mirroring;
        let rising = ((heard_level(score, t + 0.5) - level) / 0.5 * 2.0).clamp(0.0, 1.0);
        let cue = cued
            .iter()
            .map(|d| (-((t - d + 0.3) / 0.18).powi(2)).exp())
            .fold(0.0, f64::max);
        let left_wrist = [
            rest[0] + (mirrored[0] - rest[0]) * forte + 0.05 * cue,
            rest[1] + (mirrored[1] - rest[1]) * forte - 0.1 * rising - 0.15 * cue,
        ];
        let (right_elbow, right_wrist) = arm(right_shoulder, right_wrist, -1.0);
        let (left_elbow, left_wrist) = arm(left_shoulder, left_wrist, 1.0);
        xy[Joint::RightElbow.index()] = right_elbow;
        xy[Joint::RightWrist.index()] = right_wrist;
        xy[Joint::LeftElbow.index()] = left_elbow;
        xy[Joint::LeftWrist.index()] = left_wrist;

        for p in xy {
            for v in p {
                values.push((v + jitter.sample(rng)) as f32);
            }
        }
    }
    Motion::from_flat(values).expect("whole frames by construction")
}

/// The loudness as the conductor follows it: the plan averaged over the last 0.3 s and the
/// next 0.1 s, so that a subito change moves the body within a beat, not within a frame.
fn heard_level(score: &Score, t: f64) -> f64 {
    (-6..=2)
        .map(|k| score.level_at(t + 0.05 * f64::from(k)))
        .sum::<f64>()
        / 9.0
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// How far in front of the shoulders the wrists are, towards the camera (normalised units): the
/// arms reach forwards, so the image shows them foreshortened.
const WRIST_DEPTH: f64 = 0.12;

/// The elbow of an arm from `shoulder` reaching for `wrist` (moved within reach), solved in 3-D
/// with the wrist [`WRIST_DEPTH`] in front and the elbow bent towards a fixed pole (outwards,
/// down and back: `outward` is −1 for the right arm, +1 for the left), then projected onto the
/// image. The fixed pole keeps the elbow from flipping between solutions.
fn arm(shoulder: [f64; 2], wrist: [f64; 2], outward: f64) -> ([f64; 2], [f64; 2]) {
    let to_wrist = [wrist[0] - shoulder[0], wrist[1] - shoulder[1], WRIST_DEPTH];
    let reach = norm(to_wrist);
    let d = reach.min(UPPER_ARM + FOREARM - 1e-3);
    let u = to_wrist.map(|c| c / reach);
    let wrist = [shoulder[0] + u[0] * d, shoulder[1] + u[1] * d];
    // The pole's part orthogonal to the shoulder–wrist line.
    let pole = [outward, 1.0, -0.3];
    let along = dot(pole, u);
    let p = [
        pole[0] - along * u[0],
        pole[1] - along * u[1],
        pole[2] - along * u[2],
    ];
    let p = p.map(|c| c / norm(p).max(1e-9));
    let cos = ((UPPER_ARM * UPPER_ARM + d * d - FOREARM * FOREARM) / (2.0 * UPPER_ARM * d))
        .clamp(-1.0, 1.0);
    let sin = (1.0 - cos * cos).sqrt();
    let elbow = [
        shoulder[0] + UPPER_ARM * (cos * u[0] + sin * p[0]),
        shoulder[1] + UPPER_ARM * (cos * u[1] + sin * p[1]),
    ];
    (elbow, wrist)
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Motion;
    use crate::metrics::{beat_alignment, standard_deviation};
    use crate::synthetic::score::compose;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn the_right_hand_beats_every_beat_and_the_body_keeps_its_proportions() {
        for seed in 0..8 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let score = compose(&mut rng, 30.0);
            let style = Style::draw(&mut rng);
            let motion = conduct(&score, &style, &mut rng);
            assert_eq!(motion.frames(), (score.duration_s * 30.0).round() as usize);
            let a = beat_alignment(&motion, &score.beats.beats);
            assert!(
                a.f_measure > 0.95,
                "seed {seed}: {a:?} ({})",
                score.beats.source
            );
            assert!(
                a.median_offset_s.unwrap().abs() < 0.02,
                "seed {seed}: {a:?}"
            );
            // Shoulders 0.2 apart, hips centred at (0.5, 0.75), arms never longer than they are;
            // to within the jitter (σ ≤ 0.003).
            for t in (0..motion.frames()).step_by(7) {
                let p = motion.frame(t).unwrap().xy;
                let d = |a: Joint, b: Joint| {
                    let (a, b) = (p[a.index()], p[b.index()]);
                    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
                };
                assert!((d(Joint::LeftShoulder, Joint::RightShoulder) - 0.2).abs() < 0.02);
                assert!(d(Joint::RightShoulder, Joint::RightElbow) < 0.13 + 0.02);
                assert!(d(Joint::RightElbow, Joint::RightWrist) < 0.13 + 0.02);
                assert!(d(Joint::LeftElbow, Joint::LeftWrist) < 0.13 + 0.02);
                let hip_x = 0.5 * (p[Joint::LeftHip.index()][0] + p[Joint::RightHip.index()][0]);
                assert!((hip_x - 0.5).abs() < 0.01);
                assert!(p[Joint::RightWrist.index()][0] < p[Joint::LeftShoulder.index()][0]);
            }
            // No keypoint jumps between frames (the elbows never flip).
            for t in 1..motion.frames() {
                let (a, b) = (motion.frame(t - 1).unwrap().xy, motion.frame(t).unwrap().xy);
                for j in 0..KEYPOINT_COUNT {
                    let step = ((a[j][0] - b[j][0]).powi(2) + (a[j][1] - b[j][1]).powi(2)).sqrt();
                    assert!(
                        step < 0.1,
                        "seed {seed}: joint {j} jumps {step} at frame {t}"
                    );
                }
            }
            let sd = standard_deviation(&motion);
            assert!((0.005..0.08).contains(&sd), "seed {seed}: SD {sd}");
        }
    }

    #[test]
    fn louder_music_is_beaten_bigger() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut score = compose(&mut rng, 30.0);
        let style = Style {
            jitter: 0.0,
            ..Style::draw(&mut rng)
        };
        // The right wrist's height range, pp against ff: the beat's size is 0.55 + 0.65 · level.
        let range = |m: &Motion| {
            let y: Vec<f32> = (0..m.frames())
                .map(|t| m.frame(t).unwrap().xy[Joint::RightWrist.index()][1])
                .collect();
            let (lo, hi) = y
                .iter()
                .fold((1.0f32, 0.0f32), |(l, h), v| (l.min(*v), h.max(*v)));
            f64::from(hi - lo)
        };
        score.dynamics = vec![(0.0, 0.2)];
        let soft = range(&conduct(&score, &style, &mut rng));
        score.dynamics = vec![(0.0, 1.0)];
        let loud = range(&conduct(&score, &style, &mut rng));
        let expected = (0.55 + 0.65) / (0.55 + 0.65 * 0.2);
        assert!(
            (loud / soft - expected).abs() < 0.05 * expected,
            "{loud} vs {soft}"
        );
    }
}
