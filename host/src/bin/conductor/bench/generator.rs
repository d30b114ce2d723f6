//! `conductor bench` without a mode: the runtime's speed against the Python reference implementations, measured
//! in one run on the same inputs, single-threaded on both sides.
//!
//! - mel features of 60 s of audio: [`MelExtractor`] versus librosa 0.11
//!   (`melspectrogram` + `power_to_db`);
//! - generation of 60 s: tract (with conductor's music-encoder kernels where the CPU has them,
//!   and alone) versus onnxruntime (one thread) on the same ONNX file.
//!
//! The Python side runs `host/bench/reference.py`; its packages are listed beside it.

use std::path::{Path, PathBuf};

use conductor_models::MelExtractor;
use conductor_models::contract::{MEL_FRAME_HZ, N_MELS, NOISE_DIM};
use conductor_models::npy;

use conductor_host::inference::offline::draw_noise;
use conductor_host::inference::{EncoderKernels, Fused, GeneratorModel};

use super::{BENCH_SECONDS, Comparison, bench_audio, run_reference, time_runs};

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
                    "tract + ours: {} convs ({}), {} pools",
                    fused.residual_layers,
                    conductor_models::kernels::Simd::chosen().map_or("none", |s| s.name()),
                    fused.pools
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
