//! Reading and writing float32 `.npy` arrays (the ConductorMotion100 layout).

use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::{Path, PathBuf};

use npyz::WriterBuilder;

/// Errors reading or writing an array file; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum NpyError {
    /// The file could not be opened, read or written.
    #[error("{path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not a float32 `.npy` array.
    #[error("{path}: not a float32 .npy array: {reason}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The array has the wrong shape.
    #[error("{path}: array of shape {got:?}, expected {expected}")]
    Shape {
        /// The file.
        path: PathBuf,
        /// The shape found.
        got: Vec<u64>,
        /// The shape wanted, in words.
        expected: String,
    },
}

/// A float32 array read from a `.npy` file: its shape and its values in row-major order.
#[derive(Clone, Debug, PartialEq)]
pub struct NpyArray {
    /// Dimensions.
    pub shape: Vec<u64>,
    /// Values, row-major.
    pub values: Vec<f32>,
}

impl NpyArray {
    /// Checks the trailing dimensions (`None` matches any size) and the rank.
    pub fn expect_shape(self, path: &Path, expected: &[Option<u64>]) -> Result<Self, NpyError> {
        let fits = self.shape.len() == expected.len()
            && self
                .shape
                .iter()
                .zip(expected)
                .all(|(&got, want)| want.is_none_or(|w| w == got));
        if fits {
            Ok(self)
        } else {
            let words: Vec<String> = expected
                .iter()
                .map(|d| d.map_or_else(|| "N".to_string(), |v| v.to_string()))
                .collect();
            Err(NpyError::Shape {
                path: path.to_path_buf(),
                got: self.shape,
                expected: format!("({})", words.join(", ")),
            })
        }
    }
}

/// Reads a `(T, 13, 2)` keypoint motion.
pub fn read_motion(path: &Path) -> Result<crate::Motion, NpyError> {
    let shape = [None, Some(firmware_shared::KEYPOINT_COUNT as u64), Some(2)];
    let array = read_f32(path)?.expect_shape(path, &shape)?;
    crate::Motion::from_flat(array.values).ok_or_else(|| NpyError::Format {
        path: path.to_path_buf(),
        reason: "keypoint values are not whole frames".into(),
    })
}

/// Writes a motion as a `(T, 13, 2)` float32 array.
pub fn write_motion(path: &Path, motion: &crate::Motion) -> Result<(), NpyError> {
    write_f32(path, &motion.shape().map(|d| d as u64), motion.as_flat())
}

/// Reads a float32 (or float64, converted) `.npy` file in C order.
pub fn read_f32(path: &Path) -> Result<NpyArray, NpyError> {
    let io = |source| NpyError::Io {
        path: path.to_path_buf(),
        source,
    };
    let format = |reason: String| NpyError::Format {
        path: path.to_path_buf(),
        reason,
    };
    let file = File::open(path).map_err(io)?;
    let npy = npyz::NpyFile::new(BufReader::new(file)).map_err(|e| format(e.to_string()))?;
    let fortran = npy.order() == npyz::Order::Fortran;
    let shape = npy.shape().to_vec();
    let values = match npy.dtype() {
        npyz::DType::Plain(t) if t.type_char() == npyz::TypeChar::Float && t.size_field() == 4 => {
            npy.into_vec::<f32>().map_err(|e| format(e.to_string()))?
        }
        npyz::DType::Plain(t) if t.type_char() == npyz::TypeChar::Float && t.size_field() == 8 => {
            npy.into_vec::<f64>()
                .map_err(|e| format(e.to_string()))?
                .into_iter()
                .map(|v| v as f32)
                .collect()
        }
        other => return Err(format(format!("dtype {}", other.descr()))),
    };
    let values = if fortran {
        fortran_to_c(&shape, &values)
    } else {
        values
    };
    Ok(NpyArray { shape, values })
}

/// Reorders column-major values of an array of `shape` into row-major order.
fn fortran_to_c(shape: &[u64], values: &[f32]) -> Vec<f32> {
    let dims: Vec<usize> = shape.iter().map(|&d| d as usize).collect();
    let mut out = vec![0.0; values.len()];
    let mut index = vec![0usize; dims.len()];
    for value in out.iter_mut() {
        // Column-major offset of the row-major position `index`.
        let mut offset = 0;
        let mut stride = 1;
        for (i, &d) in index.iter().zip(&dims) {
            offset += i * stride;
            stride *= d;
        }
        *value = values[offset];
        // Advance `index` in row-major order (last axis fastest).
        for axis in (0..dims.len()).rev() {
            index[axis] += 1;
            if index[axis] < dims[axis] {
                break;
            }
            index[axis] = 0;
        }
    }
    out
}

/// Writes `values` as a float32 `.npy` array of the given shape.
pub fn write_f32(path: &Path, shape: &[u64], values: &[f32]) -> Result<(), NpyError> {
    let io = |source| NpyError::Io {
        path: path.to_path_buf(),
        source,
    };
    let expected: u64 = shape.iter().product();
    if expected != values.len() as u64 {
        return Err(NpyError::Shape {
            path: path.to_path_buf(),
            got: shape.to_vec(),
            expected: format!("{} values", values.len()),
        });
    }
    let file = File::create(path).map_err(io)?;
    let mut writer = npyz::WriteOptions::<f32>::new()
        .default_dtype()
        .shape(shape)
        .writer(BufWriter::new(file))
        .begin_nd()
        .map_err(io)?;
    writer.extend(values.iter().copied()).map_err(io)?;
    writer.finish().map_err(io)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_keeps_shape_and_values() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("a.npy");
        let values: Vec<f32> = (0..24).map(|v| v as f32 * 0.5).collect();
        write_f32(&path, &[2, 3, 4], &values).expect("write");
        let back = read_f32(&path).expect("read");
        assert_eq!(back.shape, vec![2, 3, 4]);
        assert_eq!(back.values, values);
        assert!(
            back.clone()
                .expect_shape(&path, &[None, Some(3), Some(4)])
                .is_ok()
        );
        let err = back
            .expect_shape(&path, &[None, Some(128)])
            .expect_err("wrong rank");
        assert!(err.to_string().contains("(N, 128)"), "{err}");
    }

    #[test]
    fn fortran_order_is_read_row_major() {
        // The 2 × 3 array [[0, 1, 2], [3, 4, 5]] stored column by column.
        let column_major = [0.0, 3.0, 1.0, 4.0, 2.0, 5.0];
        assert_eq!(
            fortran_to_c(&[2, 3], &column_major),
            vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
        );
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("f.npy");
        let mut writer = npyz::WriteOptions::<f32>::new()
            .default_dtype()
            .shape(&[2, 3])
            .order(npyz::Order::Fortran)
            .writer(std::fs::File::create(&path).expect("create"))
            .begin_nd()
            .expect("header");
        writer.extend(column_major).expect("data");
        writer.finish().expect("finish");
        let back = read_f32(&path).expect("read");
        assert_eq!(back.shape, vec![2, 3]);
        assert_eq!(back.values, vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
    }

    #[test]
    fn a_text_file_is_a_format_error_naming_the_file() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("bad.npy");
        std::fs::write(&path, "not numpy").expect("write");
        let err = read_f32(&path).expect_err("not npy");
        assert!(matches!(err, NpyError::Format { .. }));
        assert!(err.to_string().contains("bad.npy"));
    }
}
