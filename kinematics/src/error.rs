//! Errors of loading a robot description.

use std::path::PathBuf;

/// A robot description that cannot be loaded. Each names the file, and for MJCF the element
/// and its line.
#[derive(Debug, thiserror::Error)]
pub enum DescriptionError {
    /// The file could not be read.
    #[error("cannot read {}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not well-formed XML.
    #[error("{}: not well-formed XML: {message}", path.display())]
    Xml {
        /// The file.
        path: PathBuf,
        /// The XML parser's message, with line and column.
        message: String,
    },
    /// An element is wrong or not supported.
    #[error("{}:{line}:{column}: <{element}>: {message}", path.display())]
    Element {
        /// The file.
        path: PathBuf,
        /// 1-based line of the element.
        line: u32,
        /// 1-based column.
        column: u32,
        /// The element's tag.
        element: String,
        /// What is wrong.
        message: String,
    },
    /// A URDF file is wrong (urdf-rs does not report lines; the message names the element).
    #[error("{}: {message}", path.display())]
    Urdf {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Neither MJCF nor URDF.
    #[error("{}: not a robot description (expected an MJCF <mujoco> or a URDF <robot> file)", path.display())]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
}
