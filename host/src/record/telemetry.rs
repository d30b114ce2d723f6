//! What the control loop tells the recorder: bounded and lossy, so that a slow disk can never
//! hold the robot up. Samples that find the queue full are dropped and counted.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use crate::servo::MAX_JOINTS;

use conductor_models::contract::MOTION_VALUES_PER_FRAME;

/// One keypoint frame: the 26 values of the network's output.
pub type KeypointValues = [f32; MOTION_VALUES_PER_FRAME];

/// Why a frame was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rejection {
    /// A value is NaN or infinite.
    NotFinite,
    /// A keypoint lies far outside the image (beyond half an image either side).
    OutOfImage,
    /// A keypoint moved further than the configured step since the last good frame.
    Jump,
}

/// What the control loop is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Phase {
    /// Torque on, ramping from the present pose into the music.
    Starting,
    /// Following the music.
    Running,
    /// Ramping to the rest pose before the torque goes off.
    Stopping,
}

/// The run's wall clock: the telemetry's `wall_s` counts from an instant at which the system
/// clock read [`WallClock::unix_s`], so that a run's times can be set beside another
/// recording's (a microphone's, a camera's) made on the same machine.
#[derive(Clone, Copy, Debug)]
pub struct WallClock {
    origin: Instant,
    unix_ns: u64,
}

impl WallClock {
    /// A clock whose time 0 is now.
    pub fn start() -> Self {
        let unix_ns = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        Self {
            origin: Instant::now(),
            unix_ns,
        }
    }

    /// Its time 0.
    pub fn origin(&self) -> Instant {
        self.origin
    }

    /// `at` on this clock, s (0 for an instant before its start).
    pub fn wall_s(&self, at: Instant) -> f64 {
        at.saturating_duration_since(self.origin).as_secs_f64()
    }

    /// The system clock at time 0, ns since the Unix epoch.
    pub fn unix_ns(&self) -> u64 {
        self.unix_ns
    }

    /// The system clock at time 0, s since the Unix epoch.
    pub fn unix_s(&self) -> f64 {
        self.unix_ns as f64 * 1e-9
    }
}

/// One control cycle.
#[derive(Clone, Copy, Debug)]
pub struct ControlSample {
    /// The audio time heard at this cycle, s (negative before the music starts).
    pub audio_s: f64,
    /// The keypoint time the targets were made from, s.
    pub keypoints_s: f64,
    /// Wall time on the run's [`WallClock`], s.
    pub wall_s: f64,
    /// The phase.
    pub phase: Phase,
    /// Joints (servo order).
    pub joints: usize,
    /// The retargeted angles before the limiter, rad.
    pub targets_rad: [f32; MAX_JOINTS],
    /// What was sent, rad.
    pub commanded_rad: [f32; MAX_JOINTS],
    /// What the servos reported, rad (NaN when the read failed).
    pub measured_rad: [f32; MAX_JOINTS],
    /// Joints whose target was outside the range.
    pub position_limited: u8,
    /// Joints held back by the speed or acceleration bound.
    pub motion_limited: u8,
    /// The cycle's work (retarget, limiter, write, read), s.
    pub work_s: f64,
}

/// One keypoint frame as it arrived from inference.
#[derive(Clone, Copy, Debug)]
pub struct KeypointSample {
    /// Frame index at 30 Hz.
    pub index: usize,
    /// The audio time it describes, s.
    pub time_s: f64,
    /// The values.
    pub values: KeypointValues,
    /// Why it was rejected, if it was.
    pub rejected: Option<Rejection>,
    /// Wall time since the loop started when it arrived, s.
    pub arrived_s: f64,
}

/// A message for the recorder.
#[derive(Clone, Debug)]
// Unboxed on purpose: the control loop sends a sample every cycle and must not allocate.
#[allow(clippy::large_enum_variant)]
pub enum Telemetry {
    /// A control cycle.
    Control(ControlSample),
    /// A keypoint frame.
    Keypoints(KeypointSample),
    /// Something that happened (a phase change, a fault, a retry), at wall time `wall_s`.
    Event {
        /// Wall time on the run's [`WallClock`], s.
        wall_s: f64,
        /// What, in words.
        text: String,
        /// Whether it is a warning (a fault, a retry) rather than information.
        warning: bool,
    },
}

/// The control loop's end of the queue.
#[derive(Clone)]
pub struct TelemetrySender {
    sender: SyncSender<Telemetry>,
    dropped: Arc<AtomicU64>,
}

impl TelemetrySender {
    /// Queues `message`, or drops it (counted) when the queue is full or nobody listens.
    pub fn send(&self, message: Telemetry) {
        match self.sender.try_send(message) {
            Ok(()) => {}
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Messages dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// A queue of `capacity` messages.
pub fn telemetry_channel(capacity: usize) -> (TelemetrySender, Receiver<Telemetry>) {
    let (sender, receiver) = sync_channel(capacity);
    (
        TelemetrySender {
            sender,
            dropped: Arc::new(AtomicU64::new(0)),
        },
        receiver,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_queue_drops_and_counts_instead_of_blocking() {
        let (sender, receiver) = telemetry_channel(2);
        for i in 0..5 {
            sender.send(Telemetry::Event {
                wall_s: f64::from(i),
                text: String::new(),
                warning: false,
            });
        }
        assert_eq!(sender.dropped(), 3);
        assert_eq!(receiver.try_iter().count(), 2);
        drop(receiver);
        sender.send(Telemetry::Event {
            wall_s: 0.0,
            text: String::new(),
            warning: false,
        });
        assert_eq!(sender.dropped(), 4);
    }
}
