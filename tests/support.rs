//! Helpers of the workspace-level tests: where the shared reference data lives, and small test
//! files made on the fly.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// The workspace root.
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default()
}

/// The JSON file at `path`; panics naming the file when it is missing or malformed.
pub fn read_json(path: &Path) -> serde_json::Value {
    read_json_as(path)
}

/// The JSON file at `path` as a `T`; panics naming the file when it is missing, malformed or
/// not a `T`.
pub fn read_json_as<T: serde::de::DeserializeOwned>(path: &Path) -> T {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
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

/// `../shared/robots` beside the workspace (or `$CONDUCTOR_ROBOTS_DIR`): the real robot
/// descriptions (ROBOTIS OP3, Unitree G1). Absent: says so, or under `CI=true` fails.
pub fn shared_robots_dir(test: &str) -> Option<PathBuf> {
    let dir = std::env::var_os("CONDUCTOR_ROBOTS_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("../shared/robots"));
    if dir.join("robotis_op3/op3.xml").is_file() {
        Some(dir)
    } else if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!(
            "{test}: the real robot descriptions are not at {} and CI=true (CI must have them)",
            dir.display()
        );
    } else {
        eprintln!(
            "SKIPPED {test}: the real robot descriptions are not at {} (set CONDUCTOR_ROBOTS_DIR)",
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

/// A PulseAudio server of the test's own (in a temporary runtime folder) with one null sink,
/// `stage`, whose monitor records what is played into it: sound without hardware. cpal reaches it
/// through ALSA's pulse plugin (`alsa:pulse`). Killed when dropped.
pub struct SoundServer {
    runtime_dir: tempfile::TempDir,
}

impl SoundServer {
    /// Starts one; without `pulseaudio` on PATH, says so and gives `None` (under `CI=true`,
    /// where CI installs it, fails instead).
    pub fn start(test: &str) -> Option<Self> {
        let found = Command::new("pulseaudio").arg("--version").output().is_ok();
        if !found {
            assert!(
                !std::env::var("CI").is_ok_and(|v| v == "true"),
                "{test}: no pulseaudio on PATH and CI=true (.ci/run installs it)"
            );
            eprintln!(
                "SKIPPED {test}: no pulseaudio (apt-get install pulseaudio pulseaudio-utils libasound2-plugins)"
            );
            return None;
        }
        let server = Self {
            runtime_dir: tempfile::tempdir().expect("a runtime folder"),
        };
        let started = server
            .command("pulseaudio")
            .args([
                "-D",
                "--exit-idle-time=-1",
                "-n",
                "--load=module-native-protocol-unix",
                "--load=module-null-sink sink_name=stage",
            ])
            .output()
            .expect("pulseaudio runs");
        assert!(
            started.status.success(),
            "{test}: pulseaudio did not start: {}",
            String::from_utf8_lossy(&started.stderr)
        );
        let deadline = Instant::now() + Duration::from_secs(10);
        while !server
            .command("pactl")
            .arg("info")
            .output()
            .is_ok_and(|o| o.status.success())
        {
            assert!(
                Instant::now() < deadline,
                "{test}: pulseaudio does not answer"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        Some(server)
    }

    /// `program`, talking to this server (and playing into `stage` by default).
    pub fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut command = Command::new(program);
        command
            .env("XDG_RUNTIME_DIR", self.runtime_dir.path())
            .env("PULSE_SINK", "stage");
        command
    }

    /// Adds a source, `name`, that delivers whatever is written into the FIFO it returns (mono
    /// 32-bit floats at 22 050 Hz) as soon as it is written: an input device as fast or as slow
    /// as its writer, or one that gives samples that are not numbers.
    pub fn pipe_source(&self, name: &str) -> PathBuf {
        let fifo = self.runtime_dir.path().join(format!("{name}.fifo"));
        let loaded = self
            .command("pactl")
            .args([
                "load-module",
                "module-pipe-source",
                &format!("source_name={name}"),
                &format!("file={}", fifo.display()),
                "format=float32le",
                "rate=22050",
                "channels=1",
            ])
            .output()
            .expect("pactl runs");
        assert!(
            loaded.status.success(),
            "module-pipe-source: {}",
            String::from_utf8_lossy(&loaded.stderr)
        );
        fifo
    }

    /// Stops the server (as when the sound server dies under a running program).
    pub fn kill(&self) {
        let _ = self.command("pulseaudio").arg("--kill").output();
    }
}

impl Drop for SoundServer {
    fn drop(&mut self) {
        self.kill();
    }
}
