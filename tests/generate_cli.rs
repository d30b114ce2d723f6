//! `conductor generate` end to end: official weights imported to ONNX, run with tract on whole
//! pieces, against the official outputs.
#![cfg(feature = "train")]

use std::path::{Path, PathBuf};
use std::process::Command;

use burn::tensor::Device;

use conductor_host::inference::PulsedGenerator;
use conductor_host::inference::generate_motion;
use conductor_host::inference::{EncoderKernels, Fused, GeneratorModel};
use conductor_models::generator::{self, onnx};
use conductor_models::kernels::ResidualConv3x3;
use conductor_models::npy;
use conductor_tests::{conductor_binary, max_abs_diff, reference_dir, write_wav_i16};

/// Imports the official generator once per test process.
fn official_onnx(dir: &Path) -> PathBuf {
    static MODEL: std::sync::OnceLock<(tempfile::TempDir, PathBuf)> = std::sync::OnceLock::new();
    MODEL
        .get_or_init(|| {
            let tmp = tempfile::tempdir().expect("temp dir");
            let path = tmp.path().join("m2sgan.onnx");
            let generator = generator::load_official(
                &dir.join("M2SGAN_official_pretrained.pt"),
                &Device::default(),
            )
            .expect("import the official checkpoint");
            onnx::write_onnx(&generator, &path).expect("export");
            (tmp, path)
        })
        .1
        .clone()
}

#[test]
fn tract_reproduces_the_official_motion_within_1e_4() {
    let Some(dir) = reference_dir("tract_reproduces_the_official_motion_within_1e_4") else {
        return;
    };
    let mut model = GeneratorModel::load(&official_onnx(&dir)).expect("tract loads the export");
    for name in ["bach_bwv66_6", "beethoven_op18no1_m1"] {
        let out = dir.join("outputs");
        let noise = npy::read_f32(&out.join(format!("{name}.noise.npy"))).expect("noise");
        let seconds = noise.shape[1] as usize;
        let mel = npy::read_f32(&out.join(format!("{name}.mel.npy"))).expect("mel");
        let expected = npy::read_f32(&out.join(format!("{name}.motion.npy"))).expect("motion");
        // The official code runs the network on the first 90·S mel frames.
        let mel = &mel.values[..seconds * 90 * 128];
        let direct = model.run(mel, &noise.values).expect("one window");
        let worst = max_abs_diff(&direct, &expected.values);
        eprintln!("{name}: tract max |Δ| = {worst:.2e}");
        assert!(worst <= 1e-4, "{name}: max |Δ| = {worst}");
        // A piece of at most 60 s is one window: the windowed path is the same computation.
        let windowed =
            generate_motion(&mut model, mel, &noise.values, |_, _| {}).expect("generate");
        assert_eq!(windowed.frames(), seconds * 30);
        assert!(max_abs_diff(windowed.as_flat(), &expected.values) <= 1e-4);
    }
}

/// Runs `conductor generate AUDIO --model MODEL --seed SEED -o OUTPUT` and requires success.
#[test]
fn the_music_encoder_on_conductors_kernels_gives_tracts_motion() {
    let Some(dir) = reference_dir("the_music_encoder_on_conductors_kernels_gives_tracts_motion")
    else {
        return;
    };
    let path = official_onnx(&dir);
    let mut fused = GeneratorModel::load(&path).expect("loads");
    let mut tract = GeneratorModel::load_with(&path, EncoderKernels::Tract).expect("loads");
    let out = dir.join("outputs");
    let noise = npy::read_f32(&out.join("bach_bwv66_6.noise.npy")).expect("noise");
    let seconds = noise.shape[1] as usize;
    let mel = npy::read_f32(&out.join("bach_bwv66_6.mel.npy")).expect("mel");
    let mel = &mel.values[..seconds * 90 * 128];
    // All seven residual layers (where the CPU has the kernel) and the three separable pools.
    let residual_layers = if ResidualConv3x3::available() {
        7
    } else {
        eprintln!("this CPU has neither AVX-512F nor AVX2: tract runs the convolutions");
        0
    };
    let expected = Fused {
        residual_layers,
        pools: 3,
    };
    assert_eq!(fused.fused(seconds).expect("plan"), expected);
    assert_eq!(tract.fused(seconds).expect("plan"), Fused::default());
    let a = fused.run(mel, &noise.values).expect("runs");
    let b = tract.run(mel, &noise.values).expect("runs");
    let worst = max_abs_diff(&a, &b);
    eprintln!("conductor's kernels vs tract's: max |Δ| = {worst:.2e}");
    // Both are f32 sums of the same products in different orders.
    assert!(worst <= 1e-5, "max |Δ| = {worst}");
}

