//! Audio files: wav, flac, mp3 and ogg/vorbis at any sample rate and channel count (symphonia).

use std::fs::File;
use std::path::{Path, PathBuf};

use symphonia::core::codecs::audio::AudioDecoderOptions;
use symphonia::core::errors::Error as SymphoniaError;
use symphonia::core::formats::probe::Hint;
use symphonia::core::formats::{FormatOptions, TrackType};
use symphonia::core::io::MediaSourceStream;
use symphonia::core::meta::MetadataOptions;

use conductor_models::contract::SAMPLE_RATE_HZ;

use super::resample::{ResampleError, resample_mono};

/// Errors reading an audio file; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum AudioError {
    /// The file cannot be opened.
    #[error("{path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not in an audio format that can be read.
    #[error("{path}: not a readable audio file ({reason})")]
    NotAudio {
        /// The file.
        path: PathBuf,
        /// What the decoder said.
        reason: String,
    },
    /// The file is damaged: a packet could not be decoded.
    #[error("{path}: corrupt audio at {at_s:.3} s: {reason}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Position of the damage, seconds from the start.
        at_s: f64,
        /// What the decoder said.
        reason: String,
    },
    /// The file holds no samples.
    #[error("{path}: the file holds no audio samples")]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// The stream changes sample rate or channel count part way through.
    #[error("{path}: the audio format changes part way through ({detail})")]
    FormatChange {
        /// The file.
        path: PathBuf,
        /// From what to what.
        detail: String,
    },
    /// The audio is too short for the features.
    #[error("{path}")]
    TooShort {
        /// The file.
        path: PathBuf,
        /// The feature extractor's error.
        source: conductor_models::MelError,
    },
    /// Resampling failed.
    #[error("{path}: resampling from {from_hz} Hz failed")]
    Resample {
        /// The file.
        path: PathBuf,
        /// The file's rate.
        from_hz: u32,
        /// What the resampler said.
        #[source]
        source: ResampleError,
    },
}

/// A decoded file, mixed down to mono at its own sample rate.
#[derive(Clone, Debug)]
pub struct DecodedAudio {
    /// Mono samples in [-1, 1].
    pub samples: Vec<f32>,
    /// The file's sample rate in Hz.
    pub sample_rate_hz: u32,
    /// The file's channel count (before the mix-down).
    pub channels: usize,
}

impl DecodedAudio {
    /// Duration in seconds.
    pub fn duration_s(&self) -> f64 {
        self.samples.len() as f64 / self.sample_rate_hz as f64
    }
}

/// Decodes a whole file and mixes it down to mono (the mean of the channels).
pub fn decode_file(path: &Path) -> Result<DecodedAudio, AudioError> {
    let file = File::open(path).map_err(|source| AudioError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    decode_source(Box::new(file), path)
}

/// Decodes audio held in memory (the bundled demo); `label` names it in errors, and its
/// extension hints the format.
pub fn decode_bytes(bytes: &'static [u8], label: &Path) -> Result<DecodedAudio, AudioError> {
    decode_source(Box::new(std::io::Cursor::new(bytes)), label)
}

fn decode_source(
    source: Box<dyn symphonia::core::io::MediaSource>,
    path: &Path,
) -> Result<DecodedAudio, AudioError> {
    let not_audio = |reason: String| AudioError::NotAudio {
        path: path.to_path_buf(),
        reason,
    };
    let mut hint = Hint::new();
    if let Some(ext) = path.extension().and_then(|e| e.to_str()) {
        hint.with_extension(ext);
    }
    let stream = MediaSourceStream::new(source, Default::default());
    let mut format = symphonia::default::get_probe()
        .probe(
            &hint,
            stream,
            FormatOptions::default(),
            MetadataOptions::default(),
        )
        .map_err(|e| not_audio(e.to_string()))?;
    let track = format
        .default_track(TrackType::Audio)
        .ok_or_else(|| not_audio("no audio track".into()))?;
    let track_id = track.id;
    let params = track
        .codec_params
        .as_ref()
        .and_then(|p| p.audio())
        .ok_or_else(|| not_audio("the audio track has no codec parameters".into()))?
        .clone();
    let mut decoder = symphonia::default::get_codecs()
        .make_audio_decoder(&params, &AudioDecoderOptions::default())
        .map_err(|e| not_audio(e.to_string()))?;

    let mut mono: Vec<f32> = Vec::new();
    let mut interleaved: Vec<f32> = Vec::new();
    let mut spec: Option<(u32, usize)> = None;
    loop {
        let position_s = spec.map_or(0.0, |(rate, _)| mono.len() as f64 / rate as f64);
        let corrupt = |reason: String| AudioError::Corrupt {
            path: path.to_path_buf(),
            at_s: position_s,
            reason,
        };
        let packet = match format.next_packet() {
            Ok(Some(packet)) => packet,
            Ok(None) => break,
            Err(SymphoniaError::IoError(e)) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
                break;
            }
            Err(e) => return Err(corrupt(e.to_string())),
        };
        if packet.track_id != track_id {
            continue;
        }
        let buffer = decoder
            .decode(&packet)
            .map_err(|e| corrupt(e.to_string()))?;
        let rate = buffer.spec().rate();
        let channels = buffer.spec().channels().count();
        match spec {
            None => spec = Some((rate, channels)),
            Some(known) if known != (rate, channels) => {
                return Err(AudioError::FormatChange {
                    path: path.to_path_buf(),
                    detail: format!(
                        "{} Hz × {} ch to {rate} Hz × {channels} ch",
                        known.0, known.1
                    ),
                });
            }
            Some(_) => {}
        }
        if channels == 0 {
            return Err(not_audio("a packet with no channels".into()));
        }
        buffer.copy_to_vec_interleaved(&mut interleaved);
        let scale = 1.0 / channels as f32;
        mono.extend(
            interleaved
                .chunks_exact(channels)
                .map(|frame| frame.iter().sum::<f32>() * scale),
        );
    }
    match spec {
        Some((sample_rate_hz, channels)) if !mono.is_empty() => Ok(DecodedAudio {
            samples: mono,
            sample_rate_hz,
            channels,
        }),
        _ => Err(AudioError::Empty {
            path: path.to_path_buf(),
        }),
    }
}

/// Decodes a file and brings it to the feature contract: mono at [`SAMPLE_RATE_HZ`].
pub fn load_for_features(path: &Path) -> Result<Vec<f32>, AudioError> {
    to_feature_rate(decode_file(path)?, path)
}

/// Decoded audio at the feature contract's rate; `path` names it in errors.
pub fn to_feature_rate(audio: DecodedAudio, path: &Path) -> Result<Vec<f32>, AudioError> {
    if audio.sample_rate_hz == SAMPLE_RATE_HZ {
        return Ok(audio.samples);
    }
    resample_mono(&audio.samples, audio.sample_rate_hz, SAMPLE_RATE_HZ).map_err(|source| {
        AudioError::Resample {
            path: path.to_path_buf(),
            from_hz: audio.sample_rate_hz,
            source,
        }
    })
}
