//! The run as an MCAP log that Foxglove opens: JSON messages with JSON schemas, one channel per
//! stream (`/keypoints`, `/joints/commanded`, `/joints/measured`, `/joints/target`,
//! `/control`, `/log`), stamped with wall-clock time.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use serde_json::json;

use super::telemetry::{ControlSample, KeypointSample, Phase};
use firmware_shared::Joint;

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

/// foxglove.Log, the schema Foxglove's Log panel reads.
const LOG_SCHEMA: &str = r#"{
  "title": "foxglove.Log",
  "type": "object",
  "properties": {
    "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
    "level": {"type": "integer"},
    "message": {"type": "string"},
    "name": {"type": "string"},
    "file": {"type": "string"},
    "line": {"type": "integer"}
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
}

struct Channels {
    keypoints: u16,
    commanded: u16,
    measured: u16,
    target: u16,
    control: u16,
    log: u16,
}

impl McapLog {
    /// Creates `path`; messages are stamped `start_ns` (ns since the Unix epoch) plus their
    /// wall time.
    pub fn create(
        path: &Path,
        joint_names: Vec<String>,
        start_ns: u64,
    ) -> Result<Self, McapLogError> {
        let name = path.display().to_string();
        let fail = |source| McapLogError {
            path: name.clone(),
            source,
        };
        let file = File::create(path).map_err(|e| fail(mcap::McapError::Io(e)))?;
        let mut writer = mcap::WriteOptions::new()
            .compression(None)
            .profile("")
            .library("conductor")
            .create(BufWriter::new(file))
            .map_err(fail)?;
        let none = BTreeMap::new();
        let mut channel = |schema_name: &str, schema: &str, topic: &str| {
            let id = writer
                .add_schema(schema_name, "jsonschema", schema.as_bytes())
                .map_err(fail)?;
            writer.add_channel(id, topic, "json", &none).map_err(fail)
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
            log: channel("foxglove.Log", LOG_SCHEMA, "/log")?,
        };
        Ok(Self {
            writer,
            path: name,
            start_ns,
            joint_names,
            channels,
            sequence: 0,
        })
    }

    fn write(
        &mut self,
        channel: u16,
        wall_s: f64,
        message: &serde_json::Value,
    ) -> Result<(), McapLogError> {
        let time = self.start_ns + (wall_s.max(0.0) * 1e9) as u64;
        self.sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: time,
            publish_time: time,
        };
        self.writer
            .write_to_known_channel(&header, message.to_string().as_bytes())
            .map_err(|source| McapLogError {
                path: self.path.clone(),
                source,
            })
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
        self.write(self.channels.control, s.wall_s, &message)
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
        self.write(self.channels.keypoints, k.arrived_s, &message)
    }

    /// Logs an event (info level 2, or warning 3).
    pub fn event(&mut self, wall_s: f64, text: &str, warning: bool) -> Result<(), McapLogError> {
        let time = self.start_ns + (wall_s.max(0.0) * 1e9) as u64;
        let message = json!({
            "timestamp": {"sec": time / 1_000_000_000, "nsec": time % 1_000_000_000},
            "level": if warning { 3 } else { 2 },
            "message": text,
            "name": "conductor",
            "file": "",
            "line": 0,
        });
        self.write(self.channels.log, wall_s, &message)
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<(), McapLogError> {
        self.writer.finish().map_err(|source| McapLogError {
            path: self.path.clone(),
            source,
        })?;
        Ok(())
    }
}
