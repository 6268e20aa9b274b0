//! Writing a file whole: to a temporary name beside it, then one rename(2) over it, so a reader
//! never sees half a file and an interrupted run leaves none.

use std::path::{Path, PathBuf};

/// The temporary name `path` is written under first (hidden, this process's).
pub fn temp_name(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Writes `data` to `path` through [`temp_name`] and a rename; on failure the temporary file is
/// removed and the error says which of the two paths failed.
pub fn write(path: &Path, data: &[u8]) -> Result<(), (PathBuf, std::io::Error)> {
    let tmp = temp_name(path);
    std::fs::write(&tmp, data).map_err(|e| (tmp.clone(), e))?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        (path.to_path_buf(), e)
    })
}
