//! Writing files so that a reader never sees half of one, and two writers never spoil each other's:
//! every file coldforge writes goes through [`AtomicFile`] (directly, or through [`write_atomic`]).
//!
//! A write goes to a temporary in the target's folder, named uniquely for this write
//! (`NAME.PID-SEQ-NANOS.tmp-coldforge`, created with `O_EXCL`), which the writer holds locked (`flock`)
//! for its whole life. It is synced, renamed over the target, and the folder is synced. So workers of a
//! distributed run that write the same file at once (`sources.csv`, `index.json`: the same bytes) each
//! rename a complete file of their own, and a killed run leaves only unlocked temporaries behind: the
//! first write of a later run into that folder removes them (a temporary still locked belongs to a live
//! writer, on this machine or, on a shared volume whose locks are honoured (NFS), another, and is kept).

use crate::{Error, Result};
use serde::Serialize;
use std::collections::HashSet;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

/// How every temporary coldforge writes ends.
pub const TEMP_SUFFIX: &str = ".tmp-coldforge";

/// A file being written under a temporary name of its own, put in place by [`AtomicFile::commit`];
/// dropped uncommitted (an error on the way, a failed commit included), its temporary is removed.
#[derive(Debug)]
pub struct AtomicFile {
    target: PathBuf,
    temp: PathBuf,
    /// The open, locked temporary; `None` once it has been renamed into place.
    file: Option<File>,
}

impl AtomicFile {
    /// Starts writing `target`: creates its folder (and parents) when missing, then creates and locks a
    /// new temporary beside it, after removing a killed run's temporaries from that folder (once per
    /// folder and process).
    ///
    /// # Errors
    /// The folder cannot be made or written (naming it).
    pub fn create(target: &Path) -> Result<Self> {
        let folder = folder_of(target);
        create_dir(&folder)?;
        clean_once(&folder)?;
        let name = target
            .file_name()
            .ok_or_else(|| Error::invalid(format!("{}: not a file name", target.display())))?;
        loop {
            let mut temp_name = name.to_os_string();
            temp_name.push(format!(".{}{TEMP_SUFFIX}", unique_tag()));
            let temp = target.with_file_name(temp_name);
            let injected = fault_injection(target, &temp);
            let opened = if injected {
                File::options().write(true).open(&temp)
            } else {
                File::options().write(true).create_new(true).open(&temp)
            };
            let file = match opened {
                Ok(f) => f,
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(Error::io(&temp, e)),
            };
            // A file system without locks: the write goes on unlocked, and cleaners keep what they
            // cannot lock, so nothing is lost (a killed run's temporaries then stay).
            let _ = file.lock();
            // Another process cleaning the folder may have taken the new file for a dead run's in the
            // moment before the lock (it unlinks only what it could lock): then start over. (An injected
            // fault's link opens /dev/full, not itself.)
            if injected || same_file(&file, &temp) {
                return Ok(Self {
                    target: target.to_path_buf(),
                    temp,
                    file: Some(file),
                });
            }
        }
    }

    /// The temporary's path (for error messages about writes to it).
    pub fn temp_path(&self) -> &Path {
        &self.temp
    }

    /// The temporary, open for writing.
    pub fn file(&self) -> &File {
        self.file.as_ref().expect("open until committed")
    }

    /// Syncs the temporary, renames it over the target and syncs the folder.
    ///
    /// # Errors
    /// A sync or rename failure, naming the file; the temporary is removed.
    pub fn commit(mut self) -> Result<()> {
        self.file()
            .sync_all()
            .map_err(|e| Error::io(&self.temp, e))?;
        std::fs::rename(&self.temp, &self.target).map_err(|e| Error::io(&self.target, e))?;
        // In place: nothing to remove on drop; closing releases the lock.
        self.file = None;
        let folder = folder_of(&self.target);
        sync_folder(&folder).map_err(|e| Error::io(&folder, e))
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.is_some() {
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}

/// A tag no other write of this or another process uses: the process id, a counter and the time.
fn unique_tag() -> String {
    static SEQ: AtomicU64 = AtomicU64::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    format!(
        "{}-{}-{nanos:09}",
        std::process::id(),
        SEQ.fetch_add(1, Ordering::Relaxed)
    )
}

/// The folder a path's file lives in (`.` for a bare name).
fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Whether `path` still names the open `file`.
fn same_file(file: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), std::fs::symlink_metadata(path)) {
        (Ok(a), Ok(b)) => (a.dev(), a.ino()) == (b.dev(), b.ino()),
        _ => false,
    }
}

/// Makes a folder's entries (a rename into it) durable.
fn sync_folder(folder: &Path) -> std::io::Result<()> {
    File::open(folder)?.sync_all()
}

/// Removes the temporaries a killed run left in `folder`, the first time this process writes there.
fn clean_once(folder: &Path) -> Result<()> {
    static CLEANED: Mutex<Option<HashSet<PathBuf>>> = Mutex::new(None);
    let key = std::fs::canonicalize(folder).unwrap_or_else(|_| folder.to_path_buf());
    {
        let mut cleaned = CLEANED.lock().unwrap_or_else(|p| p.into_inner());
        if !cleaned.get_or_insert_with(HashSet::new).insert(key) {
            return Ok(());
        }
    }
    remove_stale_temporaries(folder).map(|_| ())
}

