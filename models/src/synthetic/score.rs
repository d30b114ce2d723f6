//! Procedurally composed pieces: a metre, a tempo plan with changes, a dynamics plan, and a
//! texture of bass, harmony, melody and (sometimes) timpani; the bass marks the beats, and some
//! textures put as many or stronger onsets between them.
//!
//! Everything is timed in seconds from the beat grid, which the score keeps: the conductor is
//! drawn on the same beats, and `beats.json` records them.

use rand::Rng;

use crate::dataset::BeatTimes;

/// One note: MIDI channel, key and velocity, from `start_s` to `end_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Note {
    /// Onset, s.
    pub start_s: f64,
    /// Release, s.
    pub end_s: f64,
    /// MIDI channel (9 is percussion).
    pub channel: u8,
    /// MIDI key.
    pub key: u8,
    /// MIDI velocity, 1–127.
    pub velocity: u8,
}

/// A metre as the conductor beats it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Metre {
    /// Time signature numerator.
    pub numerator: u32,
    /// Time signature denominator.
    pub denominator: u32,
    /// Beats the conductor gives per bar (6/8 is beaten in two).
    pub beats_per_bar: usize,
    /// Notes per beat in the melody's basic rhythm (3 in compound metres).
    pub subdivision: usize,
}

/// The metres the generator draws from: 2/4, 3/4, 4/4 and 6/8.
pub const METRES: [Metre; 4] = [
    Metre {
        numerator: 2,
        denominator: 4,
        beats_per_bar: 2,
        subdivision: 2,
    },
    Metre {
        numerator: 3,
        denominator: 4,
        beats_per_bar: 3,
        subdivision: 2,
    },
    Metre {
        numerator: 4,
        denominator: 4,
        beats_per_bar: 4,
        subdivision: 2,
    },
    Metre {
        numerator: 6,
        denominator: 8,
        beats_per_bar: 2,
        subdivision: 3,
    },
];

/// The slowest and fastest tempo drawn, in beats per minute of the conductor's beat.
pub const TEMPO_RANGE_BPM: (f64, f64) = (50.0, 180.0);

/// A composed piece.
#[derive(Debug, Clone)]
pub struct Score {
    /// Its metre.
    pub metre: Metre,
    /// MIDI program of each channel used, `(channel, program)`.
    pub programs: Vec<(u8, u8)>,
    /// All notes, by onset.
    pub notes: Vec<Note>,
    /// Beats, downbeats, metre and tempo changes.
    pub beats: BeatTimes,
    /// The dynamics plan: `(time_s, level)` corners of a piecewise-linear loudness in
    /// [0.2 (pp), 1 (ff)].
    pub dynamics: Vec<(f64, f64)>,
    /// Length, s (the last beat plus one beat).
    pub duration_s: f64,
}

impl Score {
    /// The planned loudness at `time_s`, in [0.2, 1].
    pub fn level_at(&self, time_s: f64) -> f64 {
        piecewise_linear(&self.dynamics, time_s)
    }
}

/// `points` interpolated linearly at `x` (held beyond the ends).
pub fn piecewise_linear(points: &[(f64, f64)], x: f64) -> f64 {
    match points.iter().position(|p| p.0 > x) {
        None => points.last().map_or(0.0, |p| p.1),
        Some(0) => points[0].1,
        Some(i) => {
            let (a, b) = (points[i - 1], points[i]);
            a.1 + (b.1 - a.1) * (x - a.0) / (b.0 - a.0)
        }
    }
}

/// Ensembles: (bass, harmony, melody) General MIDI programs.
const ENSEMBLES: [(u8, u8, u8, &str); 6] = [
    (43, 48, 40, "strings"),
    (32, 0, 0, "piano"),
    (58, 61, 56, "brass"),
    (70, 71, 73, "woodwinds"),
    (19, 19, 19, "organ"),
    (42, 52, 68, "choir and oboe"),
];

/// Chord roots as scale degrees (0 = tonic), one chord per bar.
const PROGRESSIONS: [[usize; 4]; 5] = [
    [0, 3, 4, 0],
    [0, 5, 3, 4],
    [0, 4, 5, 3],
    [5, 3, 0, 4],
    [0, 1, 4, 0],
];

/// The harmony's textures, as `beats.json`'s source names them.
const TEXTURES: [&str; 5] = [
    "pulsed chords",
    "oom-pah",
    "held chords",
    "running accompaniment",
    "stride",
];
/// [`TEXTURES`]' running accompaniment.
const RUNNING: usize = 3;
/// [`TEXTURES`]' stride.
const STRIDE: usize = 4;

