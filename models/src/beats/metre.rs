//! The metre: which beat of the bar each beat is. Three things mark a downbeat in most music,
//! and each beat is heard for all three ([`BeatCues`]): the bass enters (the accent: the rise
//! of the lowest bands, or the beat network's downbeat activation), the harmony changes (the
//! spectrum of the low bands over the beat against the beat before) and the beat is louder.
//! The cues are standardised (over the piece, or live over the last beats) and summed; for
//! groups of two and of three beats and each phase, the downbeats' mean is compared with the
//! other beats' by Student's t, the grouping with the largest t wins, and groups of two pair
//! into bars of four where the first of each pair stands out from the second. The bar is
//! reported only when t reaches [`BAR_MIN_T`] ([`LIVE_BAR_MIN_T`] live), so that music whose
//! beats sound alike has no bar rather than a guessed one.
//!
//! Beats are counted by time, not by list position: a beat the tracker left out (a gap of two
//! beat intervals) still moves the count on, so the bar after it keeps its phase.

use super::activation::{Activation, HARMONY_BANDS};

/// The bar lengths considered, beats.
pub const BAR_LENGTHS: [usize; 3] = [2, 3, 4];
/// The least t (downbeats against the other beats, on the summed cues) for a bar to be
/// reported from a whole piece. Chosen on the beat network's 81 held-out pieces (composed
/// pieces and folk tunes, none of the bench's composers): with the offline tracker's beats on
/// the onset function, the bar is reported for 25 of them, with downbeat F ≥ 0.8 on 15 and
/// below 0.4 on 5 (the earlier rule, which always named a bar: 80, 10 and 51).
pub const BAR_MIN_T: f64 = 3.0;
/// The same for the live tracker, which tests its bar again at every beat and so would meet
/// a chance contrast sooner or later: on the same pieces 21 bars, F ≥ 0.8 on 6, below 0.4 on 8
/// (some of them named late in the piece; the earlier rule: 81, 3 and 66).
pub const LIVE_BAR_MIN_T: f64 = 4.0;
/// The least t of a pair's first beats against its second for two-beat groups to pair into
/// bars of four.
pub const FOUR_MIN_T: f64 = 2.0;
/// How many beats the live statistics remember (time constant).
const MEMORY_BEATS: f64 = 64.0;
/// Frames either side of a beat whose accents count towards it: before it (the onset may lead
/// the tracker's beat), and from it on.
const ACCENT_FRAMES: (usize, usize) = (2, 3);

/// What a beat sounds like to the metre.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BeatCues {
    /// The largest accent at the beat ([`Activation::accent`]).
    pub accent: f64,
    /// The cosine distance between the low bands' mean spectrum
    /// ([`Activation::harmony`]) over the beat and over the beat before, in [0, 1].
    pub change: f64,
    /// The low bands' mean level over the first half of the beat.
    pub loudness: f64,
}

impl BeatCues {
    fn values(&self) -> [f64; 3] {
        [self.accent, self.change, self.loudness]
    }
}

/// Weighted count, sum and sum of squares of some values (and the sum of the squared
/// weights, which says how many values the decayed ones are worth).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Moments {
    weight: f64,
    weight_squares: f64,
    sum: f64,
    squares: f64,
}

impl Moments {
    fn add(&mut self, x: f64) {
        self.weight += 1.0;
        self.weight_squares += 1.0;
        self.sum += x;
        self.squares += x * x;
    }

    fn decay(&mut self, keep: f64) {
        self.weight *= keep;
        self.weight_squares *= keep * keep;
        self.sum *= keep;
        self.squares *= keep;
    }

    fn merge(self, other: Self) -> Self {
        Self {
            weight: self.weight + other.weight,
            weight_squares: self.weight_squares + other.weight_squares,
            sum: self.sum + other.sum,
            squares: self.squares + other.squares,
        }
    }

    /// How many equally weighted values the weighted ones are worth (Kish's effective sample
    /// size).
    fn effective_count(&self) -> f64 {
        if self.weight_squares > 0.0 {
            self.weight * self.weight / self.weight_squares
        } else {
            0.0
        }
    }

