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

/// Writes `bytes` to `path` without ever destroying what the user named: a regular file (or a
/// new one) is replaced atomically, through a temporary file in the same directory and a
/// rename, so a crash never leaves it half written; a symbolic link is followed, and its target
/// written the same way; anything else that exists (a device, a FIFO, `/dev/stdout`) is
/// written through in place. `-` is standard output. A failed write is an error naming the
/// path.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), DataError> {
    if path.as_os_str() == "-" {
        let mut out = std::io::stdout().lock();
        return out.write_all(bytes).and_then(|()| out.flush()).map_err(|e| DataError::io(path, e));
    }
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => match std::fs::canonicalize(path) {
            // A link to a file (or to nothing yet, under an existing directory): write its target.
            Ok(target) => write_atomic(&target, bytes),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                write_through(path, bytes).map_err(|e| DataError::io(path, e))
            }
            Err(e) => Err(DataError::io(path, e)),
        },
        Ok(m) if !m.file_type().is_file() && !m.file_type().is_dir() => {
            write_through(path, bytes).map_err(|e| DataError::io(path, e))
        }
        _ => replace_file(path, bytes),
    }
}

/// Writes into what `path` already is (a device, a FIFO, a dangling link's new target).
fn write_through(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut f = std::fs::OpenOptions::new().write(true).create(true).truncate(true).open(path)?;
    f.write_all(bytes)?;
    f.flush()
}

/// Replaces the regular file `path` (or creates it) through a temporary file and a rename.
fn replace_file(path: &Path, bytes: &[u8]) -> Result<(), DataError> {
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

/// `path` with `.` dropped and `dir/..` folded, lexically (for paths that are printed and
/// compared; a `..` above the start is kept).
pub fn normalize(path: &Path) -> std::path::PathBuf {
    use std::path::Component;
    let mut out: Vec<Component> = Vec::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir if matches!(out.last(), Some(Component::Normal(_))) => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    if out.is_empty() {
        std::path::PathBuf::from(".")
    } else {
        out.iter().collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_regular_file_is_replaced_and_a_new_one_created() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("sub/report.json");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        let left: Vec<_> = std::fs::read_dir(p.parent().unwrap()).unwrap().collect();
        assert_eq!(left.len(), 1, "no temporary file left: {left:?}");
    }

    #[cfg(unix)]
    #[test]
    fn a_symlink_is_written_through_and_stays_a_link() {
        let d = tempfile::tempdir().unwrap();
        let target = d.path().join("real.json");
        std::fs::write(&target, b"old").unwrap();
        let link = d.path().join("link.json");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        write_atomic(&link, b"new").unwrap();
        assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink(), "the link is kept");
        assert_eq!(std::fs::read(&target).unwrap(), b"new", "its target is written");
        // A dangling link gets its target created.
        let dangling = d.path().join("dangling.json");
        std::os::unix::fs::symlink(d.path().join("later.json"), &dangling).unwrap();
        write_atomic(&dangling, b"late").unwrap();
        assert!(std::fs::symlink_metadata(&dangling).unwrap().file_type().is_symlink());
        assert_eq!(std::fs::read(d.path().join("later.json")).unwrap(), b"late");
    }

    #[cfg(unix)]
    #[test]
    fn a_fifo_is_written_through_and_stays_a_fifo() {
        use std::os::unix::fs::FileTypeExt;
        let d = tempfile::tempdir().unwrap();
        let fifo = d.path().join("pipe");
        let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: `c` is a valid NUL-terminated path; mkfifo only reads it.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0, "mkfifo");
        let reader = {
            let fifo = fifo.clone();
            std::thread::spawn(move || std::fs::read(fifo).unwrap())
        };
        write_atomic(&fifo, b"through the pipe").unwrap();
        assert_eq!(reader.join().unwrap(), b"through the pipe");
        assert!(std::fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo(), "still a FIFO");
    }

    #[test]
    fn a_write_that_cannot_be_done_is_an_error_naming_the_path() {
        let d = tempfile::tempdir().unwrap();
        let e = write_atomic(d.path(), b"x").unwrap_err().to_string();
        assert!(e.contains(&d.path().display().to_string()), "{e}");
        assert!(d.path().is_dir(), "the directory is left as it was");
    }
}
