//! A recording folder read back for rendering.

use std::path::{Path, PathBuf};

use conductor_models::contract::MOTION_VALUES_PER_FRAME;
use conductor_models::dataset::BeatTimes;
use conductor_models::npy::{self, NpyError};

/// Why a recording cannot be rendered.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// An array is missing or malformed.
    #[error(transparent)]
    Npy(#[from] NpyError),
    /// A JSON file is missing or malformed.
    #[error("{}: {reason}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A file could not be read or written.
    #[error("{}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The beat plot could not be drawn.
    #[error("{}: drawing the plot: {reason}", path.display())]
    Plot {
        /// The plot's file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The arrays disagree with each other.
    #[error("{}: {message}", dir.display())]
    Inconsistent {
        /// What disagrees.
        message: String,
        /// The recording.
        dir: PathBuf,
    },
}

/// What the page and the plot draw.
#[derive(Debug)]
pub struct RecordingData {
    /// The folder.
    pub dir: PathBuf,
    /// Keypoint frames received, 26 values each.
    pub keypoints: Vec<f32>,
    /// Each frame's audio time, s.
    pub keypoint_time_s: Vec<f32>,
    /// 1 where the gate rejected the frame.
    pub keypoint_rejected: Vec<f32>,
    /// Each control cycle's audio time, s.
    pub time_s: Vec<f32>,
    /// The robot's points per cycle (x, y, z), m.
    pub robot_points: Vec<f32>,
    /// Points per cycle.
    pub points_per_cycle: usize,
    /// The bodies' orientations per cycle (x, y, z, w), for the bodies that come first among
    /// the points; empty in a recording made before they were recorded.
    pub robot_rotations: Vec<f32>,
    /// The bodies' shapes, as `joints.json` has them.
    pub robot_geoms: serde_json::Value,
    /// Each point's parent point (for the stick figure's segments).
    pub point_parents: Vec<Option<usize>>,
    /// Image units per metre of the robot's hand height (its shoulders 0.2 apart).
    pub hand_scale: f64,
    /// The robot point that is its right hand.
    pub hand_point: Option<usize>,
    /// The music's beats, s, when known.
    pub beats: Option<Vec<f64>>,
    /// The audio file's bytes (a wav), when recorded.
    pub audio_wav: Option<Vec<u8>>,
    /// The run's report.
    pub report: serde_json::Value,
}

fn read_json(path: &Path) -> Result<serde_json::Value, RenderError> {
    let text = std::fs::read_to_string(path).map_err(|source| RenderError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| RenderError::Json {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })
}

impl RecordingData {
    /// Reads `dir`.
    pub fn read(dir: &Path) -> Result<Self, RenderError> {
        let keypoints = npy::read_f32(&dir.join("keypoints.npy"))?
            .expect_shape(&dir.join("keypoints.npy"), &[None, Some(13), Some(2)])?;
        let frames = keypoints.shape[0];
        let vector = |name: &str, len: Option<u64>| -> Result<Vec<f32>, RenderError> {
            let path = dir.join(name);
            Ok(npy::read_f32(&path)?.expect_shape(&path, &[len])?.values)
        };
        let keypoint_time_s = vector("keypoints_time_s.npy", Some(frames))?;
        let keypoint_rejected = vector("keypoints_rejected.npy", Some(frames))?;
        let time_s = vector("time_s.npy", None)?;
        let cycles = time_s.len() as u64;
        let points_path = dir.join("robot_points.npy");
        let points = npy::read_f32(&points_path)?
            .expect_shape(&points_path, &[Some(cycles), None, Some(3)])?;
        let points_per_cycle = points.shape[1] as usize;
        let joints = read_json(&dir.join("joints.json"))?;
        let point_parents: Vec<Option<usize>> = joints["robot_point_parents"]
            .as_array()
            .map(|a| a.iter().map(|p| p.as_u64().map(|p| p as usize)).collect())
            .unwrap_or_default();
        if point_parents.len() != points_per_cycle
            || point_parents
                .iter()
                .flatten()
                .any(|&p| p >= points_per_cycle)
        {
            return Err(RenderError::Inconsistent {
                message: format!(
                    "joints.json names {} robot points with their parents, robot_points.npy has {points_per_cycle}",
                    point_parents.len()
                ),
                dir: dir.to_path_buf(),
            });
        }
        let rotations_path = dir.join("robot_rotations.npy");
        let robot_rotations = if rotations_path.exists() {
            let bodies = joints["right_hand_point"].as_u64();
            npy::read_f32(&rotations_path)?
                .expect_shape(&rotations_path, &[Some(cycles), bodies, Some(4)])?
                .values
        } else {
            Vec::new()
        };
        let robot_geoms = joints["robot_geoms"].clone();
        let hand_scale = joints["hand_scale"].as_f64().unwrap_or(1.0);
        let hand_point = joints["right_hand_point"]
            .as_u64()
            .map(|p| p as usize)
            .filter(|&p| p < points_per_cycle);
        let beats_path = dir.join("beats.json");
        let beats = if beats_path.exists() {
            Some(
                BeatTimes::read(&beats_path)
                    .map_err(|e| RenderError::Json {
                        path: beats_path.clone(),
                        reason: e.to_string(),
                    })?
                    .beats,
            )
        } else {
            None
        };
        let audio_path = dir.join("audio.wav");
        let audio_wav = if audio_path.exists() {
            Some(
                std::fs::read(&audio_path).map_err(|source| RenderError::Io {
                    path: audio_path,
                    source,
                })?,
            )
        } else {
            None
        };
        let report = read_json(&dir.join("report.json"))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            keypoints: keypoints.values,
            keypoint_time_s,
            keypoint_rejected,
            time_s,
            robot_points: points.values,
            points_per_cycle,
            robot_rotations,
            robot_geoms,
            point_parents,
            hand_scale,
            hand_point,
            beats,
            audio_wav,
            report,
        })
    }

    /// The right wrist's downward coordinate of each accepted keypoint frame: (time s, y).
    pub fn keypoint_hand(&self) -> Vec<(f64, f64)> {
        let y = 2 * firmware_shared::Joint::RightWrist.index() + 1;
        self.keypoints
            .chunks_exact(MOTION_VALUES_PER_FRAME)
            .zip(&self.keypoint_time_s)
            .zip(&self.keypoint_rejected)
            .filter(|(_, r)| **r == 0.0)
            .map(|((k, t), _)| (f64::from(*t), f64::from(k[y])))
            .collect()
    }

    /// The robot's right hand height per cycle, downwards in image units: (time s, y).
    pub fn robot_hand(&self) -> Vec<(f64, f64)> {
        let Some(wrist) = self.hand_point else {
            return Vec::new();
        };
        self.robot_points
            .chunks_exact(self.points_per_cycle * 3)
            .zip(&self.time_s)
            .filter(|(_, t)| **t >= 0.0)
            .map(|(p, t)| {
                (
                    f64::from(*t),
                    -f64::from(p[wrist * 3 + 2]) * self.hand_scale,
                )
            })
            .collect()
    }
}
