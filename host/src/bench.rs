//! `conductor bench`: the runtime's speed against the Python reference implementations, measured
//! in one run on the same inputs, single-threaded on both sides.
//!
//! - mel features of 60 s of audio: [`MelExtractor`] versus librosa 0.11
//!   (`melspectrogram` + `power_to_db`);
//! - generation of 60 s: tract (with conductor's music-encoder kernels where the CPU has them,
//!   and alone) versus onnxruntime (one thread) on the same ONNX file.
//!
//! The Python side runs `host/bench/reference.py`; its packages are listed beside it.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use conductor_models::MelExtractor;
use conductor_models::contract::{MEL_FRAME_HZ, N_MELS, NOISE_DIM, SAMPLE_RATE_HZ};
use conductor_models::npy;

use crate::generate::draw_noise;
use crate::inference::{EncoderKernels, Fused, GeneratorModel};

/// Seconds of audio or motion each benchmark processes.
pub const BENCH_SECONDS: usize = 60;

/// Best and median wall time of repeated runs, in seconds.
#[derive(Clone, Copy, Debug, serde::Deserialize, serde::Serialize)]
pub struct Timing {
    /// Fastest run.
    pub best_s: f64,
    /// Median run.
    pub median_s: f64,
    /// Number of timed runs.
    pub runs: usize,
}

/// One benchmark: ours against the reference.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Comparison {
    /// What was measured.
    pub task: String,
    /// Our timing.
    pub ours: Timing,
    /// The reference's name.
    pub reference_name: String,
    /// The reference's timing, or why it could not run.
    pub reference: Result<Timing, String>,
}

impl Comparison {
    /// Reference time over ours (best runs): above 1 means we are faster.
    pub fn speedup(&self) -> Option<f64> {
        self.reference
            .as_ref()
            .ok()
            .map(|r| r.best_s / self.ours.best_s)
    }
}

