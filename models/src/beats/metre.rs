//! The metre: which beat of the bar each beat is. Downbeats are where the bass enters and the
//! harmony changes, so the beats' accents (the rise of the lowest bands,
//! [`Activation::accent`](super::Activation::accent)) are averaged per position in the bar for
//! bars of two, three and four beats, and the bar whose positions differ most wins.

/// The bar lengths considered, beats.
pub const BAR_LENGTHS: [usize; 3] = [2, 3, 4];
/// How many beats the averages remember (time constant).
const MEMORY_BEATS: f64 = 16.0;
/// A longer bar must beat a shorter one that divides it by this factor (a two-beat bar's
/// positions repeat in a four-beat one, with the same contrast).
const LONGER_BAR_MARGIN: f64 = 1.15;
/// Frames before a beat whose accents count towards it (the onset may lead the decision).
const ACCENT_FRAMES: usize = 4;

/// Per-position averages of the accents on the beats, for each bar length.
#[derive(Clone, Debug)]
pub struct MetreTracker {
    /// `averages[k][j]`: the average accent of beats whose count is `j` modulo
    /// `BAR_LENGTHS[k]`.
    averages: [Vec<f64>; 3],
    /// Beats counted so far.
    beats: usize,
    recent: [f32; ACCENT_FRAMES],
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
            averages: BAR_LENGTHS.map(|n| vec![0.0; n]),
            beats: 0,
            recent: [0.0; ACCENT_FRAMES],
            frame: 0,
        }
    }

    /// Forgets the bar.
    pub fn reset(&mut self) {
        *self = Self::new();
    }

    /// One frame's accent, and whether a beat falls on it.
    pub fn push(&mut self, accent: f32, beat: bool) {
        self.recent[self.frame % ACCENT_FRAMES] = accent;
        self.frame += 1;
        if beat {
            let strength = self.recent.iter().copied().fold(0.0f32, f32::max);
            self.beat(f64::from(strength));
        }
    }

    /// Counts a beat with the given accent.
    pub fn beat(&mut self, accent: f64) {
        let keep = (-1.0 / MEMORY_BEATS).exp();
        for (k, n) in BAR_LENGTHS.iter().enumerate() {
            let slot = &mut self.averages[k][self.beats % n];
            // The first visit of a slot takes the accent as it is.
            *slot = if self.beats < *n {
                accent
            } else {
                keep * *slot + (1.0 - keep) * accent
            };
        }
        self.beats += 1;
    }

    /// The likeliest bar: its length and the count (modulo the length) of its downbeats.
    /// `None` before two bars of four or while the accents do not differ.
    pub fn bar(&self) -> Option<(usize, usize)> {
        if self.beats < 2 * BAR_LENGTHS[2] {
            return None;
        }
        let mut best: Option<(usize, usize, f64)> = None;
        for (k, &n) in BAR_LENGTHS.iter().enumerate() {
            let averages = &self.averages[k];
            let mean = averages.iter().sum::<f64>() / n as f64;
            let (phase, top) = averages
                .iter()
                .copied()
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(&b.1))?;
            let contrast = top - mean;
            let better = match best {
                None => contrast > 0.0,
                Some((m, _, c)) if n % m == 0 => contrast > c * LONGER_BAR_MARGIN,
                Some((_, _, c)) => contrast > c,
            };
            if better {
                best = Some((n, phase, contrast));
            }
        }
        best.map(|(n, phase, _)| (n, phase))
    }

    /// Which beat of the bar the next beat is (0: the downbeat) and the bar's length.
    pub fn next_beat_in_bar(&self) -> Option<(usize, usize)> {
        let (n, phase) = self.bar()?;
        Some(((self.beats + n - phase) % n, n))
    }
}

/// The beat in bar (0: the downbeat) of each beat whose accent is given, and the bar's length,
/// from the whole sequence (offline). `None` with too few beats or no contrast.
pub fn beats_in_bar(accents: &[f64]) -> Option<(Vec<usize>, usize)> {
    let mut metre = MetreTracker::new();
    // The whole piece counts alike: averages over all beats, not a decaying memory.
    let mut sums: [Vec<f64>; 3] = BAR_LENGTHS.map(|n| vec![0.0; n]);
    let mut counts: [Vec<usize>; 3] = BAR_LENGTHS.map(|n| vec![0; n]);
    for (j, a) in accents.iter().enumerate() {
        for (k, n) in BAR_LENGTHS.iter().enumerate() {
            sums[k][j % n] += a;
            counts[k][j % n] += 1;
        }
    }
    for k in 0..BAR_LENGTHS.len() {
        metre.averages[k] = sums[k]
            .iter()
            .zip(&counts[k])
            .map(|(s, &c)| if c == 0 { 0.0 } else { s / c as f64 })
            .collect();
    }
    metre.beats = accents.len();
    let (n, phase) = metre.bar()?;
    Some(((0..accents.len()).map(|j| (j + n - phase) % n).collect(), n))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn accents(pattern: &[f64], beats: usize) -> Vec<f64> {
        (0..beats).map(|j| pattern[j % pattern.len()]).collect()
    }

    #[test]
    fn finds_the_bar_from_accented_downbeats() {
        // Three-four with the downbeat on the second beat heard.
        let (in_bar, n) = beats_in_bar(&accents(&[0.2, 1.0, 0.3], 24)).unwrap();
        assert_eq!(n, 3);
        assert_eq!(&in_bar[..4], &[2, 0, 1, 2]);
        // Four-four, beat three half as strong as one: four, not two.
        assert_eq!(
            beats_in_bar(&accents(&[1.0, 0.2, 0.6, 0.2], 24)).unwrap().1,
            4
        );
        // Two-four: its positions repeat in four, with no more contrast.
        assert_eq!(beats_in_bar(&accents(&[1.0, 0.2], 24)).unwrap().1, 2);
        // No accents, no bar.
        assert_eq!(beats_in_bar(&accents(&[0.5], 24)), None);
        assert_eq!(beats_in_bar(&accents(&[1.0, 0.2], 4)), None);
    }

    #[test]
    fn the_online_bar_follows_the_beats() {
        let mut metre = MetreTracker::new();
        for a in accents(&[1.0, 0.2, 0.5, 0.2], 16) {
            metre.beat(a);
        }
        // Sixteen beats heard: the next is a downbeat of four.
        assert_eq!(metre.next_beat_in_bar(), Some((0, 4)));
        metre.beat(1.0);
        assert_eq!(metre.next_beat_in_bar(), Some((1, 4)));
    }
}