/// The network's own motion (`--sync none`: no beat lock), as the official code makes it.
fn generate_with_seed(audio: &Path, model: &Path, seed: u64, output: &Path) {
    let run = Command::new(conductor_binary())
        .arg("generate")
        .arg(audio)
        .arg("--model")
        .arg(model)
        .args(["--sync", "none"])
        .arg("--seed")
        .arg(seed.to_string())
        .arg("-o")
        .arg(output)
        .output()
        .expect("run conductor");
    assert!(
        run.status.success(),
        "conductor failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
}

/// Largest frame-to-frame change of any coordinate between frames `t` and `t + 1`.
fn step(values: &[f32], t: usize) -> f32 {
    let (a, b) = (
        &values[t * 26..(t + 1) * 26],
        &values[(t + 1) * 26..(t + 2) * 26],
    );
    max_abs_diff(a, b)
}

#[test]
fn a_three_minute_file_gives_5400_frames_without_a_seam() {
    let Some(dir) = reference_dir("a_three_minute_file_gives_5400_frames_without_a_seam") else {
        return;
    };
    let model = official_onnx(&dir);
    let tmp = tempfile::tempdir().expect("temp dir");
    // Three minutes of music: the two reference pieces, looped, at 44.1 kHz stereo.
    let pieces: Vec<Vec<f32>> = ["bach_bwv66_6", "beethoven_op18no1_m1"]
        .iter()
        .map(|name| {
            conductor_host::audio::load_for_features(
                &dir.join("outputs").join(format!("{name}.wav")),
            )
            .expect("reference audio")
        })
        .collect();
    let mono: Vec<f32> = pieces
        .iter()
        .cycle()
        .flatten()
        .copied()
        .take(180 * 22_050)
        .collect();
    let upsampled = conductor_host::audio::resample_mono(&mono, 22_050, 44_100).expect("resample");
    let interleaved: Vec<f32> = upsampled.iter().flat_map(|&v| [v, v * 0.8]).collect();
    let wav = tmp.path().join("three_minutes.wav");
    write_wav_i16(&wav, &interleaved, 2, 44_100).expect("write wav");
    let output = tmp.path().join("motion.npy");

    generate_with_seed(&wav, &model, 11, &output);
    let motion = npy::read_f32(&output).expect("motion.npy");
    assert_eq!(motion.shape, vec![5400, 13, 2]);
    let values = &motion.values;
    assert!(
        values
            .iter()
            .all(|v| v.is_finite() && (0.0..=1.0).contains(v))
    );

    // No seam: around every window boundary (windows start every 50 s, the last at 120 s) the
    // motion moves no faster than it does elsewhere in the piece.
    let steps: Vec<f32> = (0..5399).map(|t| step(values, t)).collect();
    let mut sorted = steps.clone();
    sorted.sort_by(f32::total_cmp);
    let p99 = sorted[sorted.len() * 99 / 100];
    for boundary_s in [50usize, 60, 100, 110, 120] {
        let t = boundary_s * 30;
        let local = steps[t - 15..t + 15].iter().fold(0.0f32, |m, &v| m.max(v));
        assert!(
            local <= 1.5 * p99,
            "step of {local} at {boundary_s} s, 99th percentile {p99}"
        );
    }

    // Same seed, same motion.
    let again = tmp.path().join("again.npy");
    generate_with_seed(&wav, &model, 11, &again);
    assert_eq!(npy::read_f32(&again).expect("again").values, motion.values);
}

/// A reference piece: the official mel frames the network saw, the noise, and its motion.
struct Piece {
    seconds: usize,
    mel: Vec<f32>,
    noise: Vec<f32>,
    motion: Vec<f32>,
}

fn piece(dir: &Path, name: &str) -> Piece {
    let out = dir.join("outputs");
    let noise = npy::read_f32(&out.join(format!("{name}.noise.npy"))).expect("noise");
    let seconds = noise.shape[1] as usize;
    let mut mel = npy::read_f32(&out.join(format!("{name}.mel.npy")))
        .expect("mel")
        .values;
    // The official code runs the network on the first 90·S mel frames.
    mel.truncate(seconds * 90 * 128);
    let motion = npy::read_f32(&out.join(format!("{name}.motion.npy"))).expect("motion");
    Piece {
        seconds,
        mel,
        noise: noise.values,
        motion: motion.values,
    }
}

/// The largest difference of two keypoint sequences on `frames`.
fn max_diff_on(a: &[f32], b: &[f32], frames: &std::ops::Range<usize>) -> f32 {
    max_abs_diff(
        &a[frames.start * 26..frames.end * 26],
        &b[frames.start * 26..frames.end * 26],
    )
}

/// Interior frames of a piece: beyond `margin` frames of either end.
fn interior(frames: usize, margin: usize) -> std::ops::Range<usize> {
    margin..frames.saturating_sub(margin)
}

/// Runs the pulsed generator over a whole piece, then silence until its lookahead is out;
/// returns the keypoint values aligned with the piece's frames.
fn stream(pulsed: &mut PulsedGenerator, mel: &[f32], noise: &[f32], seconds: usize) -> Vec<f32> {
    let delay = pulsed.delay_frames();
    let extra = delay.div_ceil(30) + 1;
    // Silence after the piece, with noise drawn on (zeros here).
    let mut noise = noise.to_vec();
    noise.resize((seconds + extra) * 8, 0.0);
    let mut streamed = Vec::new();
    let mut mel = mel.to_vec();
    mel.resize((seconds + extra) * 90 * 128, 0.0);
    let started = std::time::Instant::now();
    for three in mel.chunks_exact(3 * 128) {
        streamed.extend(pulsed.push(three, &noise).expect("a pulse"));
    }
    eprintln!(
        "{} pulses, {:.3} ms each",
        pulsed.pulses(),
        started.elapsed().as_secs_f64() * 1e3 / pulsed.pulses() as f64
    );
    streamed[delay * 26..(delay + seconds * 30) * 26].to_vec()
}

#[test]
fn the_pulsable_rewrite_changes_only_the_ends_and_the_generator_pulses() {
    let Some(dir) =
        reference_dir("the_pulsable_rewrite_changes_only_the_ends_and_the_generator_pulses")
    else {
        return;
    };
    let pulsed = PulsedGenerator::load(&official_onnx(&dir)).expect("tract-pulse streams it");
    let delay = pulsed.delay_frames();
    eprintln!(
        "pulsed generator: lookahead {delay} frames ({:.2} s), {:?}",
        pulsed.delay_s(),
        pulsed.rewrites()
    );
    // Every reflect pad along time and every padded average pool of the network.
    assert_eq!(pulsed.rewrites().reflect_pads, 19);
    assert_eq!(pulsed.rewrites().average_pools, 6);
    // The official network looks several seconds ahead.
    assert!((150..=400).contains(&delay), "lookahead {delay} frames");
    let mut twin = GeneratorModel::load_pulsable(&official_onnx(&dir)).expect("loads");
    for name in ["bach_bwv66_6", "beethoven_op18no1_m1"] {
        let p = piece(&dir, name);
        let whole = twin.run(&p.mel, &p.noise).expect("runs");
        // Zero padding in place of reflect padding reaches as far as the lookahead.
        let frames = interior(p.seconds * 30, delay + 30);
        assert!(frames.len() >= 150, "{name}: too short for an interior");
        let worst = max_diff_on(&whole, &p.motion, &frames);
        eprintln!("{name}: rewritten vs official on frames {frames:?}: max |Δ| = {worst:.2e}");
        assert!(worst <= 1e-4, "{name}: max |Δ| = {worst}");
    }
}

#[test]
fn the_pulsed_generator_streams_the_offline_motion_on_interior_frames() {
    let Some(dir) =
        reference_dir("the_pulsed_generator_streams_the_offline_motion_on_interior_frames")
    else {
        return;
    };
    let mut twin = GeneratorModel::load_pulsable(&official_onnx(&dir)).expect("loads");
    for name in ["bach_bwv66_6", "beethoven_op18no1_m1"] {
        let p = piece(&dir, name);
        let mut pulsed = PulsedGenerator::load(&official_onnx(&dir)).expect("loads");
        let streamed = stream(&mut pulsed, &p.mel, &p.noise, p.seconds);
        let whole = twin.run(&p.mel, &p.noise).expect("runs");
        // From the start (both pad with zeros there) to a lookahead before the end (the stream
        // goes on into silence where the whole sequence ends in padding).
        let delay = pulsed.delay_frames();
        let head = 0..p.seconds * 30 - delay - 30;
        let worst = max_diff_on(&streamed, &whole, &head);
        eprintln!(
            "{name}: pulsed vs the same network on the whole piece, frames {head:?}: max |Δ| = {worst:.2e}"
        );
        assert!(worst <= 1e-4, "{name}: max |Δ| = {worst}");
        // And against the official model, where its reflect padding does not reach.
        let frames = interior(p.seconds * 30, delay + 30);
        let worst = max_diff_on(&streamed, &p.motion, &frames);
        eprintln!("{name}: pulsed vs official on frames {frames:?}: max |Δ| = {worst:.2e}");
        assert!(worst <= 1e-4, "{name}: max |Δ| = {worst}");
    }
}

/// `conductor generate --seed 3` and `conductor listen --seed 3 EXTRA…` on the Bach reference:
/// (offline keypoints, listened keypoints, listen's stderr, how long listen took).
fn generate_and_listen(
    dir: &Path,
    extra: &[&str],
) -> (npy::NpyArray, npy::NpyArray, String, std::time::Duration) {
    let model = official_onnx(dir);
    let audio = dir.join("outputs/bach_bwv66_6.wav");
    let tmp = tempfile::tempdir().expect("temp dir");
    let offline = tmp.path().join("offline.npy");
    generate_with_seed(&audio, &model, 3, &offline);
    let recorded = tmp.path().join("listened.npy");
    let started = std::time::Instant::now();
    let out = Command::new(conductor_binary())
        .arg("listen")
        .arg(&audio)
        .arg("--model")
        .arg(&model)
        .args(["--seed", "3"])
        .args(extra)
        .arg("--record")
        .arg(&recorded)
        .output()
        .expect("runs");
    let took = started.elapsed();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{stderr}");
    let offline = npy::read_f32(&offline).expect("offline keypoints");
    let listened = npy::read_f32(&recorded).expect("recorded keypoints");
    assert_eq!(listened.shape, offline.shape);
    (offline, listened, stderr, took)
}

#[test]
fn listen_in_real_time_records_the_offline_keypoints_on_interior_frames() {
    let Some(dir) =
        reference_dir("listen_in_real_time_records_the_offline_keypoints_on_interior_frames")
    else {
        return;
    };
    let (offline, listened, stderr, took) = generate_and_listen(&dir, &[]);
    assert!(stderr.contains("lookahead 264 frames (8.80 s)"), "{stderr}");
    let frames = offline.shape[0] as usize;
    // Real time: no faster than the audio itself.
    assert!(took.as_secs_f64() >= frames as f64 / 30.0 * 0.95);
    let interior = interior(frames, 264 + 30);
    let worst = max_diff_on(&listened.values, &offline.values, &interior);
    eprintln!("listen vs generate on frames {interior:?}: max |Δ| = {worst:.2e}\n{stderr}");
    assert!(worst <= 1e-4, "max |Δ| = {worst}");
}

#[test]
fn a_bounded_lookahead_trades_a_little_quality_for_latency() {
    let Some(dir) = reference_dir("a_bounded_lookahead_trades_a_little_quality_for_latency") else {
        return;
    };
    let (offline, bounded, stderr, _) =
        generate_and_listen(&dir, &["--lookahead-s", "4", "--window-s", "12"]);
    assert!(stderr.contains("overruns 0"), "{stderr}");
    let frames = offline.shape[0] as usize;
    let interior = interior(frames, 264 + 30);
    let (a, b) = (
        &bounded.values[interior.start * 26..interior.end * 26],
        &offline.values[interior.start * 26..interior.end * 26],
    );
    let mean = a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f32>() / a.len() as f32;
    let worst = max_abs_diff(a, b);
    eprintln!("4 s lookahead in a 12 s window vs offline: mean |Δ| {mean:.4}, max {worst:.3}");
    // Measured 0.0019 and 0.05 (the keypoints' spread is 0.12): close, not equal.
    assert!(mean < 0.01 && worst < 0.15, "mean {mean}, max {worst}");
}

#[test]
fn the_streaming_variant_looks_at_most_half_a_second_ahead_and_pulses() {
    use burn::tensor::{Distribution, Tensor};
    use generator::{Generator, GeneratorShape};
    let device = Device::default();
    let shape = GeneratorShape {
        lookahead_frames: Some(8),
    };
    let model = Generator::with_shape(&device, shape);
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("streaming.onnx");
    onnx::write_onnx(&model, &path).expect("export");
    let seconds = 12;
    let mel: Vec<f32> = Tensor::<2>::random(
        [seconds * 90, 128],
        Distribution::Uniform(0.0, 1.0),
        &device,
    )
    .into_data()
    .try_to_vec()
    .unwrap();
    let noise: Vec<f32> =
        Tensor::<2>::random([seconds, 8], Distribution::Normal(0.0, 1.0), &device)
            .into_data()
            .try_to_vec()
            .unwrap();
    let mut pulsed = PulsedGenerator::load(&path).expect("tract-pulse streams the variant");
    // The decoder's 8 frames plus the music encoder's centred 3×3 convolutions and pools.
    let delay = pulsed.delay_frames();
    eprintln!(
        "streaming variant: lookahead {delay} frames ({:.2} s)",
        pulsed.delay_s()
    );
    assert!(delay <= 15, "lookahead {delay} frames is more than 0.5 s");
    let streamed = stream(&mut pulsed, &mel, &noise, seconds);
    let whole = GeneratorModel::load_pulsable(&path)
        .expect("loads")
        .run(&mel, &noise)
        .expect("runs");
    let head = 0..seconds * 30 - delay - 30;
    let worst = max_diff_on(&streamed, &whole, &head);
    assert!(worst <= 1e-4, "pulsed vs whole: max |Δ| = {worst}");
}
