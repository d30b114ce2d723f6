//! Writing 16-bit PCM wav files (the synthetic dataset's audio, test fixtures).

use std::path::Path;

/// Writes interleaved samples in [-1, 1] (clipped) as a 16-bit PCM wav file.
pub fn write_pcm16(
    path: &Path,
    samples: &[f32],
    channels: u16,
    rate_hz: u32,
) -> std::io::Result<()> {
    let data_len = u32::try_from(samples.len() * 2)
        .map_err(|_| std::io::Error::other("too many samples for a wav file"))?;
    let mut bytes = Vec::with_capacity(44 + samples.len() * 2);
    bytes.extend_from_slice(b"RIFF");
    bytes.extend_from_slice(&(36 + data_len).to_le_bytes());
    bytes.extend_from_slice(b"WAVEfmt ");
    bytes.extend_from_slice(&16u32.to_le_bytes());
    bytes.extend_from_slice(&1u16.to_le_bytes()); // PCM
    bytes.extend_from_slice(&channels.to_le_bytes());
    bytes.extend_from_slice(&rate_hz.to_le_bytes());
    bytes.extend_from_slice(&(rate_hz * u32::from(channels) * 2).to_le_bytes());
    bytes.extend_from_slice(&(channels * 2).to_le_bytes());
    bytes.extend_from_slice(&16u16.to_le_bytes());
    bytes.extend_from_slice(b"data");
    bytes.extend_from_slice(&data_len.to_le_bytes());
    for &s in samples {
        bytes.extend_from_slice(&((s.clamp(-1.0, 1.0) * 32767.0).round() as i16).to_le_bytes());
    }
    std::fs::write(path, bytes)
}