/// The triad on scale degree `root`.
fn chord_of(root: i32) -> [i32; 3] {
    [root, root + 2, root + 4]
}

const MAJOR: [i32; 7] = [0, 2, 4, 5, 7, 9, 11];
const MINOR: [i32; 7] = [0, 2, 3, 5, 7, 8, 10];

/// Composes a piece of about `duration_s` seconds.
pub fn compose(rng: &mut impl Rng, duration_s: f64) -> Score {
    let metre = METRES[rng.random_range(0..METRES.len())];
    // Compound metres are beaten in dotted quarters: keep their beat tempo moderate.
    let (low, high) = if metre.subdivision == 3 {
        (TEMPO_RANGE_BPM.0, 110.0)
    } else {
        TEMPO_RANGE_BPM
    };
    let mut bpm = rng.random_range(low..high);
    let bars_per_section = if rng.random_bool(0.5) { 4 } else { 8 };

    // The beat grid with its tempo plan, section by section.
    let mut beats = Vec::new();
    let mut downbeats = Vec::new();
    let mut tempo_changes = vec![(0.0, bpm)];
    let mut levels = Vec::new(); // (time_s, level) at section starts
    let mut level = rng.random_range(0.3..0.9);
    let mut t = 0.0;
    'sections: loop {
        // How this section's tempo moves: steady, gradually, or at once.
        let target = match rng.random_range(0..4) {
            0 | 1 => bpm,
            2 => (bpm * rng.random_range(0.8..1.25)).clamp(low, high),
            _ => {
                bpm = (bpm * rng.random_range(0.85..1.18)).clamp(low, high);
                tempo_changes.push((t, bpm));
                bpm
            }
        };
        let start_bpm = bpm;
        // How its dynamics move: hold, crescendo/diminuendo to a new level, or subito.
        let section_level = match rng.random_range(0..3) {
            0 => level,
            1 => rng.random_range(0.2..1.0),
            _ => {
                levels.push((t, level));
                level = rng.random_range(0.2..1.0);
                levels.push((t + 0.05, level)); // within 50 ms
                level
            }
        };
        if levels.last().is_none_or(|l| l.0 < t) {
            levels.push((t, level));
        }
        let section_beats = bars_per_section * metre.beats_per_bar;
        for b in 0..section_beats {
            if t >= duration_s {
                break 'sections;
            }
            if b % metre.beats_per_bar == 0 {
                downbeats.push(t);
            }
            beats.push(t);
            let progress = b as f64 / section_beats as f64;
            bpm = start_bpm + (target - start_bpm) * progress;
            if target != start_bpm && b % metre.beats_per_bar == 0 {
                tempo_changes.push((t, bpm));
            }
            t += 60.0 / bpm;
        }
        bpm = target;
        level = section_level;
    }
    levels.push((t, level));
    let duration = t;

    let ensemble = ENSEMBLES[rng.random_range(0..ENSEMBLES.len())];
    let timpani = rng.random_bool(0.35);
    let mut programs = vec![(0, ensemble.0), (1, ensemble.1), (2, ensemble.2)];
    if timpani {
        programs.push((3, 47));
    }
    let minor = rng.random_bool(0.4);
    let scale = if minor { MINOR } else { MAJOR };
    let tonic = rng.random_range(45..57);
    let progression = PROGRESSIONS[rng.random_range(0..PROGRESSIONS.len())];
    // The harmony's texture: a chord on every beat, an oom-pah (chords off the downbeat), held
    // chords under a busier melody, a running accompaniment (the chord broken on every
    // subdivision, as an Alberti bass: onsets as loud between the beats as on them), or a
    // stride (the bass on every beat, the chord on each half-beat, the melody syncopated: the
    // strongest onsets of a rag fall between its beats). The last two teach a beat network that
    // a steady stream of notes is not a faster beat.
    let texture = rng.random_range(0..TEXTURES.len());
    // Notes per beat of the running accompaniment: sixteenths under slow simple beats.
    let runs = match metre.subdivision {
        3 => 3,
        _ if bpm < 100.0 => 4,
        _ => 2,
    };

    let dynamics = levels;
    let level_at = |time: f64| piecewise_linear(&dynamics, time);
    let velocity =
        |time: f64, accent: f64| (20.0 + 95.0 * level_at(time) * accent).clamp(1.0, 127.0) as u8;
    let key_of = |degree: i32, octave: i32| -> u8 {
        let d = degree.rem_euclid(7) as usize;
        let o = degree.div_euclid(7);
        (tonic + 12 * (octave + o) + scale[d]).clamp(0, 127) as u8
    };

    let mut notes = Vec::new();
    let mut melody_degree: i32 = rng.random_range(0..5);
    let beat_end = |i: usize| beats.get(i + 1).copied().unwrap_or(duration);
    for (i, &beat) in beats.iter().enumerate() {
        // Sections are whole bars, so bars start every `beats_per_bar` beats.
        let (bar, beat_in_bar) = (i / metre.beats_per_bar, i % metre.beats_per_bar);
        let root = progression[bar % 4] as i32;
        let end = beat_end(i);
        let length = end - beat;
        let accent = if beat_in_bar == 0 { 1.15 } else { 0.95 };
        // Bass: the root on the downbeat (and mid-bar in 4/4), held; in a stride, root and
        // fifth in turn on every beat, short.
        if texture == STRIDE {
            let degree = if beat_in_bar % 2 == 0 { root } else { root + 4 };
            notes.push(Note {
                start_s: beat,
                end_s: beat + length * 0.4,
                channel: 0,
                key: key_of(degree, -1),
                velocity: velocity(beat, accent),
            });
        } else if beat_in_bar == 0 || (metre.beats_per_bar == 4 && beat_in_bar == 2) {
            let hold = if metre.beats_per_bar == 4 {
                2
            } else {
                metre.beats_per_bar
            };
            let release = beat_end((i + hold - 1).min(beats.len() - 1));
            notes.push(Note {
                start_s: beat,
                end_s: release - 0.02,
                channel: 0,
                key: key_of(root, -1),
                velocity: velocity(beat, accent),
            });
        }
        // Harmony.
        let chord = chord_of(root);
        let (play, hold) = match texture {
            0 => (true, 0.6),
            1 => (beat_in_bar != 0, 0.45),
            2 => (beat_in_bar == 0, metre.beats_per_bar as f64 * 0.95),
            _ => (true, 0.0), // below
        };
        if texture == RUNNING {
            // Root, fifth, third, fifth, … one per subdivision, the beat's barely louder.
            for r in 0..runs {
                let start = beat + length * r as f64 / runs as f64;
                let degree = root + [0, 4, 2, 4][r % 4];
                notes.push(Note {
                    start_s: start,
                    end_s: start + length / runs as f64 * 0.9,
                    channel: 1,
                    key: key_of(degree, 0),
                    velocity: velocity(start, if r == 0 { accent * 0.8 } else { 0.75 }),
                });
            }
        } else if texture == STRIDE {
            let start = beat + length * 0.5;
            for degree in chord_of(root) {
                notes.push(Note {
                    start_s: start,
                    end_s: start + length * 0.4,
                    channel: 1,
                    key: key_of(degree, 0),
                    velocity: velocity(start, accent * 0.85),
                });
            }
        } else if play {
            for degree in chord {
                notes.push(Note {
                    start_s: beat,
                    end_s: beat + length * hold,
                    channel: 1,
                    key: key_of(degree, 0),
                    velocity: velocity(beat, accent * 0.8),
                });
            }
        }
        if timpani && beat_in_bar == 0 {
            notes.push(Note {
                start_s: beat,
                end_s: beat + length * 0.5,
                channel: 3,
                key: key_of(0, -1),
                velocity: velocity(beat, 1.1),
            });
        }
        // Melody: a random walk on the scale, one to `subdivision` notes per beat, resting
        // sometimes where the harmony marks the beat.
        if play && rng.random_bool(0.12) {
            continue;
        }
        let parts = if rng.random_bool(0.5) {
            metre.subdivision
        } else {
            1
        };
        // A stride's melody is syncopated half the time: its note comes on the half-beat and
        // is held over the next beat.
        if texture == STRIDE && metre.subdivision == 2 && rng.random_bool(0.5) {
            let step = rng.random_range(-2..=2);
            melody_degree = (melody_degree + step).clamp(-3, 10);
            let start = beat + length * 0.5;
            notes.push(Note {
                start_s: start,
                end_s: start + length * 0.95,
                channel: 2,
                key: key_of(melody_degree, 1),
                velocity: velocity(start, accent),
            });
            continue;
        }
        for p in 0..parts {
            let step = rng.random_range(-2..=2);
            melody_degree = (melody_degree + step).clamp(-3, 10);
            let start = beat + length * p as f64 / parts as f64;
            notes.push(Note {
                start_s: start,
                end_s: start + length / parts as f64 * 0.9,
                channel: 2,
                key: key_of(melody_degree, 1),
                velocity: velocity(start, if p == 0 { accent } else { 0.8 }),
            });
        }
    }
    notes.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));

    let source = format!(
        "synthetic: {}/{} at {:.0} BPM, {}, {} {}",
        metre.numerator,
        metre.denominator,
        tempo_changes[0].1,
        ensemble.3,
        if minor { "minor" } else { "major" },
        TEXTURES[texture]
    );
    Score {
        metre,
        programs,
        notes,
        beats: BeatTimes {
            source,
            beats,
            downbeats,
            time_signatures: vec![(metre.numerator, metre.denominator, 0.0)],
            tempo_changes,
        },
        dynamics,
        duration_s: duration,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn pieces_keep_their_beat_grid_tempo_range_and_dynamics() {
        let mut metres = std::collections::HashSet::new();
        for seed in 0..24 {
            let score = compose(&mut ChaCha8Rng::seed_from_u64(seed), 60.0);
            metres.insert(score.metre.numerator);
            let b = &score.beats.beats;
            assert!(b[0] == 0.0 && b.windows(2).all(|w| w[1] > w[0]));
            assert!(score.duration_s >= 60.0 && score.duration_s < 62.0);
            for w in b.windows(2) {
                let bpm = 60.0 / (w[1] - w[0]);
                assert!((TEMPO_RANGE_BPM.0 - 1e-9..=TEMPO_RANGE_BPM.1 + 1e-9).contains(&bpm));
            }
            // Downbeats are beats, one every bar.
            let per_bar = score.metre.beats_per_bar;
            for (k, d) in score.beats.downbeats.iter().enumerate() {
                assert_eq!(*d, b[k * per_bar]);
            }
            // Every beat has an onset on it.
            for beat in b {
                assert!(score.notes.iter().any(|n| (n.start_s - beat).abs() < 1e-9));
            }
            assert!(
                score
                    .notes
                    .iter()
                    .all(|n| n.end_s > n.start_s && n.velocity > 0)
            );
            for t in [0.0, 10.0, 59.0] {
                let level = score.level_at(t);
                assert!((0.2..=1.0).contains(&level), "{level}");
            }
        }
        assert_eq!(metres.len(), METRES.len(), "{metres:?}");
    }

    #[test]
    fn running_and_stride_textures_sound_between_the_beats() {
        let mut seen = [false; 2];
        for seed in 0..60 {
            let score = compose(&mut ChaCha8Rng::seed_from_u64(seed), 30.0);
            let Some(which) = [RUNNING, STRIDE]
                .iter()
                .position(|&t| score.beats.source.ends_with(TEXTURES[t]))
            else {
                continue;
            };
            seen[which] = true;
            let beats = &score.beats.beats;
            let on_beat = |t: f64| beats.iter().any(|b| (b - t).abs() < 1e-9);
            let harmony: Vec<&Note> = score.notes.iter().filter(|n| n.channel == 1).collect();
            let off = harmony.iter().filter(|n| !on_beat(n.start_s)).count();
            // Running: one to three of every two to four notes off the beat; stride: all.
            let share = off as f64 / harmony.len() as f64;
            let least = if which == 0 { 0.49 } else { 0.99 };
            assert!(share >= least, "{}: {share}", score.beats.source);
            if which == 1 {
                // Every beat has its bass note, and every half-beat its chord.
                for w in beats.windows(2) {
                    let half = 0.5 * (w[0] + w[1]);
                    assert!(harmony.iter().any(|n| (n.start_s - half).abs() < 1e-9));
                    assert!(
                        score
                            .notes
                            .iter()
                            .any(|n| n.channel == 0 && n.start_s == w[0])
                    );
                }
            }
        }
        assert_eq!(seen, [true, true]);
    }

    #[test]
    fn piecewise_linear_interpolates_and_holds() {
        let p = [(0.0, 1.0), (2.0, 3.0)];
        assert_eq!(piecewise_linear(&p, -1.0), 1.0);
        assert_eq!(piecewise_linear(&p, 1.0), 2.0);
        assert_eq!(piecewise_linear(&p, 5.0), 3.0);
    }
}
