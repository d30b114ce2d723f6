//! The run as an MCAP log that Foxglove opens: JSON messages with JSON schemas in LZ4-compressed
//! chunks, one channel per stream, stamped with wall-clock time:
//! - `/keypoints`, `/joints/commanded`, `/joints/measured`, `/joints/target`, `/control` (the
//!   project's own schemas), `/log` (`foxglove.Log`), as they come;
//! - for the 3D panel ([`super::scene`]): `/tf` (`foxglove.FrameTransforms`, both robots' body
//!   frames at [`TRANSFORM_HZ`] and the figure's), `/robot` (`foxglove.SceneUpdate`, the bodies'
//!   shapes, once) and `/figure` (the keypoint figure, each frame);
//! - at the end, placed on the wall clock through the control cycles' audio time: `/beats`
//!   (the beats the run was measured against) and `/audio` (`foxglove.RawAudio`, the music of a
//!   file input).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use serde_json::json;

use super::analysis::wall_of_audio;
use super::foxglove;
use super::scene::{RobotScene, TREES, stamp};
use super::telemetry::{ControlSample, KeypointSample, Phase};
use firmware_shared::Joint;

/// How often the body frames are logged, Hz: the 3D panel interpolates between them, and at
/// the control rate the transforms would outweigh everything else in the file.
pub const TRANSFORM_HZ: f64 = 30.0;

/// The audio is logged in chunks of this many seconds.
const AUDIO_CHUNK_S: f64 = 0.1;

/// Why the log could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{path}")]
pub struct McapLogError {
    path: String,
    source: mcap::McapError,
}

const JOINT_STATE_SCHEMA: &str = r#"{
  "title": "conductor.JointState",
  "description": "Joint angles of the robot in its servo map's order",
  "type": "object",
  "properties": {
    "audio_s": {"type": "number", "description": "audio time heard, s"},
    "name": {"type": "array", "items": {"type": "string"}},
    "position_rad": {"type": "array", "items": {"type": ["number", "null"]}}
  }
}"#;

const KEYPOINTS_SCHEMA: &str = r#"{
  "title": "conductor.Keypoints",
  "description": "The 13 upper-body keypoints of one 30 Hz frame, image units (x right, y down)",
  "type": "object",
  "properties": {
    "index": {"type": "integer"},
    "time_s": {"type": "number", "description": "audio time the frame describes, s"},
    "rejected": {"type": ["string", "null"], "description": "why the safety gate rejected it"},
    "points": {"type": "array", "items": {"type": "object", "properties": {
      "name": {"type": "string"}, "x": {"type": "number"}, "y": {"type": "number"}}}}
  }
}"#;

const CONTROL_SCHEMA: &str = r#"{
  "title": "conductor.ControlCycle",
  "type": "object",
  "properties": {
    "audio_s": {"type": "number"},
    "keypoints_s": {"type": "number"},
    "phase": {"type": "string"},
    "position_limited": {"type": "integer"},
    "motion_limited": {"type": "integer"},
    "work_ms": {"type": "number"}
  }
}"#;

const BEAT_SCHEMA: &str = r#"{
  "title": "conductor.Beat",
  "description": "A beat of the music, heard at the message's time",
  "type": "object",
  "properties": {
    "index": {"type": "integer"},
    "audio_s": {"type": "number", "description": "the beat's audio time, s"},
    "source": {"type": "string", "description": "known (the file's) or tracked (heard)"}
  }
}"#;

/// An open MCAP log.
pub struct McapLog {
    writer: mcap::Writer<BufWriter<File>>,
    path: String,
    start_ns: u64,
    joint_names: Vec<String>,
    channels: Channels,
    sequence: u32,
    scene: Option<RobotScene>,
    /// When the body frames are next due, s of wall time.
    next_transforms_s: f64,
}

struct Channels {
    keypoints: u16,
    commanded: u16,
    measured: u16,
    target: u16,
    control: u16,
    log: u16,
    transforms: u16,
    robot: u16,
    figure: u16,
}

