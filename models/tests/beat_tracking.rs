//! The beat tracker on rendered audio with known beats (`beats::render_beats`: a chord and a
//! melody note on every beat, softer notes between, the bass on each downbeat, a held chord).

use conductor_models::beats::tempo::{self, TEMPO_BINS};
use conductor_models::beats::{
    Activation, BeatStream, Evidence, StateSpace, TempoRange, render_beats as render,
    render_clicks as clicks, render_held_chord, render_noise, track_offline,
    track_offline_activations, track_online, track_online_activations,
};
use conductor_models::contract::{N_MELS, SAMPLE_RATE_HZ};
use conductor_models::metrics::align_ictus;
use conductor_models::{MelExtractor, Reference, StreamingMel};

fn grid(start_s: f64, bpm: f64, count: usize) -> Vec<f64> {
    (0..count)
        .map(|k| start_s + k as f64 * 60.0 / bpm)
        .collect()
}

fn mel(audio: &[f32]) -> conductor_models::MelSpectrogram {
    MelExtractor::new().extract(audio).expect("features")
}

#[test]
fn steady_beats_are_found_online_and_offline_at_their_tempo_and_bar() {
    for (bpm, per_bar) in [(120.0, 4), (84.0, 3), (150.0, 2)] {
        let beats = grid(0.5, bpm, (19.0 * bpm / 60.0) as usize);
        let mel = mel(&render(&beats, per_bar, 20.0));
        let offline = track_offline(&mel);
        let found = align_ictus(&offline.beats, 20.0, &beats);
        assert!(found.f_measure >= 0.95, "{bpm} BPM offline: {found:?}");
        let tempo = offline.median_bpm().expect("tempo");
        assert!(
            (tempo / bpm - 1.0).abs() < 0.03,
            "{bpm} BPM offline tempo {tempo}"
        );
        // The bar, or (two-four) a bar of two of them; its downbeats are the bass's.
        let found_bar = offline.beats_per_bar.expect("a bar");
        assert!(
            found_bar.is_multiple_of(per_bar) && found_bar <= 4,
            "{bpm} BPM bar {found_bar}"
        );
        let bars: Vec<f64> = beats.iter().step_by(per_bar).copied().collect();
        let down = align_ictus(&offline.downbeats, 20.0, &bars);
        assert!(down.precision >= 0.9, "{bpm} BPM downbeats: {down:?}");
        assert!(
            down.recall >= 0.9 * (per_bar / found_bar) as f64,
            "{bpm} BPM: {down:?}"
        );

        // Online, after the first four seconds it needs to lock.
        let (online, estimates) = track_online(&mel);
        let later: Vec<f64> = beats.iter().copied().filter(|b| *b >= 4.0).collect();
        let heard: Vec<f64> = online.beats.iter().copied().filter(|b| *b >= 3.9).collect();
        let found = align_ictus(&heard, 20.0, &later);
        assert!(found.f_measure >= 0.9, "{bpm} BPM online: {found:?}");
        // Predicted ahead: 0.2 s before each beat from the sixth second on, the next beat
        // predicted is within 40 ms of it.
        for b in later.iter().filter(|b| (6.0..19.0).contains(*b)) {
            let frame = ((b - 0.2) * 90.0) as usize;
            let next = estimates[frame].next_beat_s.expect("confident");
            assert!(
                (next - b).abs() < 0.04,
                "{bpm} BPM: predicted {next} for {b}"
            );
        }
    }
}

#[test]
fn a_tempo_change_is_followed() {
    // 100 BPM for 12 s, then 130 BPM.
    let mut beats = grid(0.5, 100.0, 20);
    let change = beats[19] + 0.6;
    beats.extend(grid(change, 130.0, 26));
    let seconds = 25.0;
    let mel = mel(&render(&beats, 4, seconds));
    let (online, _) = track_online(&mel);
    let after: Vec<f64> = beats
        .iter()
        .copied()
        .filter(|b| *b >= change + 3.0)
        .collect();
    let heard: Vec<f64> = online
        .beats
        .iter()
        .copied()
        .filter(|b| *b >= change + 2.9)
        .collect();
    let found = align_ictus(&heard, seconds, &after);
    assert!(found.f_measure >= 0.9, "after the change: {found:?}");
    let offline = track_offline(&mel);
    let found = align_ictus(&offline.beats, seconds, &beats);
    assert!(found.f_measure >= 0.95, "offline: {found:?}");
}

