//! Rendering a [`Score`] to audio with a General MIDI SoundFont (rustysynth).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use rustysynth::{MidiFile, MidiFileSequencer, SoundFont, Synthesizer, SynthesizerSettings};

use super::score::Score;
use crate::contract::SAMPLE_RATE_HZ;

/// Where Debian's `timgm6mb-soundfont` and `fluid-soundfont-gm` put their General MIDI fonts,
/// in the order they are tried.
pub const SYSTEM_SOUNDFONTS: [&str; 3] = [
    "/usr/share/sounds/sf2/TimGM6mb.sf2",
    "/usr/share/sounds/sf2/FluidR3_GM.sf2",
    "/usr/share/sounds/sf2/default-GM.sf2",
];

/// Errors loading a SoundFont or rendering with it.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No SoundFont was given and none is installed.
    #[error(
        "no SoundFont: pass one, or install Debian's timgm6mb-soundfont (looked for {})",
        SYSTEM_SOUNDFONTS.join(", ")
    )]
    NoSoundFont,
    /// The file cannot be read.
    #[error("{path}")]
    Io {
        /// The SoundFont.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not a SoundFont rustysynth can use.
    #[error("{path}: not a usable SoundFont: {reason}")]
    Invalid {
        /// The SoundFont.
        path: PathBuf,
        /// rustysynth's message.
        reason: String,
    },
}

/// A loaded SoundFont that renders scores at the features' sample rate.
pub struct Renderer {
    sound_font: Arc<SoundFont>,
    path: PathBuf,
}

/// A MIDI event at a sample position.
enum Event {
    On { channel: u8, key: u8, velocity: u8 },
    Off { channel: u8, key: u8 },
}

/// Samples rendered per synthesiser call between events.
const BLOCK: usize = 512;

impl Renderer {
    /// Loads `path`, or the first of [`SYSTEM_SOUNDFONTS`] that exists.
    pub fn open(path: Option<&Path>) -> Result<Self, RenderError> {
        let path = match path {
            Some(p) => p.to_path_buf(),
            None => SYSTEM_SOUNDFONTS
                .iter()
                .map(PathBuf::from)
                .find(|p| p.is_file())
                .ok_or(RenderError::NoSoundFont)?,
        };
        let mut file = std::fs::File::open(&path).map_err(|source| RenderError::Io {
            path: path.clone(),
            source,
        })?;
        let sound_font = SoundFont::new(&mut file).map_err(|e| RenderError::Invalid {
            path: path.clone(),
            reason: format!("{e:?}"),
        })?;
        Ok(Self {
            sound_font: Arc::new(sound_font),
            path,
        })
    }

    /// The SoundFont's file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Renders a standard MIDI file to mono samples at [`SAMPLE_RATE_HZ`], as long as its
    /// music, scaled to a peak of 0.5.
    pub fn render_midi(&self, path: &Path) -> Result<Vec<f32>, RenderError> {
        let invalid = |reason: String| RenderError::Invalid {
            path: path.to_path_buf(),
            reason,
        };
        let mut file = std::fs::File::open(path).map_err(|source| RenderError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let midi = Arc::new(
            MidiFile::new(&mut file).map_err(|e| invalid(format!("not a MIDI file: {e:?}")))?,
        );
        let settings = SynthesizerSettings::new(SAMPLE_RATE_HZ as i32);
        let synth = Synthesizer::new(&self.sound_font, &settings)
            .map_err(|e| invalid(format!("{}: {e:?}", self.path.display())))?;
        let mut sequencer = MidiFileSequencer::new(synth);
        sequencer.play(&midi, false);
        let total = (midi.get_length() * SAMPLE_RATE_HZ as f64).round() as usize;
        let (mut left, mut right) = (vec![0.0f32; total], vec![0.0f32; total]);
        sequencer.render(&mut left, &mut right);
        Ok(mix_down(&left, &right))
    }

    /// Renders `score` to mono samples at [`SAMPLE_RATE_HZ`], exactly `score.duration_s` long,
    /// scaled to a peak of 0.5.
    pub fn render(&self, score: &Score) -> Result<Vec<f32>, RenderError> {
        let rate = SAMPLE_RATE_HZ as f64;
        let settings = SynthesizerSettings::new(SAMPLE_RATE_HZ as i32);
        let mut synth =
            Synthesizer::new(&self.sound_font, &settings).map_err(|e| RenderError::Invalid {
                path: self.path.clone(),
                reason: format!("{e:?}"),
            })?;
        for &(channel, program) in &score.programs {
            synth.process_midi_message(i32::from(channel), 0xC0, i32::from(program), 0);
        }
        let mut events: Vec<(usize, Event)> = Vec::with_capacity(2 * score.notes.len());
        for n in &score.notes {
            let (channel, key) = (n.channel, n.key);
            events.push((
                (n.start_s * rate) as usize,
                Event::On {
                    channel,
                    key,
                    velocity: n.velocity,
                },
            ));
            events.push(((n.end_s * rate) as usize, Event::Off { channel, key }));
        }
        // Offs before ons at the same sample, so that a repeated key sounds again.
        events.sort_by_key(|(at, e)| (*at, matches!(e, Event::On { .. })));

        let total = (score.duration_s * rate).round() as usize;
        let (mut left, mut right) = (vec![0.0f32; total], vec![0.0f32; total]);
        let mut position = 0;
        let mut next = events.iter().peekable();
        while position < total {
            while let Some((_, event)) = next.next_if(|(at, _)| *at <= position) {
                match *event {
                    Event::On {
                        channel,
                        key,
                        velocity,
                    } => synth.note_on(i32::from(channel), i32::from(key), i32::from(velocity)),
                    Event::Off { channel, key } => {
                        synth.note_off(i32::from(channel), i32::from(key))
                    }
                }
            }
            let until = next.peek().map_or(total, |(at, _)| (*at).min(total));
            let end = until.max(position + 1).min(position + BLOCK).min(total);
            synth.render(&mut left[position..end], &mut right[position..end]);
            position = end;
        }
        Ok(mix_down(&left, &right))
    }
}

/// The two channels' mean, scaled to a peak of 0.5.
fn mix_down(left: &[f32], right: &[f32]) -> Vec<f32> {
    let mut mono: Vec<f32> = left.iter().zip(right).map(|(l, r)| 0.5 * (l + r)).collect();
    let peak = mono.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    if peak > 0.0 {
        mono.iter_mut().for_each(|v| *v *= 0.5 / peak);
    }
    mono
}
