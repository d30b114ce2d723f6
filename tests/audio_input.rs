//! Audio files of other rates and channel counts, and bad files.

use conductor_host::audio::{AudioError, decode_file, load_for_features};
use conductor_models::{MelError, MelExtractor};
use conductor_tests::write_wav_i16;

fn tone(freq_hz: f64, rate_hz: u32, seconds: f64) -> Vec<f32> {
    let n = (seconds * rate_hz as f64) as usize;
    (0..n)
        .map(|i| {
            0.5 * (2.0 * std::f64::consts::PI * freq_hz * i as f64 / rate_hz as f64).sin() as f32
        })
        .collect()
}

#[test]
fn stereo_44k_is_mixed_down_and_resampled_to_22050() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("stereo.wav");
    // Left: a 440 Hz tone; right: silence. The mix-down halves it.
    let left = tone(440.0, 44_100, 2.0);
    let interleaved: Vec<f32> = left.iter().flat_map(|&l| [l, 0.0]).collect();
    write_wav_i16(&path, &interleaved, 2, 44_100).expect("write wav");

    let decoded = decode_file(&path).expect("decodes");
    assert_eq!((decoded.sample_rate_hz, decoded.channels), (44_100, 2));
    assert_eq!(decoded.samples.len(), left.len());
    let peak = decoded.samples.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!((peak - 0.25).abs() < 1e-3, "peak {peak}");

    let samples = load_for_features(&path).expect("loads");
    assert!(
        (samples.len() as i64 - 44_100).abs() <= 1,
        "{} samples",
        samples.len()
    );
    let expected = tone(440.0, 22_050, 2.0);
    let worst = samples[2000..40000]
        .iter()
        .zip(&expected[2000..40000])
        .map(|(a, b)| (a - 0.5 * b).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 2e-3, "resampled tone off by {worst}");
}

#[test]
fn features_of_the_same_music_agree_across_sample_rates() {
    let dir = tempfile::tempdir().expect("temp dir");
    let native = dir.path().join("native.wav");
    let other = dir.path().join("other.wav");
    write_wav_i16(&native, &tone(660.0, 22_050, 3.0), 1, 22_050).expect("write");
    write_wav_i16(&other, &tone(660.0, 48_000, 3.0), 1, 48_000).expect("write");
    let mut mel = MelExtractor::new();
    let a = mel
        .extract(&load_for_features(&native).expect("native"))
        .expect("mel");
    let b = mel
        .extract(&load_for_features(&other).expect("other"))
        .expect("mel");
    assert_eq!(a.frames(), b.frames());
    // Interior frames: the resampler's band limit only changes the quiet high bands slightly.
    let interior = 20 * 128..(a.frames() - 20) * 128;
    let worst = a.as_flat()[interior.clone()]
        .iter()
        .zip(&b.as_flat()[interior])
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 0.05, "features differ by {worst}");
}