#[test]
fn silence_noise_and_a_held_chord_have_no_beat_and_music_after_silence_is_found_again() {
    let rate = SAMPLE_RATE_HZ as usize;
    let silence = vec![0.0f32; 10 * rate];
    assert!(track_offline(&mel(&silence)).beats.is_empty());
    assert!(track_online(&mel(&silence)).0.beats.is_empty());

    let noise = render_noise(10.0);
    let (online, _) = track_online(&mel(&noise));
    assert!(online.beats.len() <= 2, "noise: {:?}", online.beats);
    assert!(track_offline(&mel(&noise)).beats.len() <= 2);

    let chord = render_held_chord(10.0);
    assert!(track_online(&mel(&chord)).0.beats.len() <= 1);

    // Music, 4 s of silence, music again at another tempo: nothing in the silence, and the new
    // tempo found within four seconds.
    let first = grid(0.5, 120.0, 16);
    let second = grid(13.0, 90.0, 15);
    let mut piece = render(&first, 4, 8.5);
    piece.extend(vec![0.0; 4 * rate]);
    piece.extend(render(&grid(0.5, 90.0, 15), 4, 10.5));
    let (online, _) = track_online(&mel(&piece));
    assert!(
        !online.beats.iter().any(|b| (9.2..12.4).contains(b)),
        "beats in the silence: {:?}",
        online.beats
    );
    let later: Vec<f64> = second.iter().copied().filter(|b| *b >= 16.5).collect();
    let heard: Vec<f64> = online
        .beats
        .iter()
        .copied()
        .filter(|b| *b >= 16.4)
        .collect();
    let found = align_ictus(&heard, 23.0, &later);
    assert!(found.f_measure >= 0.9, "after the silence: {found:?}");
}

#[test]
fn streaming_equals_the_offline_causal_run() {
    // Features computed as the audio arrives in uneven chunks, against the file's peak (as
    // `conduct` and `listen` do for files), tracked frame by frame.
    let beats = grid(0.4, 110.0, 27);
    let audio = render(&beats, 4, 15.0);
    let offline = mel(&audio);
    let (whole, _) = track_online(&offline);
    let peak = offline_peak(&audio);
    let mut features = StreamingMel::for_length(Reference::Fixed(peak), audio.len());
    let mut stream = BeatStream::new();
    let mut frames = Vec::new();
    let mut streamed = Vec::new();
    let mut at = 0;
    for (k, size) in [1usize, 4093, 700, 12_000, 37].iter().cycle().enumerate() {
        if at >= audio.len() {
            break;
        }
        let end = (at + size + k % 3).min(audio.len());
        features.push(&audio[at..end], &mut frames);
        at = end;
        for f in frames.drain(..) {
            let (_, estimate) = stream.push(&f.bands);
            if estimate.beat {
                streamed.push(estimate.time_s);
            }
        }
    }
    features.finish(&mut frames);
    for f in frames.drain(..) {
        if stream.push(&f.bands).1.beat {
            streamed.push(f.index as f64 / 90.0);
        }
    }
    // The streamed features equal the offline ones within 1e-5, so the beats are the same
    // frames (within one where a tie could tip).
    assert_eq!(
        streamed.len(),
        whole.beats.len(),
        "{streamed:?} vs {:?}",
        whole.beats
    );
    for (s, w) in streamed.iter().zip(&whole.beats) {
        assert!((s - w).abs() <= 1.0 / 90.0 + 1e-9, "{s} vs {w}");
    }
}

/// The loudest mel band power of the file (the offline features' reference).
fn offline_peak(audio: &[f32]) -> f32 {
    let power = MelExtractor::new().power_spectrogram(audio);
    power.iter().copied().fold(0.0, f32::max)
}

#[test]
fn clicks_at_absurd_tempi_give_no_beat_or_a_beat_a_conductor_could_give() {
    // 400 BPM: too fast to conduct; every beat reported is a whole number of clicks apart and
    // no faster than the fastest tempo tracked.
    let fast = clicks(0.15, 12.0);
    for track in [track_offline(&mel(&fast)), track_online(&mel(&fast)).0] {
        for w in track.beats.windows(2) {
            let gap = w[1] - w[0];
            assert!(
                gap >= 60.0 / 220.0 - 0.02,
                "{}: beats {gap} s apart",
                track.mode
            );
            let clicks_apart = gap / 0.15;
            assert!(
                (clicks_apart - clicks_apart.round()).abs() < 0.15,
                "{}: {gap}",
                track.mode
            );
        }
    }
    // 30 BPM: two seconds of silence between clicks, slower than any beat tracked.
    let slow = clicks(2.0, 16.0);
    assert!(track_offline(&mel(&slow)).beats.is_empty());
    assert!(track_online(&mel(&slow)).0.beats.is_empty());
}

