//! The benchmarks of `conductor bench`: the runtime's speed and accuracy against the reference
//! implementations of each kind, measured in one run on the same inputs, as ratios. Their
//! Python references and the `k` crate's are in `host/bench/`, with the packages they need.
//!
//! - [`generator`]: mel features and generation against librosa and onnxruntime;
//! - [`beats`]: the beat trackers against aubio and librosa, scored by mir_eval;
//! - [`conduct`]: whole conducting runs: the latency budget and the beat offset;
//! - [`ik`]: inverse kinematics against ikpy and `k`, and the retargeting throughput;
//! - [`listen`]: the live pipeline's inference time and latency;
//! - [`servos`]: the servo control cycle against its wire time;
//! - [`sim`]: the simulator's speed against MuJoCo's.

pub mod beats;
pub mod conduct;
pub mod generator;
pub mod ik;
pub mod listen;
pub mod servos;
pub mod sim;

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use conductor_models::contract::SAMPLE_RATE_HZ;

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
