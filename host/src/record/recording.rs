//! The recorder: drains the telemetry queue on its own thread, logs it to MCAP as it comes (so
//! that a run cut short keeps what it had) and keeps the samples for the arrays and the report
//! written at the end.
//!
//! A recording folder holds:
//! - `keypoints.npy` (K, 13, 2) every keypoint frame received, `keypoints_time_s.npy` (K) the
//!   audio time of each, `keypoints_rejected.npy` (K) 1 where the safety gate rejected it;
//! - `time_s.npy` (N) the audio time heard at each control cycle, and (N, joints) radians in the
//!   servo map's order: `targets_rad.npy` (retargeted), `commanded_rad.npy` (sent),
//!   `measured_rad.npy` (read back; NaN where the read failed);
//! - `robot_points.npy` (N, bodies + 2, 3): the robot's body origins from the measured angles,
//!   then its two wrists, m; `robot_rotations.npy` (N, bodies, 4) the bodies' orientations
//!   (quaternions x, y, z, w);
//! - `joints.json`: joint and body names, the bodies' parents and shapes, the robot, the rates;
//! - `run.mcap`: the same streams and the events, for Foxglove;
//! - `report.json`: why the run stopped, the counters, beat alignment, latency and servo lag;
//! - `audio.wav` and `beats.json` when the input was a file (and its beats are known).

use std::path::{Path, PathBuf};
use std::sync::mpsc::Receiver;
use std::thread::JoinHandle;

use super::mcap_log::{McapLog, McapLogError};
use super::scene::RobotScene;
use super::telemetry::{ControlSample, KeypointSample, Telemetry, WallClock};

/// Everything the recorder received.
#[derive(Debug, Default)]
pub struct Collected {
    /// Control cycles.
    pub control: Vec<ControlSample>,
    /// Keypoint frames.
    pub keypoints: Vec<KeypointSample>,
    /// Events: (wall time s, text).
    pub events: Vec<(f64, String)>,
}

/// Why a recording failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The folder could not be made or a file written.
    #[error("{}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The MCAP log failed.
    #[error(transparent)]
    Mcap(#[from] McapLogError),
    /// An array could not be written.
    #[error(transparent)]
    Npy(#[from] conductor_models::npy::NpyError),
}

/// What the recorder's thread hands back: what it received, the log's failure if it had one,
/// and the log, still open for what is known only at the end.
pub type Recorded = (Collected, Option<RecordingError>, Option<McapLog>);

/// The recorder's thread.
pub struct Recorder {
    thread: JoinHandle<Recorded>,
}

impl Recorder {
    /// Starts recording `receiver`; with `dir`, logs to `dir/run.mcap` as messages come (with
    /// `scene`, the robot and the figure too), stamped on the system clock through `clock`.
    /// The folder is created first, so that a bad path is said before the robot moves.
    pub fn start(
        receiver: Receiver<Telemetry>,
        dir: Option<&Path>,
        joint_names: Vec<String>,
        scene: Option<RobotScene>,
        clock: &WallClock,
    ) -> Result<Self, RecordingError> {
        let mut log = match dir {
            Some(dir) => {
                std::fs::create_dir_all(dir).map_err(|source| RecordingError::Io {
                    path: dir.to_path_buf(),
                    source,
                })?;
                Some(McapLog::create(
                    &dir.join("run.mcap"),
                    joint_names,
                    clock.unix_ns(),
                    scene,
                )?)
            }
            None => None,
        };
        let thread = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || {
                let mut collected = Collected::default();
                let mut failure = None;
                for message in receiver {
                    let logged = match (&message, log.as_mut()) {
                        (_, None) => Ok(()),
                        (Telemetry::Control(s), Some(log)) => log.control(s),
                        (Telemetry::Keypoints(k), Some(log)) => log.keypoints(k),
                        (
                            Telemetry::Event {
                                wall_s,
                                text,
                                warning,
                            },
                            Some(log),
                        ) => log.event(*wall_s, text, *warning),
                    };
                    if let Err(e) = logged {
                        // Keep collecting for the arrays; the log is given up.
                        failure.get_or_insert(RecordingError::Mcap(e));
                        log = None;
                    }
                    match message {
                        Telemetry::Control(s) => collected.control.push(s),
                        Telemetry::Keypoints(k) => collected.keypoints.push(k),
                        Telemetry::Event { wall_s, text, .. } => {
                            collected.events.push((wall_s, text));
                        }
                    }
                }
                (collected, failure, log)
            })
            .map_err(|source| RecordingError::Io {
                path: dir.map_or_else(PathBuf::new, Path::to_path_buf),
                source,
            })?;
        Ok(Self { thread })
    }

    /// Waits for the queue's senders to be gone and returns what was received, with the
    /// log's failure if it had one, and the log (closed when dropped).
    pub fn finish(self) -> Recorded {
        self.thread.join().unwrap_or_else(|_| {
            (
                Collected::default(),
                Some(RecordingError::Io {
                    path: PathBuf::from("run.mcap"),
                    source: std::io::Error::other("the recorder thread panicked"),
                }),
                None,
            )
        })
    }
}

/// Writes `bytes` to `dir/name`.
pub(crate) fn write_file(dir: &Path, name: &str, bytes: &[u8]) -> Result<(), RecordingError> {
    let path = dir.join(name);
    std::fs::write(&path, bytes).map_err(|source| RecordingError::Io { path, source })
}