impl McapLog {
    /// Creates `path`; messages are stamped `start_ns` (ns since the Unix epoch) plus their
    /// wall time. With `scene`, the robot and the figure are logged for the 3D panel.
    pub fn create(
        path: &Path,
        joint_names: Vec<String>,
        start_ns: u64,
        scene: Option<RobotScene>,
    ) -> Result<Self, McapLogError> {
        let name = path.display().to_string();
        let fail = |source| McapLogError {
            path: name.clone(),
            source,
        };
        let file = File::create(path).map_err(|e| fail(mcap::McapError::Io(e)))?;
        let mut writer = mcap::WriteOptions::new()
            // LZ4 (which Foxglove reads) makes the JSON a quarter of its size, cheaply.
            .compression(Some(mcap::Compression::Lz4))
            .profile("")
            .library("conductor")
            .create(BufWriter::new(file))
            .map_err(fail)?;
        let mut channel = |schema_name: &str, schema: &str, topic: &str| {
            json_channel(&mut writer, schema_name, schema, topic).map_err(fail)
        };
        let channels = Channels {
            keypoints: channel("conductor.Keypoints", KEYPOINTS_SCHEMA, "/keypoints")?,
            commanded: channel(
                "conductor.JointState",
                JOINT_STATE_SCHEMA,
                "/joints/commanded",
            )?,
            measured: channel(
                "conductor.JointState",
                JOINT_STATE_SCHEMA,
                "/joints/measured",
            )?,
            target: channel("conductor.JointState", JOINT_STATE_SCHEMA, "/joints/target")?,
            control: channel("conductor.ControlCycle", CONTROL_SCHEMA, "/control")?,
            log: channel("foxglove.Log", foxglove::LOG, "/log")?,
            transforms: channel(
                "foxglove.FrameTransforms",
                foxglove::FRAME_TRANSFORMS,
                "/tf",
            )?,
            robot: channel("foxglove.SceneUpdate", foxglove::SCENE_UPDATE, "/robot")?,
            figure: channel("foxglove.SceneUpdate", foxglove::SCENE_UPDATE, "/figure")?,
        };
        let mut log = Self {
            writer,
            path: name,
            start_ns,
            joint_names,
            channels,
            sequence: 0,
            scene: None,
            next_transforms_s: 0.0,
        };
        if let Some(scene) = &scene {
            log.write(log.channels.robot, 0.0, &scene.robot(start_ns))?;
            log.write(
                log.channels.transforms,
                0.0,
                &scene.figure_transform(start_ns),
            )?;
        }
        log.scene = scene;
        Ok(log)
    }

    fn fail(&self, source: mcap::McapError) -> McapLogError {
        McapLogError {
            path: self.path.clone(),
            source,
        }
    }

    fn time_ns(&self, wall_s: f64) -> u64 {
        self.start_ns + (wall_s.max(0.0) * 1e9) as u64
    }

    /// A channel added after the start, for what is known at the end.
    fn late_channel(
        &mut self,
        schema_name: &str,
        schema: &str,
        topic: &str,
    ) -> Result<u16, McapLogError> {
        json_channel(&mut self.writer, schema_name, schema, topic).map_err(|e| self.fail(e))
    }

