//! Errors of dataset reading and writing. Each names the file and, where it applies, the frame
//! and field.
use std::path::PathBuf;

use thiserror::Error;

#[derive(Debug, Error)]
pub enum DataError {
    #[error("{}: {error}", file.display())]
    Io { file: PathBuf, error: std::io::Error },
    #[error("{}: corrupt zstd stream: {message}", file.display())]
    Zstd { file: PathBuf, message: String },
    #[error("{}: invalid msgpack: {message}", file.display())]
    Msgpack { file: PathBuf, message: String },
    #[error("{}: frame {frame}: field `{field}`: {message}", file.display())]
    Field { file: PathBuf, frame: usize, field: String, message: String },
    #[error("{}: {message}", file.display())]
    Format { file: PathBuf, message: String },
}

impl DataError {
    pub(crate) fn io(file: &std::path::Path, source: std::io::Error) -> Self {
        DataError::Io { file: file.to_path_buf(), error: source }
    }
}
