//! Reading a shard folder: `index.json` (checked on read: its format tag, and that it agrees with
//! itself), one sample by key, `materialize.json`.

use super::{Config, FORMAT, Index};
use crate::shard;
use crate::{Error, Result};
use std::path::Path;

/// Reads `index.json`.
///
/// # Errors
/// A missing or malformed index (naming the field).
pub fn read_index(dir: &Path) -> Result<Index> {
    let path = dir.join("index.json");
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    parse_index(&text, &path)
}

/// Parses index text, naming `path` in its errors, and checks that it holds together
/// ([`Index::check`]), so that readers can trust its shard numbers.
///
/// # Errors
/// Bad JSON or fields (with line), or an index that contradicts itself.
pub fn parse_index(text: &str, path: &Path) -> Result<Index> {
    let index: Index = serde_json::from_str(text).map_err(|e| {
        Error::format(
            path,
            Some(e.line() as u64),
            format!("not a shard index: {e}"),
        )
    })?;
    crate::formats::check(path, &index.config.format, FORMAT)?;
    index.check().map_err(|m| {
        Error::format(
            path,
            None,
            format!("{m}; the index is damaged: rebuild it with `coldforge materialize --merge`"),
        )
    })?;
    Ok(index)
}

impl Index {
    /// Reads sample `key` of the shard folder `dir` (one seek, one frame): its image bytes and metadata,
    /// checked to be the member the index promises.
    ///
    /// # Errors
    /// A key the index lacks; a missing, truncated or damaged shard, or an index that does not match it
    /// (naming the shard and key).
    pub fn read(&self, dir: &Path, key: &str) -> Result<(Vec<u8>, Vec<u8>)> {
        let &(s, offset, length) = self.samples.get(key).ok_or_else(|| {
            Error::invalid(format!(
                "{}: no sample with key `{key}` in index.json ({} samples)",
                dir.display(),
                self.total
            ))
        })?;
        // `check` (run on every index read) made sure the shard number is in range.
        let path = dir.join(&self.shards[s].name);
        let fail = |m: String| {
            Error::image(
                &path,
                format!(
                    "sample {key}: {m} (`coldforge verify {}` lists every damaged sample)",
                    dir.display()
                ),
            )
        };
        let sample =
            shard::read_sample(&path, self.config.container, offset, length).map_err(fail)?;
        let want = format!("{key}.{}", self.config.codec.ext());
        if sample.image_name != want {
            return Err(fail(format!(
                "the index points at member {}, not {want}: index and shard do not match",
                sample.image_name
            )));
        }
        Ok((sample.image, sample.json))
    }

    /// Checks that the index agrees with itself: its totals, its shard list against its config (count
    /// and names), and every sample's shard number and span within its shard's recorded size.
    ///
    /// # Errors
    /// The first contradiction, naming the shard or key.
    pub fn check(&self) -> std::result::Result<(), String> {
        if self.config.shard_size == 0 {
            return Err("config.shard_size is 0".into());
        }
        if self.total != self.samples.len() {
            return Err(format!(
                "`total` is {}, but `samples` lists {}",
                self.total,
                self.samples.len()
            ));
        }
        if self.shards.len() != self.config.shards() {
            return Err(format!(
                "it lists {} shards, but its config makes {}",
                self.shards.len(),
                self.config.shards()
            ));
        }
        for (s, info) in self.shards.iter().enumerate() {
            if info.name != self.config.shard_name(s) {
                return Err(format!(
                    "shard #{s} is named {}, expected {}",
                    info.name,
                    self.config.shard_name(s)
                ));
            }
        }
        let listed: usize = self.shards.iter().map(|i| i.samples).sum();
        if listed != self.total {
            return Err(format!(
                "its shards hold {listed} samples in all, but `total` is {}",
                self.total
            ));
        }
        for (key, &(s, offset, length)) in &self.samples {
            let Some(info) = self.shards.get(s) else {
                return Err(format!(
                    "sample {key} is in shard #{s}, but there are {} shards",
                    self.shards.len()
                ));
            };
            if length == 0
                || offset
                    .checked_add(length)
                    .is_none_or(|end| end > info.bytes)
            {
                return Err(format!(
                    "sample {key} spans bytes {offset}+{length}, outside {} ({} bytes)",
                    info.name, info.bytes
                ));
            }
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
    crate::formats::check(&path, &config.format, FORMAT)?;
    Ok(config)
}