    fn mean(&self) -> f64 {
        if self.weight > 0.0 {
            self.sum / self.weight
        } else {
            0.0
        }
    }

    /// The sum of squared deviations from the mean.
    fn deviations(&self) -> f64 {
        if self.weight > 0.0 {
            (self.squares - self.sum * self.sum / self.weight).max(0.0)
        } else {
            0.0
        }
    }

    /// `x` in standard deviations from the mean (0 while the spread is unknown).
    fn standardise(&self, x: f64) -> f64 {
        let sd = (self.deviations() / self.weight.max(1.0)).sqrt();
        if sd > 1e-12 {
            (x - self.mean()) / sd
        } else {
            0.0
        }
    }
}

/// Student's t of the difference of two groups' means (pooled variance, effective counts);
/// 0 while either group is too small.
fn t_statistic(down: Moments, other: Moments) -> f64 {
    let (n_down, n_other) = (down.effective_count(), other.effective_count());
    let freedom = n_down + n_other - 2.0;
    if n_down < 1.0 || n_other < 1.0 || freedom <= 0.0 {
        return 0.0;
    }
    // The weighted deviations, scaled to the effective counts.
    let deviations = |m: Moments, n: f64| m.deviations() * n / m.weight;
    let pooled = (deviations(down, n_down) + deviations(other, n_other)) / freedom;
    let error = (pooled * (1.0 / n_down + 1.0 / n_other)).sqrt();
    let difference = down.mean() - other.mean();
    if error > 1e-12 {
        difference / error
    } else if difference > 1e-9 {
        // Every beat of each group alike, and the groups apart: as sure as can be.
        f64::INFINITY
    } else {
        0.0
    }
}

/// The summed, standardised cues of the beats per position in the bar, for each bar length.
#[derive(Clone, Debug)]
struct BarStatistics {
    /// `positions[k][j]`: beats whose count is `j` modulo `BAR_LENGTHS[k]`.
    positions: [Vec<Moments>; 3],
    /// Beats added.
    beats: usize,
}

impl BarStatistics {
    fn new() -> Self {
        Self {
            positions: BAR_LENGTHS.map(|n| vec![Moments::default(); n]),
            beats: 0,
        }
    }

    fn add(&mut self, count: usize, value: f64) {
        for (k, n) in BAR_LENGTHS.iter().enumerate() {
            self.positions[k][count % n].add(value);
        }
        self.beats += 1;
    }

    fn decay(&mut self, keep: f64) {
        self.positions
            .iter_mut()
            .flatten()
            .for_each(|m| m.decay(keep));
    }

    /// The bar length and the count (modulo it) of its downbeats, and the t of its grouping.
    /// Beats are grouped first in twos or threes, whichever phase's downbeats stand out most
    /// (t); twos pair into bars of four when the first of each pair stands out from the second
    /// ([`FOUR_MIN_T`]). A four-beat bar's third beat is nearly as strong as its first, so the
    /// bar of two, which counts both as downbeats, stands out more than the bar of four would:
    /// whether the twos pair up is a question of its own. `None` before any beat.
    fn best(&self) -> Option<(usize, usize, f64)> {
        let mut best: Option<(usize, usize, f64)> = None;
        for (k, &n) in BAR_LENGTHS.iter().enumerate().take(2) {
            for phase in 0..n {
                let other = (0..n)
                    .filter(|&j| j != phase)
                    .fold(Moments::default(), |acc, j| acc.merge(self.positions[k][j]));
                let t = t_statistic(self.positions[k][phase], other);
                if best.is_none_or(|(_, _, b)| t > b) {
                    best = Some((n, phase, t));
                }
            }
        }
        match best {
            Some((2, phase, t)) => {
                // BAR_LENGTHS[2] is the bar of four.
                let fours = &self.positions[2];
                let (first, second) = (fours[phase], fours[phase + 2]);
                let pairs = t_statistic(first, second);
                if pairs >= FOUR_MIN_T {
                    Some((4, phase, t))
                } else if -pairs >= FOUR_MIN_T {
                    Some((4, phase + 2, t))
                } else {
                    Some((2, phase, t))
                }
            }
            other => other,
        }
    }

