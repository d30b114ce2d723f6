//! Helpers of the workspace-level tests: where the shared reference data lives, and small test
//! files made on the fly.

use std::path::{Path, PathBuf};

/// The workspace root.
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default()
}

/// `../shared/reference/virtualconductor` beside the workspace (or `$CONDUCTOR_REFERENCE_DIR`),
/// when present. When it is absent, says so on stderr, so that a skipped parity test is visible;
/// under `CI=true` (CI always has it) its absence fails the test instead.
pub fn reference_dir(test: &str) -> Option<PathBuf> {
    let dir = std::env::var_os("CONDUCTOR_REFERENCE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("../shared/reference/virtualconductor"));
    if dir.join("M2SGAN_official_pretrained.pt").is_file() {
        Some(dir)
    } else if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!(
            "{test}: the official reference data is not at {} and CI=true (CI must have it)",
            dir.display()
        );
    } else {
        eprintln!(
            "SKIPPED {test}: the official reference data is not at {} (it is in CI; set CONDUCTOR_REFERENCE_DIR to run this locally)",
            dir.display()
        );
        None
    }
}

/// The names of the reference pieces (`NAME.wav`, `NAME.mel.npy`, ...) in `outputs/`.
pub fn reference_pieces(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir.join("outputs"))
        .map(|entries| {
            entries
                .filter_map(|e| e.ok())
                .filter_map(|e| {
                    e.file_name()
                        .to_str()
                        .and_then(|n| n.strip_suffix(".wav"))
                        .map(str::to_string)
                })
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    names
}

/// Writes interleaved samples in [-1, 1] as a 16-bit PCM wav file.
pub use conductor_models::wav::write_pcm16 as write_wav_i16;

/// The largest absolute difference of two equally long slices.
pub fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len(), "lengths differ");
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// The `conductor` binary of this build (`target/<profile>/conductor`), built on demand when a
/// test of this crate runs without the rest of the workspace.
pub fn conductor_binary() -> PathBuf {
    static BUILT: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BUILT
        .get_or_init(|| {
            let exe = std::env::current_exe().expect("test executable path");
            // target/<profile>/deps/<test> → target/<profile>/conductor
            let profile_dir = exe
                .parent()
                .and_then(Path::parent)
                .expect("target/<profile>");
            let binary = profile_dir.join(format!("conductor{}", std::env::consts::EXE_SUFFIX));
            if !binary.is_file() {
                let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
                let mut build = std::process::Command::new(cargo);
                build.args(["build", "-p", "conductor-host", "--bin", "conductor"]);
                if profile_dir.file_name().is_some_and(|n| n == "release") {
                    build.arg("--release");
                }
                let status = build
                    .current_dir(workspace_root())
                    .status()
                    .expect("run cargo build");
                assert!(status.success(), "building conductor failed");
            }
            binary
        })
        .clone()
}
