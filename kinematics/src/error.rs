//! Errors of loading a robot description.

use std::path::PathBuf;

/// A robot description that cannot be loaded. Each names the file, and where it can the element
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
    /// Neither MJCF nor URDF.
    #[error("{}: not a robot description (expected an MJCF <mujoco> or a URDF <robot> file)", path.display())]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
}

/// An error at `node` of the document read from `path`, with its line and column.
pub(crate) fn element_error(
    path: &std::path::Path,
    node: roxmltree::Node<'_, '_>,
    message: impl Into<String>,
) -> DescriptionError {
    let pos = node.document().text_pos_at(node.range().start);
    DescriptionError::Element {
        path: path.to_path_buf(),
        line: pos.row,
        column: pos.col,
        element: node.tag_name().name().to_string(),
        message: message.into(),
    }
}

/// `N` finite numbers separated by white space, the value of `attribute` (named in the message).
pub(crate) fn parse_numbers<const N: usize>(
    text: &str,
    attribute: &str,
) -> Result<[f64; N], String> {
    let mut out = [0.0; N];
    let mut count = 0;
    for word in text.split_whitespace() {
        match word.parse::<f64>() {
            Ok(v) if v.is_finite() && count < N => out[count] = v,
            _ => count = N + 1,
        }
        count += 1;
    }
    if count == N {
        Ok(out)
    } else {
        Err(format!("{attribute}=\"{text}\" is not {N} finite numbers"))
    }
}