    /// [`Self::best`] when its t reaches `min_t`, after two bars of four.
    fn bar(&self, min_t: f64) -> Option<(usize, usize)> {
        if self.beats < 2 * BAR_LENGTHS[2] {
            return None;
        }
        self.best()
            .filter(|(_, _, t)| *t >= min_t)
            .map(|(n, phase, _)| (n, phase))
    }
}

/// The cosine distance of two spectra, in [0, 1] for non-negative ones (0 when either is
/// all zero).
fn cosine_distance(a: &[f64], b: &[f64]) -> f64 {
    let dot: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let norms =
        a.iter().map(|x| x * x).sum::<f64>().sqrt() * b.iter().map(|y| y * y).sum::<f64>().sqrt();
    if norms > 1e-12 {
        (1.0 - dot / norms).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// The low bands' spectrum and level over some frames.
#[derive(Clone, Debug)]
struct Span {
    spectrum: [f64; HARMONY_BANDS],
    frames: usize,
    level: f64,
    level_frames: usize,
}

impl Span {
    fn new() -> Self {
        Self {
            spectrum: [0.0; HARMONY_BANDS],
            frames: 0,
            level: 0.0,
            level_frames: 0,
        }
    }

    /// Adds a frame; `loud` says whether it counts towards the level.
    fn add(&mut self, activation: &Activation, loud: bool) {
        for (s, h) in self.spectrum.iter_mut().zip(&activation.harmony) {
            *s += f64::from(*h);
        }
        self.frames += 1;
        if loud {
            self.level += activation
                .harmony
                .iter()
                .map(|h| f64::from(*h))
                .sum::<f64>()
                / HARMONY_BANDS as f64;
            self.level_frames += 1;
        }
    }

    fn mean_spectrum(&self) -> [f64; HARMONY_BANDS] {
        let n = self.frames.max(1) as f64;
        self.spectrum.map(|s| s / n)
    }

    fn mean_level(&self) -> f64 {
        self.level / self.level_frames.max(1) as f64
    }

    fn of(activations: &[Activation]) -> Self {
        let half = activations.len().div_ceil(2);
        let mut span = Self::new();
        for (t, a) in activations.iter().enumerate() {
            span.add(a, t < half);
        }
        span
    }
}

/// The live metre: the beats' cues as they are heard. Feed it every frame.
#[derive(Clone, Debug)]
pub struct MetreTracker {
    bars: BarStatistics,
    /// The cues' running moments, to standardise them.
    cues: [Moments; 3],
    /// The count of the last beat (beats missed between two beats counted).
    last_count: Option<usize>,
    /// The last beat's count and accent, whose other cues are known once its beat has passed
    /// (and its accent once [`ACCENT_FRAMES`] have).
    pending: Option<(usize, f64)>,
    /// The spectrum over the beat before the pending one.
    before: Option<[f64; HARMONY_BANDS]>,
    /// The frames since the last beat.
    span: Span,
    /// The accents of the frames before this one.
    recent: [f32; ACCENT_FRAMES.0],
    frame: usize,
}

impl Default for MetreTracker {
    fn default() -> Self {
        Self::new()
    }
}

impl MetreTracker {
    /// No beat heard.
    pub fn new() -> Self {
        Self {
            bars: BarStatistics::new(),
            cues: [Moments::default(); 3],
            last_count: None,
            pending: None,
            before: None,
            span: Span::new(),
            recent: [0.0; ACCENT_FRAMES.0],
            frame: 0,
        }
    }

    /// Forgets the bar.
    pub fn reset(&mut self) {
        *self = Self::new();
    }

    /// One frame's activation, whether a beat falls on it, and the beat interval the tracker
    /// believes in, frames (to count beats it did not report).
    pub fn push(&mut self, activation: &Activation, beat: bool, interval_frames: usize) {
        let interval = interval_frames.max(1);
        if beat {
            let since = self.span.frames;
            let spectrum = self.span.mean_spectrum();
            if let (Some((count, accent)), Some(before)) = (self.pending, self.before) {
                self.beat(
                    count,
                    BeatCues {
                        accent,
                        change: cosine_distance(&before, &spectrum),
                        loudness: self.span.mean_level(),
                    },
                );
            }
            self.before = Some(spectrum);
            let count = self
                .last_count
                .map_or(0, |c| c + beats_between(since as f64, interval as f64));
            let accent = self.recent.iter().copied().fold(0.0f32, f32::max);
            self.pending = Some((count, f64::from(accent)));
            self.last_count = Some(count);
            self.span = Span::new();
        }
        if let Some((_, accent)) = self
            .pending
            .as_mut()
            .filter(|_| self.span.frames < ACCENT_FRAMES.1)
        {
            *accent = accent.max(f64::from(activation.accent));
        }
        self.recent[self.frame % ACCENT_FRAMES.0] = activation.accent;
        self.frame += 1;
        let loud = 2 * self.span.frames < interval;
        self.span.add(activation, loud);
    }

    /// Counts beat `count` with the given cues.
    fn beat(&mut self, count: usize, cues: BeatCues) {
        let keep = (-1.0 / MEMORY_BEATS).exp();
        let mut value = 0.0;
        for (moments, x) in self.cues.iter_mut().zip(cues.values()) {
            moments.decay(keep);
            moments.add(x);
            value += moments.standardise(x);
        }
        self.bars.decay(keep);
        self.bars.add(count, value);
    }

    /// The likeliest bar: its length and the count (modulo the length) of its downbeats.
    /// `None` until its downbeats stand out ([`LIVE_BAR_MIN_T`]).
    pub fn bar(&self) -> Option<(usize, usize)> {
        self.bars.bar(LIVE_BAR_MIN_T)
    }

    /// Which beat of the bar the next beat is (0: the downbeat) and the bar's length.
    pub fn next_beat_in_bar(&self) -> Option<(usize, usize)> {
        let (n, phase) = self.bar()?;
        let next = self.last_count.map_or(0, |c| c + 1);
        Some(((next + n - phase) % n, n))
    }
}

/// How many beats a gap of `frames` spans at `interval` frames a beat (at least one).
fn beats_between(frames: f64, interval: f64) -> usize {
    ((frames / interval).round() as usize).max(1)
}

/// Each beat's count from its frame: consecutive beats one apart, a gap of several median
/// intervals as many.
pub fn beat_counts(beat_frames: &[usize]) -> Vec<usize> {
    let interval = median_interval(beat_frames);
    let mut counts = Vec::with_capacity(beat_frames.len());
    for (j, f) in beat_frames.iter().enumerate() {
        let count = match (j.checked_sub(1), counts.last()) {
            (Some(i), Some(&c)) => {
                c + beats_between(f.saturating_sub(beat_frames[i]) as f64, interval)
            }
            _ => 0,
        };
        counts.push(count);
    }
    counts
}

/// The median interval between consecutive beats, frames (1 with fewer than two beats).
fn median_interval(beat_frames: &[usize]) -> f64 {
    let mut intervals: Vec<usize> = beat_frames
        .windows(2)
        .map(|w| w[1].saturating_sub(w[0]))
        .collect();
    intervals.sort_unstable();
    intervals
        .get(intervals.len() / 2)
        .map_or(1.0, |&i| i.max(1) as f64)
}

/// A beat's place in the bar while the bar is not known.
pub const UNKNOWN_PLACE: usize = usize::MAX;

/// Gives the beats whose place in the bar was not known (before the bar stood out, or while it
/// did not: [`UNKNOWN_PLACE`]) the place that follows, by their counts ([`beat_counts`]), from
/// the nearest known beat before them (from the first known, for the beats before it), in bars
/// of `n`. False when no place is known (or `counts` is shorter than `places`).
pub fn fill_places(places: &mut [usize], counts: &[usize], n: usize) -> bool {
    let Some(first) = places.iter().position(|&p| p != UNKNOWN_PLACE) else {
        return false;
    };
    if counts.len() < places.len() {
        return false;
    }
    let n = n.max(1) as i64;
    let mut anchor = first;
    for j in 0..places.len() {
        if places[j] != UNKNOWN_PLACE {
            anchor = j;
            continue;
        }
        let offset = counts[j] as i64 - counts[anchor] as i64;
        places[j] = (places[anchor] as i64 + offset).rem_euclid(n) as usize;
    }
    true
}

/// Each beat's cues from the whole piece's activations (offline): the spans either side of a
/// beat reach to its neighbours, or a median interval where the tracker left beats out.
pub fn beat_cues(activations: &[Activation], beat_frames: &[usize]) -> Vec<BeatCues> {
    let reach = median_interval(beat_frames).round() as usize;
    let end = activations.len();
    let (before, after) = ACCENT_FRAMES;
    beat_frames
        .iter()
        .enumerate()
        .map(|(j, &f)| {
            let f = f.min(end);
            let previous = j
                .checked_sub(1)
                .map_or(0, |i| beat_frames[i])
                .max(f.saturating_sub(reach));
            let next = beat_frames
                .get(j + 1)
                .copied()
                .unwrap_or(end)
                .min(f + reach)
                .clamp(f, end);
            let accent = activations[f.saturating_sub(before)..(f + after).min(end)]
                .iter()
                .map(|a| f64::from(a.accent))
                .fold(0.0, f64::max);
            let here = Span::of(&activations[f..next]);
            BeatCues {
                accent,
                change: cosine_distance(
                    &Span::of(&activations[previous.min(f)..f]).mean_spectrum(),
                    &here.mean_spectrum(),
                ),
                loudness: here.mean_level(),
            }
        })
        .collect()
}

/// The beat in bar (0: the downbeat) of each beat and the bar's length, from the whole
/// sequence of beats' cues and counts ([`beat_counts`]; offline). `None` with too few beats or
/// when no bar's downbeats stand out.
pub fn beats_in_bar(cues: &[BeatCues], counts: &[usize]) -> Option<(Vec<usize>, usize)> {
    let mut moments = [Moments::default(); 3];
    for c in cues {
        for (m, x) in moments.iter_mut().zip(c.values()) {
            m.add(x);
        }
    }
    let mut bars = BarStatistics::new();
    for (c, &count) in cues.iter().zip(counts) {
        let value = moments
            .iter()
            .zip(c.values())
            .map(|(m, x)| m.standardise(x))
            .sum();
        bars.add(count, value);
    }
    let (n, phase) = bars.bar(BAR_MIN_T)?;
    Some((counts.iter().map(|c| (c + n - phase) % n).collect(), n))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Cues whose accent and loudness follow `pattern` (and a small wobble, as music has),
    /// with the harmony changing on the pattern's strongest beats.
    fn cues(pattern: &[f64], beats: usize) -> Vec<BeatCues> {
        let top = pattern.iter().copied().fold(0.0, f64::max);
        (0..beats)
            .map(|j| {
                let a = pattern[j % pattern.len()] + 0.02 * ((j * 7 % 5) as f64 - 2.0);
                BeatCues {
                    accent: a,
                    change: if pattern[j % pattern.len()] == top {
                        0.3
                    } else {
                        0.1
                    },
                    loudness: a,
                }
            })
            .collect()
    }

    fn consecutive(beats: usize) -> Vec<usize> {
        (0..beats).collect()
    }

    #[test]
    fn finds_the_bar_from_accented_downbeats() {
        // Three-four with the downbeat on the second beat heard.
        let (in_bar, n) = beats_in_bar(&cues(&[0.2, 1.0, 0.3], 24), &consecutive(24)).unwrap();
        assert_eq!(n, 3);
        assert_eq!(&in_bar[..4], &[2, 0, 1, 2]);
        // Four-four, beat three half as strong as one.
        let (in_bar, n) = beats_in_bar(&cues(&[1.0, 0.2, 0.6, 0.2], 32), &consecutive(32)).unwrap();
        assert_eq!((n, &in_bar[..5]), (4, &[0, 1, 2, 3, 0][..]));
        // Two-four: its positions repeat in four, whose downbeats' group then holds a second
        // downbeat's worth of other beats.
        assert_eq!(
            beats_in_bar(&cues(&[1.0, 0.2], 24), &consecutive(24))
                .unwrap()
                .1,
            2
        );
    }

    #[test]
    fn beats_that_sound_alike_have_no_bar() {
        // Every beat alike but for a wobble: no bar rather than a guess.
        assert_eq!(beats_in_bar(&cues(&[0.5], 48), &consecutive(48)), None);
        // Too few beats to tell.
        assert_eq!(beats_in_bar(&cues(&[1.0, 0.2], 3), &consecutive(3)), None);
    }

    #[test]
    fn a_beat_left_out_does_not_move_the_bar() {
        // Three-four, downbeats at counts 0, 3, 6…; the beat at count 13 is missing.
        let all = cues(&[1.0, 0.2, 0.3], 30);
        let frames: Vec<usize> = (0..30).filter(|&j| j != 13).map(|j| 40 * j).collect();
        let kept: Vec<BeatCues> = (0..30).filter(|&j| j != 13).map(|j| all[j]).collect();
        let counts = beat_counts(&frames);
        assert_eq!(&counts[12..15], &[12, 14, 15]);
        let (in_bar, n) = beats_in_bar(&kept, &counts).unwrap();
        assert_eq!(n, 3);
        // The beat after the gap (count 14) is the bar's third.
        assert_eq!(in_bar[13], 2);
        assert!(in_bar.iter().zip(&counts).all(|(k, c)| *k == c % 3));
    }

    #[test]
    fn unknown_places_follow_the_known_ones_by_count() {
        let u = UNKNOWN_PLACE;
        // Known from the third beat; lost after the fifth; a beat left out at count 7.
        let mut places = vec![u, u, 0, 1, 2, u, u, u];
        let counts = [0, 1, 2, 3, 4, 5, 7, 8];
        assert!(fill_places(&mut places, &counts, 3));
        assert_eq!(places, [1, 2, 0, 1, 2, 0, 2, 0]);
        assert!(!fill_places(&mut [u, u], &[0, 1], 3));
        assert!(!fill_places(&mut [0, u], &[0], 3));
    }

    #[test]
    fn offline_cues_hear_the_bass_the_harmony_and_the_level() {
        // 40-frame beats; a downbeat every third beat brings a louder, different low spectrum
        // and an accent.
        let quiet = Activation {
            beat: 0.0,
            accent: 0.0,
            silent: false,
            harmony: [0.1; HARMONY_BANDS],
            tempo: None,
        };
        let mut activations = Vec::new();
        for j in 0..12 {
            for t in 0..40 {
                let mut a = quiet;
                if j % 3 == 0 {
                    a.harmony[..HARMONY_BANDS / 2].fill(0.4);
                    a.accent = if t == 0 { 0.8 } else { 0.0 };
                }
                activations.push(a);
            }
        }
        let frames: Vec<usize> = (0..12).map(|j| 40 * j).collect();
        let cues = beat_cues(&activations, &frames);
        let (down, other) = (cues[3], cues[4]);
        assert!((down.accent - 0.8).abs() < 1e-6 && other.accent == 0.0);
        assert!(
            down.change > 0.1 && down.loudness > other.loudness,
            "{down:?} {other:?}"
        );
        let (in_bar, n) = beats_in_bar(&cues, &beat_counts(&frames)).unwrap();
        assert_eq!((n, in_bar[3]), (3, 0));
    }

    #[test]
    fn the_online_bar_follows_the_beats() {
        // Frames of 30-frame beats, the downbeat (every fourth) louder with an accent.
        let mut metre = MetreTracker::new();
        let frame = |downbeat: bool, t: usize| Activation {
            beat: 0.0,
            accent: if downbeat && t == 0 { 1.0 } else { 0.1 },
            silent: false,
            harmony: [if downbeat { 0.5 } else { 0.2 } + 0.01 * (t % 3) as f32; HARMONY_BANDS],
            tempo: None,
        };
        for j in 0..64 {
            for t in 0..30 {
                metre.push(&frame(j % 4 == 0, t), t == 0, 30);
            }
        }
        // 64 beats heard: the next is a downbeat of four.
        assert_eq!(metre.next_beat_in_bar(), Some((0, 4)));
        metre.push(&frame(true, 0), true, 30);
        assert_eq!(metre.next_beat_in_bar(), Some((1, 4)));
        // A beat not reported (60 frames to the next) still counts.
        for t in 1..60 {
            metre.push(&frame(false, t), false, 30);
        }
        metre.push(&frame(false, 0), true, 30);
        assert_eq!(metre.next_beat_in_bar(), Some((3, 4)));
    }
}