    fn write(
        &mut self,
        channel: u16,
        wall_s: f64,
        message: &serde_json::Value,
    ) -> Result<(), McapLogError> {
        let time = self.time_ns(wall_s);
        self.sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: time,
            publish_time: time,
        };
        self.writer
            .write_to_known_channel(&header, message.to_string().as_bytes())
            .map_err(|e| self.fail(e))
    }

    /// Logs one control cycle on the joint and control channels.
    pub fn control(&mut self, s: &ControlSample) -> Result<(), McapLogError> {
        let n = s.joints;
        let finite = |v: &[f32]| -> Vec<Option<f32>> {
            v[..n].iter().map(|x| x.is_finite().then_some(*x)).collect()
        };
        for (channel, values) in [
            (self.channels.commanded, &s.commanded_rad),
            (self.channels.measured, &s.measured_rad),
            (self.channels.target, &s.targets_rad),
        ] {
            let message = json!({
                "audio_s": s.audio_s,
                "name": self.joint_names,
                "position_rad": finite(values),
            });
            self.write(channel, s.wall_s, &message)?;
        }
        let phase = match s.phase {
            Phase::Starting => "starting",
            Phase::Running => "running",
            Phase::Stopping => "stopping",
        };
        let message = json!({
            "audio_s": s.audio_s,
            "keypoints_s": s.keypoints_s,
            "phase": phase,
            "position_limited": s.position_limited,
            "motion_limited": s.motion_limited,
            "work_ms": s.work_s * 1e3,
        });
        self.write(self.channels.control, s.wall_s, &message)?;
        if s.wall_s < self.next_transforms_s {
            return Ok(());
        }
        // On average TRANSFORM_HZ, whatever the control period; no burst after a stall.
        self.next_transforms_s += 1.0 / TRANSFORM_HZ;
        if self.next_transforms_s < s.wall_s {
            self.next_transforms_s = s.wall_s + 1.0 / TRANSFORM_HZ;
        }
        let time = self.time_ns(s.wall_s);
        let Some(scene) = self.scene.as_mut() else {
            return Ok(());
        };
        let messages: Vec<_> = TREES
            .iter()
            .zip([&s.measured_rad, &s.commanded_rad])
            .filter_map(|(tree, angles)| scene.transforms(tree, &angles[..n], time))
            .collect();
        for message in &messages {
            self.write(self.channels.transforms, s.wall_s, message)?;
        }
        Ok(())
    }

    /// Logs one keypoint frame.
    pub fn keypoints(&mut self, k: &KeypointSample) -> Result<(), McapLogError> {
        let points: Vec<_> = Joint::ALL
            .iter()
            .map(|joint| {
                let i = joint.index();
                json!({"name": joint.name(), "x": k.values[2 * i], "y": k.values[2 * i + 1]})
            })
            .collect();
        let message = json!({
            "index": k.index,
            "time_s": k.time_s,
            "rejected": k.rejected.map(|r| format!("{r:?}")),
            "points": points,
        });
        self.write(self.channels.keypoints, k.arrived_s, &message)?;
        if let Some(scene) = &self.scene {
            let figure = scene.figure(&k.values, k.rejected.is_some(), self.time_ns(k.arrived_s));
            self.write(self.channels.figure, k.arrived_s, &figure)?;
        }
        Ok(())
    }

    /// Logs an event (info level 2, or warning 3).
    pub fn event(&mut self, wall_s: f64, text: &str, warning: bool) -> Result<(), McapLogError> {
        let message = json!({
            "timestamp": stamp(self.time_ns(wall_s)),
            "level": if warning { 3 } else { 2 },
            "message": text,
            "name": "conductor",
            "file": "",
            "line": 0,
        });
        self.write(self.channels.log, wall_s, &message)
    }

    /// Logs `beats` (audio time, s; `source` says whose they are) on `/beats`, each at the wall
    /// time its audio was heard in `control`; beats outside the run are left out.
    pub fn beats(
        &mut self,
        beats_s: &[f64],
        source: &str,
        control: &[ControlSample],
    ) -> Result<(), McapLogError> {
        let channel = self.late_channel("conductor.Beat", BEAT_SCHEMA, "/beats")?;
        for (index, &beat) in beats_s.iter().enumerate() {
            if let Some(wall_s) = wall_of_audio(control, beat) {
                let message = json!({"index": index, "audio_s": beat, "source": source});
                self.write(channel, wall_s, &message)?;
            }
        }
        Ok(())
    }

    /// Logs `samples` (mono, `rate_hz`) on `/audio` in chunks, each at the wall time it was
    /// heard in `control`; what was not heard during the run is left out.
    pub fn audio(
        &mut self,
        samples: &[f32],
        rate_hz: u32,
        control: &[ControlSample],
    ) -> Result<(), McapLogError> {
        use base64::Engine as _;
        let channel = self.late_channel("foxglove.RawAudio", foxglove::RAW_AUDIO, "/audio")?;
        let chunk = ((f64::from(rate_hz) * AUDIO_CHUNK_S) as usize).max(1);
        let mut bytes = Vec::with_capacity(2 * chunk);
        for (k, part) in samples.chunks(chunk).enumerate() {
            let Some(wall_s) = wall_of_audio(control, (k * chunk) as f64 / f64::from(rate_hz))
            else {
                continue;
            };
            bytes.clear();
            for &v in part {
                let v = if v.is_finite() {
                    v.clamp(-1.0, 1.0)
                } else {
                    0.0
                };
                bytes.extend_from_slice(&((v * f32::from(i16::MAX)) as i16).to_le_bytes());
            }
            let message = json!({
                "timestamp": stamp(self.time_ns(wall_s)),
                "data": base64::engine::general_purpose::STANDARD.encode(&bytes),
                "format": "pcm-s16",
                "sample_rate": rate_hz,
                "number_of_channels": 1,
            });
            self.write(channel, wall_s, &message)?;
        }
        Ok(())
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<(), McapLogError> {
        self.writer.finish().map_err(|e| self.fail(e))?;
        Ok(())
    }
}

/// Adds a channel of JSON messages on `topic` with its JSON schema.
fn json_channel(
    writer: &mut mcap::Writer<BufWriter<File>>,
    schema_name: &str,
    schema: &str,
    topic: &str,
) -> Result<u16, mcap::McapError> {
    let id = writer.add_schema(schema_name, "jsonschema", schema.as_bytes())?;
    writer.add_channel(id, topic, "json", &BTreeMap::new())
}
