//! Writing files so that a reader never sees half of one: every file coldforge writes goes through here,
//! except the shards, which `shard::write_shard` streams under a temporary name of its own.

use crate::{Error, Result};
use serde::Serialize;
use std::path::Path;

/// Writes a file under a temporary name, then renames it into place, so a reader never sees half of it.
///
/// # Errors
/// A write or rename failure, naming the file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    // One fixed temporary name: a run killed mid-write leaves it behind, and the next run's write of the
    // same file takes it over.
    let tmp = path.with_extension("tmp-coldforge");
    if let Err(e) = std::fs::write(&tmp, bytes) {
        // A full disk: leave nothing half-written behind.
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(&tmp, e));
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// Writes a value as pretty JSON, atomically.
///
/// # Errors
/// A write failure.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    write_atomic(
        path,
        &serde_json::to_vec_pretty(value).expect("serializable"),
    )
}

/// Reads a JSON file into `T`, naming the file in any error.
///
/// # Errors
/// An unreadable file, or one that is not `T` as JSON.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text)
        .map_err(|e| Error::format(path, Some(e.line() as u64), e.to_string()))
}

/// Creates a folder and its parents.
///
/// # Errors
/// A creation failure, naming the folder.
pub fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))
}
