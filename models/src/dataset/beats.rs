//! `beats.json`: the beats of a piece's score, in seconds from its start.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::DatasetError;

/// The score's timing, as the reference data's `NAME.beats.json` lays it out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct BeatTimes {
    /// Where the piece came from (a corpus path or a generator's description).
    #[serde(default)]
    pub source: String,
    /// Every beat, in seconds, ascending.
    pub beats: Vec<f64>,
    /// The first beat of every bar, in seconds.
    #[serde(default)]
    pub downbeats: Vec<f64>,
    /// `(numerator, denominator, start_s)` of each metre.
    #[serde(default)]
    pub time_signatures: Vec<(u32, u32, f64)>,
    /// `(start_s, bpm)` of each tempo.
    #[serde(default)]
    pub tempo_changes: Vec<(f64, f64)>,
}

impl BeatTimes {
    /// Reads a `beats.json` file; the beats must be finite and ascending.
    pub fn read(path: &Path) -> Result<Self, DatasetError> {
        let text = std::fs::read_to_string(path).map_err(|source| DatasetError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let beats: Self = serde_json::from_str(&text).map_err(|e| DatasetError::Format {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        let ascending = beats.beats.windows(2).all(|w| w[0] < w[1]);
        if !ascending || beats.beats.iter().any(|b| !b.is_finite()) {
            return Err(DatasetError::Format {
                path: path.to_path_buf(),
                reason: "beats must be finite and ascending".into(),
            });
        }
        Ok(beats)
    }

    /// Writes the file (pretty JSON).
    pub fn write(&self, path: &Path) -> Result<(), DatasetError> {
        let text = serde_json::to_string_pretty(self).map_err(|e| DatasetError::Format {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        std::fs::write(path, text).map_err(|source| DatasetError::Io {
            path: path.to_path_buf(),
            source,
        })
    }

    /// The beats in `[start_s, end_s)`, shifted to start at `start_s`.
    pub fn window(&self, start_s: f64, end_s: f64) -> Vec<f64> {
        self.beats
            .iter()
            .filter(|b| (start_s..end_s).contains(*b))
            .map(|b| b - start_s)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_reference_layout_and_refuses_disorder() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("beats.json");
        std::fs::write(
            &path,
            r#"{"source": "bach/bwv66.6.mxl", "beats": [0.0, 0.625, 1.25], "downbeats": [0.0],
                "time_signatures": [[4, 4, 0.0]], "tempo_changes": [[0.0, 96.0]]}"#,
        )
        .unwrap();
        let beats = BeatTimes::read(&path).unwrap();
        assert_eq!(beats.time_signatures, vec![(4, 4, 0.0)]);
        assert_eq!(beats.window(0.5, 2.0), vec![0.125, 0.75]);
        beats.write(&path).unwrap();
        assert_eq!(BeatTimes::read(&path).unwrap(), beats);

        std::fs::write(&path, r#"{"beats": [1.0, 0.5]}"#).unwrap();
        let err = BeatTimes::read(&path).unwrap_err().to_string();
        assert!(
            err.contains("beats.json") && err.contains("ascending"),
            "{err}"
        );
        std::fs::write(&path, "not json").unwrap();
        assert!(BeatTimes::read(&path).is_err());
    }
}