/// Removes every temporary in `folder` that no live writer holds (its lock can be taken); returns how
/// many. Temporaries of live writers, and files that are not coldforge's temporaries, are kept.
///
/// # Errors
/// The folder cannot be listed (a missing folder is not an error: nothing to clean).
pub fn remove_stale_temporaries(folder: &Path) -> Result<usize> {
    let entries = match std::fs::read_dir(folder) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(Error::io(folder, e)),
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let path = entry.path();
        if !entry.file_name().to_string_lossy().ends_with(TEMP_SUFFIX) {
            continue;
        }
        // A link (a fault-injection test's /dev/full) has nothing to lock: it is a dead run's.
        let dead = if entry.file_type().is_ok_and(|t| t.is_symlink()) {
            std::fs::remove_file(&path).is_ok()
        } else {
            // Locked by us now (a write-mode open: NFS locks need one), so its writer is gone; unlinked
            // while we hold the lock, so a writer that created it a moment ago sees it gone and starts
            // over (`AtomicFile::create`). A lock refused for any reason keeps the file.
            File::options()
                .write(true)
                .open(&path)
                .is_ok_and(|f| f.try_lock().is_ok() && std::fs::remove_file(&path).is_ok())
        };
        removed += usize::from(dead);
    }
    Ok(removed)
}

/// Test hook (docs/reliability.md): with `COLDFORGE_FAULT_FULL_DISK` set to a file name, the temporary
/// of every write of that file is a link to `/dev/full`, so its writes fail as on a full disk.
/// Returns whether it made the link.
fn fault_injection(target: &Path, temp: &Path) -> bool {
    std::env::var_os("COLDFORGE_FAULT_FULL_DISK").is_some_and(|name| {
        target.file_name() == Some(name.as_os_str())
            && std::os::unix::fs::symlink("/dev/full", temp).is_ok()
    })
}

/// Writes a file atomically ([`AtomicFile`]): a reader sees the old file or the whole new one.
///
/// # Errors
/// A write, sync or rename failure, naming the file (a full disk included); nothing is left behind.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let out = AtomicFile::create(path)?;
    let mut f = out.file();
    f.write_all(bytes)
        .map_err(|e| Error::io(out.temp_path(), e))?;
    out.commit()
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

/// SHA-256 (hex) of a file's bytes, read in blocks.
///
/// # Errors
/// A file that cannot be read (naming it).
pub fn sha256_of(path: &Path) -> Result<String> {
    use sha2::Digest as _;
    use std::io::Read as _;
    let mut file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut hasher = sha2::Sha256::new();
    let mut block = vec![0u8; 1 << 20];
    loop {
        let n = file.read(&mut block).map_err(|e| Error::io(path, e))?;
        if n == 0 {
            break;
        }
        hasher.update(&block[..n]);
    }
    Ok(format!("{:x}", hasher.finalize()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn writers_of_one_file_at_once_all_succeed_and_leave_one_whole_file() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("index.json");
        let bodies: Vec<Vec<u8>> = (0..8u8).map(|i| vec![b'a' + i; 100_000]).collect();
        for _ in 0..20 {
            std::thread::scope(|s| {
                for body in &bodies {
                    let target = &target;
                    s.spawn(move || write_atomic(target, body).unwrap());
                }
            });
            let got = std::fs::read(&target).unwrap();
            assert!(bodies.contains(&got), "a whole body, not a mix");
            assert_eq!(names(dir.path()), ["index.json"]);
        }
    }

    #[test]
    fn a_dead_writers_temporaries_are_removed_and_a_live_ones_kept() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        // A live writer (another open file description: flock refuses it to us as to another process).
        let live = AtomicFile::create(&d.join("train-000000.tar")).unwrap();
        let live_name = live
            .temp_path()
            .file_name()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        // A killed run's temporaries: unlocked files with the suffix (today's name and the old fixed one).
        std::fs::write(d.join("sources.csv.123-0-000000001.tmp-coldforge"), b"half").unwrap();
        std::fs::write(d.join("index.tmp-coldforge"), b"half").unwrap();
        std::fs::write(d.join("notes.txt"), b"a user's file").unwrap();
        assert_eq!(remove_stale_temporaries(d).unwrap(), 2);
        let mut want = vec!["notes.txt".to_string(), live_name];
        want.sort();
        assert_eq!(names(d), want);
        live.commit().unwrap();
        assert_eq!(names(d), ["notes.txt", "train-000000.tar"]);
    }

    #[test]
    fn the_first_write_into_a_folder_cleans_it_and_an_abandoned_write_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::write(d.join("a.json.9-9-000000009.tmp-coldforge"), b"half").unwrap();
        write_atomic(&d.join("b.json"), b"{}").unwrap();
        assert_eq!(names(d), ["b.json"]);
        let abandoned = AtomicFile::create(&d.join("c.json")).unwrap();
        abandoned.file().write_all(b"partial").unwrap();
        drop(abandoned);
        assert_eq!(names(d), ["b.json"]);
    }

    #[test]
    fn an_injected_full_disk_fails_naming_the_file_and_leaves_nothing() {
        // Set for this process only while the write runs; the other tests write other names.
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("fault-injected.csv");
        // SAFETY: no other thread of the test binary reads this variable for another file name.
        unsafe { std::env::set_var("COLDFORGE_FAULT_FULL_DISK", "fault-injected.csv") };
        let err = write_atomic(&target, &[0u8; 1 << 16])
            .unwrap_err()
            .to_string();
        unsafe { std::env::remove_var("COLDFORGE_FAULT_FULL_DISK") };
        assert!(err.contains("fault-injected.csv"), "{err}");
        assert!(err.to_lowercase().contains("no space left"), "{err}");
        assert!(names(dir.path()).is_empty(), "{:?}", names(dir.path()));
    }
}
