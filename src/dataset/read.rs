//! Reading a shard folder: `index.json` (checked on read: its format tag, and that it agrees with
//! itself) and `materialize.json`. One sample is read by key through the key table ([`super::keys`]).

use super::{Config, FORMAT, Index};
use crate::formats::SHARDS_OLDER;
use crate::{Error, Result};
use std::path::Path;

/// Reads `index.json`.
///
/// # Errors
/// A missing or malformed index (naming the field).
pub fn read_index(dir: &Path) -> Result<Index> {
    let path = dir.join("index.json");
    let text = std::fs::read_to_string(&path).map_err(|e| {
        let missing = e.kind() == std::io::ErrorKind::NotFound;
        let error = Error::io(&path, e);
        if missing {
            error.context(format!(
                "{} is not a finished shard folder (`coldforge materialize` writes index.json last; after workers, `coldforge materialize --merge --out {}`)",
                dir.display(),
                dir.display()
            ))
        } else {
            error
        }
    })?;
    parse_index(&text, &path)
}

/// Parses index text, naming `path` in its errors, and checks that it holds together
/// ([`Index::check`]), so that readers can trust its shard numbers.
///
/// # Errors
/// Bad JSON or fields (with line), or an index that contradicts itself.
pub fn parse_index(text: &str, path: &Path) -> Result<Index> {
    let index: Index = serde_json::from_str(text).map_err(|e| {
        // Before the key table, index.json listed every sample itself, in a top-level `samples`: that
        // layout is told by its structure (the JSON parses and has the field), not by the error's text.
        let older = serde_json::from_str::<serde_json::Value>(text)
            .is_ok_and(|v| v.get("samples").is_some_and(|s| s.is_array() || s.is_object()));
        if older {
            Error::unsupported(
                Some(path),
                format!(
                    "not a shard index: {e}; it was written by an older coldforge (every key in index.json): rebuild the index with `coldforge materialize --merge --out {}`",
                    path.parent().unwrap_or(Path::new(".")).display()
                ),
            )
        } else {
            Error::format(path, Some(e.line() as u64), format!("not a shard index: {e}"))
        }
    })?;
    crate::formats::check_readable(path, &index.config.format, FORMAT, SHARDS_OLDER)?;
    index.check().map_err(|m| {
        Error::damaged(
            path,
            format!("{m}; the index is damaged: rebuild it with `coldforge materialize --merge`"),
        )
    })?;
    Ok(index)
}

impl Index {
    /// Checks that the index agrees with itself: its totals against its config and its shard list, its
    /// shard list against its config (count and names).
    ///
    /// # Errors
    /// The first contradiction, naming the shard or key.
    pub fn check(&self) -> std::result::Result<(), crate::error::Reason> {
        if self.config.shard_size == 0 {
            return Err("config.shard_size is 0".into());
        }
        if self.total != self.config.total() {
            return Err(format!(
                "`total` is {}, but its config makes {} samples",
                self.total,
                self.config.total()
            )
            .into());
        }
        if self.shards.len() != self.config.shards() {
            return Err(format!(
                "it lists {} shards, but its config makes {}",
                self.shards.len(),
                self.config.shards()
            )
            .into());
        }
        for (s, info) in self.shards.iter().enumerate() {
            if info.name != self.config.shard_name(s) {
                return Err(format!(
                    "shard #{s} is named {}, expected {}",
                    info.name,
                    self.config.shard_name(s)
                )
                .into());
            }
        }
        let listed: usize = self.shards.iter().map(|i| i.samples).sum();
        if listed != self.total {
            return Err(format!(
                "its shards hold {listed} samples in all, but `total` is {}",
                self.total
            )
            .into());
        }
        Ok(())
    }
}

/// Reads `materialize.json` (for `--merge`).
///
/// # Errors
/// A missing or malformed file.
pub fn read_config(dir: &Path) -> Result<Config> {
    let path = dir.join("materialize.json");
    let config: Config = crate::files::read_json(&path)?;
    crate::formats::check_readable(&path, &config.format, FORMAT, SHARDS_OLDER)?;
    Ok(config)
}
