//! A training run's folder: its configuration, log, checkpoints and the step it reached, so that
//! a run can stop and resume where it was.
//!
//! `config.json` (what was asked), `log.jsonl` (one JSON object per logged step),
//! `state.json` (the last checkpoint's step), `NAME.bpk` and `NAME.optim.bpk` (burn's module and
//! optimiser records).

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde::de::DeserializeOwned;

/// Errors of a run's folder; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A file or folder could not be read or written.
    #[error("{path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A JSON file is malformed.
    #[error("{path}: {reason}")]
    Json {
        /// The file.
        path: PathBuf,
        /// serde's message.
        reason: String,
    },
    /// A checkpoint could not be saved or loaded.
    #[error("{path}: {reason}")]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// burn's message.
        reason: String,
    },
    /// The folder holds a run with another configuration.
    #[error(
        "{path}: the run was started with another configuration; resume it with the same options, or use a new folder"
    )]
    ConfigChanged {
        /// `config.json`.
        path: PathBuf,
    },
    /// The folder already holds a run and resuming was not asked for.
    #[error("{path} already holds a run: pass --resume to continue it, or choose a new folder")]
    Exists {
        /// The folder.
        path: PathBuf,
    },
}

/// The step a run's last checkpoint reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct RunState {
    /// Training steps done.
    pub step: usize,
}

/// A run's folder.
#[derive(Debug, Clone)]
pub struct RunDir {
    dir: PathBuf,
}

impl RunDir {
    /// Starts a run in `dir` with `config`, or with `resume` continues the one there, whose
    /// configuration must be the same but for `steps` (a run can be extended). Returns the folder
    /// and the state to resume from.
    pub fn open<C: Serialize>(
        dir: &Path,
        config: &C,
        resume: bool,
    ) -> Result<(Self, Option<RunState>), RunError> {
        let run = Self {
            dir: dir.to_path_buf(),
        };
        let config_path = dir.join("config.json");
        if config_path.is_file() {
            if !resume {
                return Err(RunError::Exists {
                    path: dir.to_path_buf(),
                });
            }
            let existing: serde_json::Value = read_json(&config_path)?;
            let without_steps = |mut v: serde_json::Value| {
                if let Some(map) = v.as_object_mut() {
                    map.remove("steps");
                }
                v
            };
            let asked = serde_json::to_value(config).map_err(|e| RunError::Json {
                path: config_path.clone(),
                reason: e.to_string(),
            })?;
            if without_steps(existing) != without_steps(asked) {
                return Err(RunError::ConfigChanged { path: config_path });
            }
            write_json(&config_path, config)?;
            let state_path = dir.join("state.json");
            let state = if state_path.is_file() {
                Some(read_json(&state_path)?)
            } else {
                None
            };
            return Ok((run, state));
        }
        std::fs::create_dir_all(dir).map_err(|source| RunError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        write_json(&config_path, config)?;
        Ok((run, None))
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// A file in the folder.
    pub fn file(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// Appends one record to `log.jsonl`.
    pub fn log(&self, record: &impl Serialize) -> Result<(), RunError> {
        let path = self.file("log.jsonl");
        let line = serde_json::to_string(record).map_err(|e| RunError::Json {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        let io = |source| RunError::Io {
            path: path.clone(),
            source,
        };
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(io)?;
        writeln!(file, "{line}").map_err(io)
    }

    /// Records that the checkpoint files now hold step `step`.
    pub fn save_state(&self, step: usize) -> Result<(), RunError> {
        write_json(&self.file("state.json"), &RunState { step })
    }
}

/// Reads a run configuration's datasets: a list, or one path as runs before several datasets
/// wrote it.
pub(super) fn one_or_more_paths<'de, D: serde::Deserializer<'de>>(
    deserializer: D,
) -> Result<Vec<PathBuf>, D::Error> {
    #[derive(serde::Deserialize)]
    #[serde(untagged)]
    enum Paths {
        One(PathBuf),
        More(Vec<PathBuf>),
    }
    Ok(match serde::Deserialize::deserialize(deserializer)? {
        Paths::One(path) => vec![path],
        Paths::More(paths) => paths,
    })
}

/// Reads a JSON file.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T, RunError> {
    let text = std::fs::read_to_string(path).map_err(|source| RunError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| RunError::Json {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })
}

/// Writes a JSON file (pretty), through a temporary file so that a crash leaves the old one.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<(), RunError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| RunError::Json {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    let tmp = path.with_extension("json.tmp");
    let io = |source| RunError::Io {
        path: path.to_path_buf(),
        source,
    };
    std::fs::write(&tmp, text).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, serde::Deserialize)]
    struct Config {
        steps: usize,
        rate: f64,
    }

    #[test]
    fn a_configuration_names_one_dataset_or_several() {
        #[derive(serde::Deserialize)]
        struct Data {
            #[serde(deserialize_with = "one_or_more_paths")]
            data: Vec<PathBuf>,
        }
        let one: Data = serde_json::from_str(r#"{"data": "synth"}"#).unwrap();
        assert_eq!(one.data, [PathBuf::from("synth")]);
        let more: Data = serde_json::from_str(r#"{"data": ["a", "b"]}"#).unwrap();
        assert_eq!(more.data, [PathBuf::from("a"), PathBuf::from("b")]);
        assert!(serde_json::from_str::<Data>(r#"{"data": 3}"#).is_err());
    }

    #[test]
    fn a_run_resumes_only_when_asked_and_with_the_same_configuration() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("run");
        let (run, state) = RunDir::open(
            &dir,
            &Config {
                steps: 5,
                rate: 0.1,
            },
            false,
        )
        .unwrap();
        assert_eq!(state, None);
        run.log(&serde_json::json!({"step": 1, "loss": 0.5}))
            .unwrap();
        run.log(&serde_json::json!({"step": 2, "loss": 0.4}))
            .unwrap();
        run.save_state(2).unwrap();
        assert!(matches!(
            RunDir::open(
                &dir,
                &Config {
                    steps: 5,
                    rate: 0.1
                },
                false
            ),
            Err(RunError::Exists { .. })
        ));
        assert!(matches!(
            RunDir::open(
                &dir,
                &Config {
                    steps: 5,
                    rate: 0.2
                },
                true
            ),
            Err(RunError::ConfigChanged { .. })
        ));
        // More steps: the same run, extended.
        let (_, state) = RunDir::open(
            &dir,
            &Config {
                steps: 9,
                rate: 0.1,
            },
            true,
        )
        .unwrap();
        assert_eq!(state, Some(RunState { step: 2 }));
        let log = std::fs::read_to_string(dir.join("log.jsonl")).unwrap();
        assert_eq!(log.lines().count(), 2);
    }
}
