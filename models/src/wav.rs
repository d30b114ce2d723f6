//! Writing 16-bit PCM wav files (the synthetic dataset's audio, recordings, test fixtures),
//! with `hound`.

use std::path::Path;

fn io_error(error: hound::Error) -> std::io::Error {
    match error {
        hound::Error::IoError(e) => e,
        other => std::io::Error::other(other),
    }
}

/// Writes interleaved samples in [-1, 1] (clipped) as a 16-bit PCM wav file.
pub fn write_pcm16(
    path: &Path,
    samples: &[f32],
    channels: u16,
    rate_hz: u32,
) -> std::io::Result<()> {
    let spec = hound::WavSpec {
        channels,
        sample_rate: rate_hz,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut writer = hound::WavWriter::create(path, spec).map_err(io_error)?;
    for &s in samples {
        writer
            .write_sample((s.clamp(-1.0, 1.0) * 32767.0).round() as i16)
            .map_err(io_error)?;
    }
    writer.finalize().map_err(io_error)
}
