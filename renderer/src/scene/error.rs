//! Errors of loading a scene: each names the file and, where there is one, the line and
//! column, and says what was expected.

use std::fmt;
use std::path::{Path, PathBuf};

/// A 1-based line and column in a file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Location {
    /// 1-based line.
    pub line: usize,
    /// 1-based column (in characters).
    pub col: usize,
}

impl Location {
    /// The location of byte offset `offset` in `text`.
    pub fn of_offset(text: &str, offset: usize) -> Location {
        let offset = offset.min(text.len());
        let before = &text[..text.floor_char_boundary(offset)];
        let line = before.matches('\n').count() + 1;
        let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        Location { line, col }
    }
}

/// Why a scene could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// A file could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not what was expected (syntax, unknown key, wrong type or value).
    #[error("{}{}: {message}", path.display(), fmt_loc(location))]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Where, if known.
        location: Option<Location>,
        /// What is wrong and what was expected.
        message: String,
    },
    /// Embree refused the geometry.
    #[error("building the acceleration structure: {0}")]
    Accel(#[from] crate::accel::embree::EmbreeError),
}

fn fmt_loc(l: &Option<Location>) -> String {
    match l {
        Some(l) => format!(":{}:{}", l.line, l.col),
        None => String::new(),
    }
}

impl SceneError {
    /// An `Invalid` error at byte `offset` of `text` (the contents of `path`).
    pub fn at(path: &Path, text: &str, offset: Option<usize>, message: impl fmt::Display) -> Self {
        SceneError::Invalid {
            path: path.to_path_buf(),
            location: offset.map(|o| Location::of_offset(text, o)),
            message: message.to_string(),
        }
    }

    /// An `Invalid` error with a known line (and optional column) of `path`.
    pub fn at_line(path: &Path, line: usize, col: usize, message: impl fmt::Display) -> Self {
        SceneError::Invalid {
            path: path.to_path_buf(),
            location: Some(Location { line, col }),
            message: message.to_string(),
        }
    }

    /// An `Invalid` error without a location.
    pub fn invalid(path: &Path, message: impl fmt::Display) -> Self {
        SceneError::Invalid {
            path: path.to_path_buf(),
            location: None,
            message: message.to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_map_to_lines_and_columns() {
        let t = "ab\ncdé\nf";
        assert_eq!(Location::of_offset(t, 0), Location { line: 1, col: 1 });
        assert_eq!(Location::of_offset(t, 4), Location { line: 2, col: 2 });
        assert_eq!(
            Location::of_offset(t, t.len()),
            Location { line: 3, col: 2 }
        );
    }
}
