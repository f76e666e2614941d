//! The format tags: each file coldforge writes for a program to read back names its format and version
//! in a `format` field (a cache file on its first line). Readers check the tag, so a folder written by
//! another format version is refused with a clear error instead of being misread. docs/formats.md lists
//! them.

use crate::{Error, Result};
use std::path::Path;

/// A shard folder's `index.json` and `materialize.json`.
pub const SHARDS: &str = "coldforge-shards/1";
/// A training run's `config.json`.
pub const TRAIN: &str = "coldforge-train/1";
/// `localize.json`.
pub const LOCALIZE: &str = "coldforge-localize/1";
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
        let e = check(Path::new("a/index.json"), "coldforge-shards/2", SHARDS)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("a/index.json: "), "{e}");
        assert!(
            e.contains(
                "format `coldforge-shards/2`, but this coldforge reads `coldforge-shards/1`"
            ),
            "{e}"
        );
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