#[test]
fn bad_files_are_errors_that_name_the_file() {
    let dir = tempfile::tempdir().expect("temp dir");

    let missing = dir.path().join("missing.wav");
    let err = decode_file(&missing).expect_err("missing");
    assert!(
        matches!(err, AudioError::Io { .. }) && err.to_string().contains("missing.wav"),
        "{err}"
    );

    let empty = dir.path().join("empty.wav");
    std::fs::write(&empty, b"").expect("write");
    let err = decode_file(&empty).expect_err("empty");
    assert!(err.to_string().contains("empty.wav"), "{err}");

    let text = dir.path().join("notes.mp3");
    std::fs::write(
        &text,
        "these are not the sounds you are looking for\n".repeat(50),
    )
    .expect("write");
    let err = decode_file(&text).expect_err("not audio");
    assert!(
        matches!(err, AudioError::NotAudio { .. }) && err.to_string().contains("notes.mp3"),
        "{err}"
    );

    let no_samples = dir.path().join("silent.wav");
    write_wav_i16(&no_samples, &[], 1, 22_050).expect("write");
    let err = decode_file(&no_samples).expect_err("no samples");
    assert!(
        matches!(err, AudioError::Empty { .. }) && err.to_string().contains("silent.wav"),
        "{err}"
    );

    // A wav whose header promises more data than the file holds is cut short: the samples that
    // are there decode, nothing is invented.
    let truncated = dir.path().join("truncated.wav");
    write_wav_i16(&truncated, &tone(440.0, 22_050, 1.0), 1, 22_050).expect("write");
    let bytes = std::fs::read(&truncated).expect("read");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).expect("write");
    let written = tone(440.0, 22_050, 1.0);
    let present = (bytes.len() / 2 - 44) / 2; // whole 16-bit samples after the 44-byte header
    let audio = decode_file(&truncated).expect("the samples that are there decode");
    assert_eq!(audio.samples.len(), present);
    for (i, (got, want)) in audio.samples.iter().zip(&written).enumerate() {
        assert!(
            (got - want).abs() <= 1.0 / 32_767.0,
            "sample {i}: {got} vs {want}"
        );
    }

    // Too short for one 90 Hz frame.
    let short = dir.path().join("click.wav");
    write_wav_i16(&short, &tone(440.0, 22_050, 0.005), 1, 22_050).expect("write");
    let samples = load_for_features(&short).expect("decodes");
    let err = MelExtractor::new()
        .extract(&samples)
        .expect_err("too short");
    assert!(matches!(err, MelError::TooShort { .. }), "{err}");
}

/// Converts `wav` to `ext` with sox; CI installs sox, a local run without it says so and skips.
fn sox_convert(wav: &std::path::Path, ext: &str) -> Option<std::path::PathBuf> {
    let out = wav.with_extension(ext);
    match std::process::Command::new("sox")
        .arg(wav)
        .arg(&out)
        .output()
    {
        Ok(o) if o.status.success() => Some(out),
        Ok(o) => panic!(
            "sox could not write {ext}: {}",
            String::from_utf8_lossy(&o.stderr)
        ),
        Err(e) => {
            eprintln!("SKIPPED {ext} decoding: sox is not installed ({e}); .ci/run installs it");
            None
        }
    }
}

#[test]
fn flac_mp3_and_ogg_vorbis_decode_like_the_wav() {
    let dir = tempfile::tempdir().expect("temp dir");
    let wav = dir.path().join("piece.wav");
    let left = tone(523.25, 44_100, 2.0);
    let right = tone(392.0, 44_100, 2.0);
    let interleaved: Vec<f32> = left
        .iter()
        .zip(&right)
        .flat_map(|(&l, &r)| [l, r])
        .collect();
    write_wav_i16(&wav, &interleaved, 2, 44_100).expect("write wav");
    let reference = decode_file(&wav).expect("wav decodes");
    let mut mel = MelExtractor::new();
    let reference_mel = mel
        .extract(&load_for_features(&wav).expect("wav"))
        .expect("mel");

    for ext in ["flac", "mp3", "ogg"] {
        let Some(path) = sox_convert(&wav, ext) else {
            continue;
        };
        let decoded = decode_file(&path).unwrap_or_else(|e| panic!("{ext}: {e}"));
        assert_eq!(
            (decoded.sample_rate_hz, decoded.channels),
            (44_100, 2),
            "{ext}"
        );
        // mp3 adds encoder delay and padding (about 50 ms); the others keep the length.
        let slack = if ext == "mp3" { 4096 } else { 0 };
        assert!(
            decoded.samples.len().abs_diff(reference.samples.len()) <= slack,
            "{ext}: {} samples, wav has {}",
            decoded.samples.len(),
            reference.samples.len()
        );
        if ext == "flac" {
            assert_eq!(decoded.samples, reference.samples, "flac is lossless");
        }
        // The features see the same two tones: the loudest band of a middle frame agrees.
        let features = mel
            .extract(&load_for_features(&path).expect("loads"))
            .expect("mel");
        let loudest = |frame: &[f32]| {
            frame
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(b.1))
                .map(|(i, _)| i)
        };
        let t = reference_mel.frames() / 2;
        assert_eq!(
            loudest(features.frame(t)),
            loudest(reference_mel.frame(t)),
            "{ext}"
        );
    }
}