/// Times `f` `runs` times after one warm-up run.
pub fn time_runs<T>(runs: usize, mut f: impl FnMut() -> T) -> Timing {
    std::hint::black_box(f());
    let mut times: Vec<f64> = (0..runs.max(1))
        .map(|_| {
            let start = Instant::now();
            std::hint::black_box(f());
            start.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    Timing {
        best_s: times[0],
        median_s: times[times.len() / 2],
        runs: times.len(),
    }
}

/// A deterministic minute of music-like audio: a chord progression with attacks, plus a little
/// noise, at [`SAMPLE_RATE_HZ`].
pub fn bench_audio(seconds: usize) -> Vec<f32> {
    let sr = SAMPLE_RATE_HZ as f64;
    let chords = [
        [261.63, 329.63, 392.0],
        [220.0, 261.63, 329.63],
        [174.61, 220.0, 261.63],
        [196.0, 246.94, 293.66],
    ];
    let mut state: u32 = 0x1234_5678;
    (0..seconds * SAMPLE_RATE_HZ as usize)
        .map(|i| {
            let t = i as f64 / sr;
            let beat = t * 2.0; // 120 BPM
            let chord = chords[(beat / 4.0) as usize % chords.len()];
            let envelope = (-(beat.fract()) * 3.0).exp();
            let tone: f64 = chord
                .iter()
                .map(|f| (2.0 * std::f64::consts::PI * f * t).sin())
                .sum::<f64>()
                / 3.0;
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let noise = (state >> 8) as f64 / (1u32 << 24) as f64 - 0.5;
            (0.5 * envelope * tone + 0.01 * noise) as f32
        })
        .collect()
}

/// Runs a Python reference script that prints its [`Timing`] as JSON.
pub(crate) fn run_reference(script: &Path, python: &str, args: &[&str]) -> Result<Timing, String> {
    let output = Command::new(python)
        .arg(script)
        .args(args)
        .output()
        .map_err(|e| format!("cannot run {python}: {e}"))?;
    if !output.status.success() {
        let stderr = String::from_utf8_lossy(&output.stderr);
        let last = stderr.lines().last().unwrap_or("").to_string();
        return Err(format!(
            "{} exited with {}: {last}",
            script.display(),
            output.status
        ));
    }
    serde_json::from_slice(&output.stdout).map_err(|e| format!("unreadable reference output: {e}"))
}

/// Options of a benchmark run.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    /// The generator model; without one, only the features are measured.
    pub model: Option<PathBuf>,
    /// The Python interpreter with librosa and onnxruntime.
    pub python: String,
    /// The reference script (`host/bench/reference.py`).
    pub script: PathBuf,
    /// Timed runs of each side.
    pub runs: usize,
    /// Folder for the shared inputs.
    pub work_dir: PathBuf,
}

/// Runs the benchmarks.
pub fn run(options: &BenchOptions) -> anyhow::Result<Vec<Comparison>> {
    use anyhow::Context;
    let mut results = Vec::new();
    let runs = options.runs.to_string();

    let audio = bench_audio(BENCH_SECONDS);
    let audio_path = options.work_dir.join("bench_audio.npy");
    npy::write_f32(&audio_path, &[audio.len() as u64], &audio)?;
    let mut extractor = MelExtractor::new();
    let ours = time_runs(options.runs, || extractor.extract(&audio));
    let reference = run_reference(
        &options.script,
        &options.python,
        &["mel", path_str(&audio_path)?, &runs],
    );
    results.push(Comparison {
        task: format!("mel features of {BENCH_SECONDS} s of audio"),
        ours,
        reference_name: "librosa 0.11".into(),
        reference,
    });

    if let Some(model_path) = &options.model {
        let mel = extractor
            .extract(&audio)
            .context("features of the benchmark audio")?;
        let frames = BENCH_SECONDS * MEL_FRAME_HZ as usize;
        let mel = &mel.as_flat()[..frames * N_MELS];
        let noise = draw_noise(BENCH_SECONDS, 0);
        let mel_path = options.work_dir.join("bench_mel.npy");
        let noise_path = options.work_dir.join("bench_noise.npy");
        npy::write_f32(&mel_path, &[1, frames as u64, N_MELS as u64], mel)?;
        npy::write_f32(
            &noise_path,
            &[1, BENCH_SECONDS as u64, NOISE_DIM as u64],
            &noise,
        )?;
        let reference = run_reference(
            &options.script,
            &options.python,
            &[
                "generate",
                path_str(model_path)?,
                path_str(&mel_path)?,
                path_str(&noise_path)?,
                &runs,
            ],
        );
        for kernels in [EncoderKernels::Fused, EncoderKernels::Tract] {
            let mut model = GeneratorModel::load_with(model_path, kernels)?;
            let fused = model.fused(BENCH_SECONDS)?;
            // The plan for 60 s is made above; time_runs' warm-up run absorbs the rest.
            let mut failure = None;
            let ours = time_runs(options.runs, || {
                if let Err(e) = model.run(mel, &noise) {
                    failure = Some(e);
                }
            });
            if let Some(e) = failure {
                return Err(e.into());
            }
            let kernels = if fused == Fused::default() {
                "tract alone".to_string()
            } else {
                format!(
                    "tract + ours: {} convs, {} pools",
                    fused.residual_layers, fused.pools
                )
            };
            results.push(Comparison {
                task: format!("generation of {BENCH_SECONDS} s ({kernels})"),
                ours,
                reference_name: "onnxruntime, 1 thread".into(),
                reference: reference.clone(),
            });
        }
    }
    Ok(results)
}

fn path_str(path: &Path) -> anyhow::Result<&str> {
    path.to_str()
        .ok_or_else(|| anyhow::anyhow!("{} is not valid UTF-8", path.display()))
}

/// Formats the results as a table with the ratios.
pub fn report(results: &[Comparison]) -> String {
    let mut out = String::from(
        "task                                                 ours (best/median)      reference (best/median)             speed-up\n",
    );
    for r in results {
        let reference = match &r.reference {
            Ok(t) => format!(
                "{}: {:.1}/{:.1} ms",
                r.reference_name,
                t.best_s * 1e3,
                t.median_s * 1e3
            ),
            Err(e) => format!("{}: not measured ({e})", r.reference_name),
        };
        let ratio = r
            .speedup()
            .map_or_else(|| "—".to_string(), |s| format!("{s:.2}×"));
        out.push_str(&format!(
            "{:<52} {:>8.1}/{:<8.1} ms     {:<35} {}\n",
            r.task,
            r.ours.best_s * 1e3,
            r.ours.median_s * 1e3,
            reference,
            ratio
        ));
    }
    out
}
