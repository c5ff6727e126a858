//! Reading and writing dataset files; every write goes to a temporary file in the target's
//! directory and is renamed into place, so a crash never leaves a half-written file.

use std::io::Write;
use std::path::Path;

use crate::error::DataError;
use crate::format::{decode_file_bytes, encode_file_bytes, Frame};

/// zstd level for files we write: fast, and still ~3× smaller than the raw msgpack.
pub const DEFAULT_ZSTD_LEVEL: i32 = 3;

/// Reads a `*.msgpack.zst` file.
pub fn read_frames(path: &Path) -> Result<Vec<Frame>, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    decode_file_bytes(&bytes, path)
}

/// Writes frames as a `*.msgpack.zst` file, atomically.
pub fn write_frames(path: &Path, frames: &[Frame]) -> Result<(), DataError> {
    write_atomic(path, &encode_file_bytes(frames, DEFAULT_ZSTD_LEVEL))
}

/// Writes `bytes` to `path` through a temporary file in the same directory and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), DataError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).map_err(|e| DataError::io(dir, e))?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(DataError::io(path, e));
    }
    Ok(())
}
