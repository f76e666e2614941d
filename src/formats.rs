//! The format tags: each file coldforge writes for a program to read back names its format and version
//! in a `format` field (a cache file on its first line). A tag's version is bumped whenever its layout
//! changes (a field added, removed or changed in meaning). Readers check the tag: the current version,
//! and the older versions a reader keeps on purpose (each named here, with what its absent fields
//! mean, and tested); any other tag is refused with a clear error instead of being misread.
//! docs/formats.md lists them.

use crate::{Error, Result};
use std::path::Path;

/// A shard folder's `index.json`, `index.keys` and `materialize.json`: /2 records the unwrapping of
/// omni frames (`unwrap`).
pub const SHARDS: &str = "coldforge-shards/2";
/// Shard folders written before: read on purpose, as recording no unwrapping (`unwrap` absent: their
/// panoramas' calibration unknown). /1's first layout, every key in index.json, is refused by its
/// structure with "rebuild the index" (`dataset::read`).
pub const SHARDS_OLDER: &[&str] = &["coldforge-shards/1"];
/// A training run's `config.json`: /2 records `keep_checkpoints`, and its `state.json` may hold an
/// interrupted epoch (`partial`).
pub const TRAIN: &str = "coldforge-train/2";
/// Run folders written before: read on purpose (every checkpoint kept; no interrupted epoch;
/// older fields absent take the defaults `TrainConfig` documents), and resumed as they are.
pub const TRAIN_OLDER: &[&str] = &["coldforge-train/1"];
/// `localize.json`: /2 adds `warnings`.
pub const LOCALIZE: &str = "coldforge-localize/2";
/// Reports written before: read on purpose (no warnings).
pub const LOCALIZE_OLDER: &[&str] = &["coldforge-localize/1"];
/// `classify-eval.json`.
pub const CLASSIFY_EVAL: &str = "coldforge-classify-eval/1";
/// A synthetic building's `synth.json`.
pub const SYNTH: &str = "coldforge-synth/1";
/// `coldforge experiment`'s `experiment.json`.
pub const EXPERIMENT: &str = "coldforge-experiment/1";
/// `unwrap.json` beside a panorama manifest.
pub const UNWRAP: &str = "coldforge-unwrap/2";
/// A model's descriptor cache file (`RUNDIR/descriptors/*.f32`).
pub const DESCRIPTORS: &str = "coldforge-descriptors/1";
/// An exported model's architecture file (`MODEL.json` beside `MODEL.safetensors`).
pub const EXPORT: &str = "coldforge-export/1";

/// Checks the tag `found` in `path` against `expected`.
///
/// # Errors
/// Another tag: the file was written by another format version, or is another kind of file.
pub fn check(path: &Path, found: &str, expected: &str) -> Result<()> {
    if found == expected {
        return Ok(());
    }
    Err(Error::unsupported(
        Some(path),
        format!(
            "format `{found}`, but this coldforge reads `{expected}`: the file was written by another \
             version of coldforge, or is another kind of file; write it again with this version"
        ),
    ))
}

/// Checks the tag `found` in `path` against the current version `expected` and the older versions
/// `older` its reader keeps on purpose.
///
/// # Errors
/// Another tag, as [`check`].
pub fn check_readable(path: &Path, found: &str, expected: &str, older: &[&str]) -> Result<()> {
    if older.contains(&found) {
        return Ok(());
    }
    check(path, found, expected)
}

/// Reads a number that may be written as `null` (serde_json writes NaN, e.g. the mean of no queries, as
/// `null`) back as NaN.
///
/// # Errors
/// Neither a number nor null.
pub fn number_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<f64, D::Error> {
    use serde::Deserialize;
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn another_version_is_refused_naming_both_tags_and_the_file() {
        assert!(check(Path::new("a/index.json"), SHARDS, SHARDS).is_ok());
        let e = check(Path::new("a/index.json"), "coldforge-shards/3", SHARDS)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("a/index.json: "), "{e}");
        assert!(
            e.contains(
                "format `coldforge-shards/3`, but this coldforge reads `coldforge-shards/2`"
            ),
            "{e}"
        );
    }

    #[test]
    fn an_older_version_is_read_only_where_its_reader_keeps_it() {
        let p = Path::new("a/index.json");
        assert!(check_readable(p, "coldforge-shards/1", SHARDS, SHARDS_OLDER).is_ok());
        assert!(check_readable(p, "coldforge-shards/1", SHARDS, &[]).is_err());
        assert!(check_readable(p, "coldforge-train/1", TRAIN, TRAIN_OLDER).is_ok());
        assert!(check_readable(p, "coldforge-localize/1", LOCALIZE, LOCALIZE_OLDER).is_ok());
        assert!(check_readable(p, "coldforge-shards/0", SHARDS, SHARDS_OLDER).is_err());
    }

    #[test]
    fn null_reads_back_as_nan() {
        #[derive(serde::Deserialize)]
        struct S {
            #[serde(deserialize_with = "number_or_nan")]
            v: f64,
        }
        let s: S = serde_json::from_str(r#"{"v": null}"#).unwrap();
        assert!(s.v.is_nan());
        let s: S = serde_json::from_str(r#"{"v": 1.5}"#).unwrap();
        assert_eq!(s.v, 1.5);
    }
}
