//! A run folder's files changed as one step. The end of an epoch (or an interruption) changes several
//! files — the weights, the optimizer state, a checkpoint, metrics.csv, skipped.csv, state.json — and a
//! run killed between two of them (SIGKILL, power loss) would resume from a state that does not match
//! its weights, train an epoch again and append a second metrics row. So the new files are written
//! complete into a staging folder, which is renamed in one step once all are there (the commit point);
//! only then are they moved into place. A run that finds a committed folder finishes moving it; a
//! staging folder that never committed is removed, and the run resumes from the files before it.

use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// The folder new files are written into.
const STAGING: &str = ".commit-staging";
/// The staging folder once complete: its files are to be moved into place.
const COMMITTED: &str = ".commit-ready";
/// The list of (staged name, target relative to the run folder) in a staging folder.
const LIST: &str = "files.json";

/// Files being staged for one commit.
pub struct Commit {
    run: PathBuf,
    staging: PathBuf,
    files: Vec<(String, PathBuf)>,
}

impl Commit {
    /// Begins a commit into `run` (any staging folder left by a killed run is removed first).
    ///
    /// # Errors
    /// The staging folder cannot be made.
    pub fn begin(run: &Path) -> Result<Commit> {
        let staging = run.join(STAGING);
        if staging.exists() {
            std::fs::remove_dir_all(&staging).map_err(|e| Error::io(&staging, e))?;
        }
        crate::files::create_dir(&staging)?;
        Ok(Commit {
            run: run.to_path_buf(),
            staging,
            files: Vec::new(),
        })
    }

    /// Where to write the new version of `target` (a path inside the run folder); it is put in place by
    /// [`Commit::finish`].
    pub fn stage(&mut self, target: &Path) -> PathBuf {
        // The target's own name after a number: a writer that adds an extension it misses finds it.
        let file = target
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        let name = format!("{}-{file}", self.files.len());
        let relative = target
            .strip_prefix(&self.run)
            .unwrap_or(target)
            .to_path_buf();
        self.files.push((name.clone(), relative));
        self.staging.join(name)
    }

    /// Stages `bytes` as the new `target`.
    ///
    /// # Errors
    /// A write failure.
    pub fn write(&mut self, target: &Path, bytes: &[u8]) -> Result<()> {
        let path = self.stage(target);
        std::fs::write(&path, bytes).map_err(|e| Error::io(&path, e))
    }

    /// Syncs the staged files, commits them (one rename) and moves them into place.
    ///
    /// # Errors
    /// A write, sync or rename failure.
    pub fn finish(self) -> Result<()> {
        for (name, _) in &self.files {
            sync(&self.staging.join(name))?;
        }
        let list = self.staging.join(LIST);
        let text = serde_json::to_vec(&self.files).expect("a file list serializes");
        std::fs::write(&list, text).map_err(|e| Error::io(&list, e))?;
        sync(&list)?;
        sync(&self.staging)?;
        let committed = self.run.join(COMMITTED);
        std::fs::rename(&self.staging, &committed).map_err(|e| Error::io(&committed, e))?;
        sync(&self.run)?;
        apply(&self.run)
    }
}

/// Finishes a commit a killed run left committed, and removes one it left uncommitted; called before a
/// run folder's files are read.
///
/// # Errors
/// A damaged commit list, a rename failure.
pub fn recover(run: &Path) -> Result<()> {
    if run.join(COMMITTED).exists() {
        apply(run)?;
    }
    let staging = run.join(STAGING);
    if staging.exists() {
        std::fs::remove_dir_all(&staging).map_err(|e| Error::io(&staging, e))?;
    }
    Ok(())
}

/// Moves a committed folder's files into place (those already moved are skipped), then removes it.
fn apply(run: &Path) -> Result<()> {
    let committed = run.join(COMMITTED);
    let list = committed.join(LIST);
    let files: Vec<(String, PathBuf)> = crate::files::read_json(&list)?;
    for (name, target) in &files {
        let staged = committed.join(name);
        if !staged.exists() {
            continue;
        }
        let target = run.join(target);
        if let Some(parent) = target.parent() {
            crate::files::create_dir(parent)?;
        }
        std::fs::rename(&staged, &target).map_err(|e| Error::io(&target, e))?;
        if let Some(parent) = target.parent() {
            sync(parent)?;
        }
    }
    std::fs::remove_dir_all(&committed).map_err(|e| Error::io(&committed, e))
}

/// Flushes a file or folder to the disk.
fn sync(path: &Path) -> Result<()> {
    std::fs::File::open(path)
        .and_then(|f| f.sync_all())
        .map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_commit_puts_every_file_in_place_and_a_killed_one_is_finished_or_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path();
        std::fs::write(run.join("a"), "old a").unwrap();
        let mut c = Commit::begin(run).unwrap();
        c.write(&run.join("a"), b"new a").unwrap();
        c.write(&run.join("sub/b"), b"new b").unwrap();
        c.finish().unwrap();
        assert_eq!(std::fs::read_to_string(run.join("a")).unwrap(), "new a");
        assert_eq!(std::fs::read_to_string(run.join("sub/b")).unwrap(), "new b");
        assert!(!run.join(COMMITTED).exists() && !run.join(STAGING).exists());

        // Killed before the commit point: the files before it stay.
        let mut c = Commit::begin(run).unwrap();
        c.write(&run.join("a"), b"newer a").unwrap();
        drop(c);
        recover(run).unwrap();
        assert_eq!(std::fs::read_to_string(run.join("a")).unwrap(), "new a");
        assert!(!run.join(STAGING).exists());

        // Killed after it, one file moved: the rest are moved by the next run.
        let mut c = Commit::begin(run).unwrap();
        c.write(&run.join("a"), b"newest a").unwrap();
        c.write(&run.join("sub/b"), b"newest b").unwrap();
        let list = serde_json::to_vec(&c.files).unwrap();
        std::fs::write(c.staging.join(LIST), list).unwrap();
        std::fs::rename(&c.staging, run.join(COMMITTED)).unwrap();
        std::fs::rename(run.join(COMMITTED).join("0-a"), run.join("a")).unwrap();
        recover(run).unwrap();
        assert_eq!(std::fs::read_to_string(run.join("a")).unwrap(), "newest a");
        assert_eq!(
            std::fs::read_to_string(run.join("sub/b")).unwrap(),
            "newest b"
        );
        assert!(!run.join(COMMITTED).exists());
    }
}