/// A beat network's activations of 30 s at 90 BPM whose eighths fire nearly as strongly as
/// its beats (0.35 against 0.6), with `belief` as every frame's tempo belief.
fn eighths_firing(belief: &[f32]) -> (Vec<Activation>, Vec<f64>) {
    let bands: Vec<f32> = (0..N_MELS).map(|k| 0.5 + 0.001 * k as f32).collect();
    let beat = |t: usize| match t % 60 {
        0 => 0.6,
        1 | 59 => 0.3,
        30 => 0.35,
        _ => 0.02,
    };
    let activations = (0..30 * 90)
        .map(|t| Activation::from_network(beat(t), 0.0, belief, &bands))
        .collect();
    (
        activations,
        (0..45).map(|k| k as f64 * 60.0 / 90.0).collect(),
    )
}

#[test]
fn a_tempo_belief_picks_the_beat_among_its_subdivisions() {
    let tempo_of = |track: &conductor_models::beats::BeatTrack| track.median_bpm().unwrap_or(0.0);
    let network = StateSpace::with_evidence(Evidence::Network);
    // With no belief (a network without the tempo output), the causal tracker takes the
    // eighths for beats; the offline one, which hears the whole piece's tempo first (the
    // beats repeat most at 90 BPM), does not.
    let (activations, beats) = eighths_firing(&[]);
    let (online, _) = track_online_activations(&activations, &network);
    let offline = track_offline_activations(&activations, &network);
    assert!((tempo_of(&online) / 180.0 - 1.0).abs() < 0.03, "{online:?}");
    assert!(
        (tempo_of(&offline) / 90.0 - 1.0).abs() < 0.03,
        "{offline:?}"
    );
    // A belief with no opinion changes nothing.
    let (uniform, _) = eighths_firing(&[1.0 / TEMPO_BINS as f32; TEMPO_BINS]);
    assert_eq!(
        track_online_activations(&uniform, &network).0.beats,
        online.beats
    );
    assert_eq!(
        track_offline_activations(&uniform, &network).beats,
        offline.beats
    );
    // Believing in 90 BPM, both trackers beat the beats, once each.
    let (believed, _) = eighths_firing(&tempo::target(90.0).expect("in the bins"));
    let (online, _) = track_online_activations(&believed, &network);
    let offline = track_offline_activations(&believed, &network);
    for track in [&online, &offline] {
        let found = align_ictus(&track.beats, 30.0, &beats);
        assert!((tempo_of(track) / 90.0 - 1.0).abs() < 0.03, "{track:?}");
        assert!(found.f_measure >= 0.9, "{found:?}");
    }
}

#[test]
fn a_tempo_range_below_the_subdivisions_beats_the_beats() {
    // The eighths at 180 BPM fire like beats; a range that stops at 120 BPM (a conductor who
    // beats this piece in four, not eight) leaves only the beats at 90.
    let (activations, beats) = eighths_firing(&[]);
    let range = TempoRange::new(40.0, 120.0).expect("a valid range");
    let space = StateSpace::with_range(Evidence::Network, range);
    assert!(space.bpm(0) <= 120.0 && space.bpm(space.intervals.len() - 1) >= 40.0);
    let (online, _) = track_online_activations(&activations, &space);
    let offline = track_offline_activations(&activations, &space);
    for track in [&online, &offline] {
        let found = align_ictus(&track.beats, 30.0, &beats);
        assert!(
            (found.tempo_ratio.unwrap_or(0.0) - 1.0).abs() < 0.03,
            "{found:?}"
        );
        assert!(found.f_measure >= 0.9, "{found:?}");
    }
}

#[test]
fn tempo_ranges_that_cannot_be_tracked_are_refused() {
    for (slowest, fastest) in [
        (120.0, 60.0),
        (90.0, 90.0),
        (10.0, 120.0),
        (60.0, 400.0),
        (f64::NAN, 120.0),
        (60.0, f64::INFINITY),
        // Both ends inside one whole 90 Hz frame of each other.
        (179.0, 180.0),
    ] {
        let refused = TempoRange::new(slowest, fastest).expect_err("refused");
        assert!(refused.to_string().contains("tempo range"), "{refused}");
    }
    let own = TempoRange::for_evidence(Evidence::Network);
    let narrowed =
        TempoRange::for_evidence_within(Evidence::Network, None, Some(120.0)).expect("valid");
    assert_eq!(narrowed.slowest_bpm(), own.slowest_bpm());
    assert_eq!(narrowed.fastest_bpm(), 120.0);
}
