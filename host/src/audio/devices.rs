//! The default audio host's devices, for the microphone and for playback alike: listing them
//! (`conductor devices`) and finding the one a user names.

use cpal::traits::{DeviceTrait, HostTrait};

/// Which way a device carries sound.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Capture (a microphone).
    Input,
    /// Playback.
    Output,
}

impl Direction {
    fn word(self) -> &'static str {
        match self {
            Direction::Input => "input",
            Direction::Output => "output",
        }
    }
}

/// A device as `conductor devices` lists it.
#[derive(Clone, Debug, PartialEq)]
pub struct AudioDevice {
    /// Its ID (what `--mic` and `--output` take; its description works too).
    pub id: String,
    /// What the audio system calls it.
    pub name: String,
    /// Whether it is the system's default for its direction.
    pub default: bool,
    /// Its default configuration, e.g. "48000 Hz, 2 ch, F32", or why it has none.
    pub config: String,
}

/// The devices of the default host in `direction`; the error says why they cannot be listed.
pub fn list(direction: Direction) -> Result<Vec<AudioDevice>, String> {
    let host = cpal::default_host();
    let (default, devices) = match direction {
        Direction::Input => (host.default_input_device(), host.input_devices()),
        Direction::Output => (host.default_output_device(), host.output_devices()),
    };
    let default = default.map(|d| d.to_string());
    let devices = devices.map_err(|e| format!("cannot list {} devices: {e}", direction.word()))?;
    Ok(devices
        .map(|d| {
            let name = d.to_string();
            let config = match direction {
                Direction::Input => d.default_input_config(),
                Direction::Output => d.default_output_config(),
            };
            AudioDevice {
                id: d.id().map_or_else(|_| name.clone(), |id| id.to_string()),
                default: default.as_deref() == Some(name.as_str()),
                config: config.map_or_else(
                    |e| format!("unavailable: {e}"),
                    |c| {
                        format!(
                            "{} Hz, {} ch, {:?}",
                            c.sample_rate(),
                            c.channels(),
                            c.sample_format()
                        )
                    },
                ),
                name,
            }
        })
        .collect())
}

/// The device named `name` (its ID or its description), or the default one, in `direction`;
/// the error says there is none and which there are.
pub fn find(name: Option<&str>, direction: Direction) -> Result<cpal::Device, String> {
    let host = cpal::default_host();
    let word = direction.word();
    let Some(name) = name else {
        let default = match direction {
            Direction::Input => host.default_input_device(),
            Direction::Output => host.default_output_device(),
        };
        return default
            .ok_or_else(|| format!("no default {word} device (see `conductor devices`)"));
    };
    let mut devices = match direction {
        Direction::Input => host.input_devices(),
        Direction::Output => host.output_devices(),
    }
    .map_err(|e| format!("cannot list {word} devices: {e}"))?;
    let matches =
        |d: &cpal::Device| d.to_string() == name || d.id().is_ok_and(|id| id.to_string() == name);
    devices.find(matches).ok_or_else(|| {
        let known: Vec<String> = list(direction)
            .map(|l| l.into_iter().map(|d| d.id).collect())
            .unwrap_or_default();
        format!(
            "no {word} device named \"{name}\" (available: {})",
            if known.is_empty() {
                "none".into()
            } else {
                known.join(", ")
            }
        )
    })
}

/// Whether a stream's error leaves it running: an underrun or overrun (a glitch the backend
/// recovers from), real-time scheduling refused, or the default route moved to another device.
/// Any other error ends the stream.
pub fn stream_survives(error: &cpal::Error) -> bool {
    matches!(
        error.kind(),
        cpal::ErrorKind::Xrun | cpal::ErrorKind::RealtimeDenied | cpal::ErrorKind::DeviceChanged
    )
}

/// Whether a stream's error says the device or its host is gone, or the stream must be rebuilt:
/// it will not call back again. (Other errors may pass; a backend reports a dead sound server as
/// an I/O error, too, so the silence of its callbacks tells the rest.)
pub fn stream_ends(error: &cpal::Error) -> bool {
    matches!(
        error.kind(),
        cpal::ErrorKind::DeviceNotAvailable
            | cpal::ErrorKind::HostUnavailable
            | cpal::ErrorKind::StreamInvalidated
    )
}
