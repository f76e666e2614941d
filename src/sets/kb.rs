//! The pose task's K_b (the paper's: the largest distance between two images of the building) has one
//! source: the `k_b` that `coldforge sets` writes into `sets.json`. Later stages carry it along, so that
//! `pairs` and `train` find the same value from whatever they are given: `unwrap` copies it into
//! `unwrap.json` beside `panoramas.csv`, `materialize` into `materialize.json`.

use crate::{Error, Result};
use std::path::Path;

/// A K_b and where it came from (printed, and recorded in config.json and pairs.json).
#[derive(Debug, Clone, PartialEq)]
pub struct KB {
    /// Metres.
    pub metres: f64,
    /// Where it came from, e.g. `from sets/sets.json`.
    pub origin: String,
}

/// The building's K_b recorded beside the manifest file `data`: the `k_b` of a `sets.json` or
/// `unwrap.json` in its folder; None when none is recorded. (A shard folder's, in its
/// `materialize.json`, is read where shard folders are: `pairs::list::recorded_k_b`.)
///
/// # Errors
/// A `sets.json` or `unwrap.json` that cannot be read, or whose `k_b` is not a positive number.
pub fn recorded(data: &Path) -> Result<Option<KB>> {
    let Some(dir) = data.parent() else {
        return Ok(None);
    };
    for name in ["sets.json", "unwrap.json"] {
        let path = dir.join(name);
        if !path.is_file() {
            continue;
        }
        let v: serde_json::Value = crate::files::read_json(&path)?;
        return match &v["k_b"] {
            serde_json::Value::Null if name == "unwrap.json" => Ok(None),
            k => match k.as_f64().filter(|k| k.is_finite() && *k > 0.0) {
                Some(metres) => Ok(Some(KB {
                    metres,
                    origin: format!("from {}", path.display()),
                })),
                None => Err(Error::format(
                    &path,
                    None,
                    "`k_b` is not a positive number (expected the output of `coldforge sets` or `coldforge unwrap`); give ⟨kb⟩",
                )),
            },
        };
    }
    Ok(None)
}

/// K_b: `given` (origin "given"), else `recorded` (the building's, read by [`recorded`] or from a shard
/// folder), else `fallback` — the largest distance between two images at hand, which is the building's
/// only when they span it (the origin says so).
pub fn resolve(given: Option<f64>, recorded: Option<KB>, fallback: impl FnOnce() -> f64) -> KB {
    if let Some(metres) = given {
        return KB {
            metres,
            origin: "given".into(),
        };
    }
    if let Some(kb) = recorded {
        return kb;
    }
    KB {
        metres: fallback(),
        origin: "the largest distance between two images at hand (no sets.json, unwrap.json or materialize.json records the building's, so give the building's K_b)".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn resolve(given: Option<f64>, data: &Path, fallback: impl FnOnce() -> f64) -> Result<KB> {
        Ok(super::resolve(given, recorded(data)?, fallback))
    }

    #[test]
    fn k_b_is_found_beside_a_set_or_panorama_manifest_and_given_wins() {
        let dir = tempfile::tempdir().unwrap();
        let sets = dir.path().join("sets");
        let pano = dir.path().join("pano");
        std::fs::create_dir_all(&sets).unwrap();
        std::fs::create_dir_all(&pano).unwrap();
        std::fs::write(sets.join("sets.json"), r#"{"k_b": 18.99}"#).unwrap();
        std::fs::write(pano.join("unwrap.json"), r#"{"k_b": 17.5}"#).unwrap();
        let set = resolve(None, &sets.join("a.csv"), || 1.0).unwrap();
        assert_eq!(set.metres, 18.99);
        assert!(set.origin.contains("sets.json"), "{}", set.origin);
        assert_eq!(
            resolve(None, &pano.join("panoramas.csv"), || 1.0)
                .unwrap()
                .metres,
            17.5
        );
        assert_eq!(
            resolve(Some(3.0), &sets.join("a.csv"), || 1.0)
                .unwrap()
                .origin,
            "given"
        );
        let none = resolve(None, &dir.path().join("x.csv"), || 4.0).unwrap();
        assert_eq!(none.metres, 4.0);
        assert!(none.origin.contains("give the building's K_b"));
        std::fs::write(pano.join("unwrap.json"), r#"{"k_b": null}"#).unwrap();
        assert_eq!(
            resolve(None, &pano.join("panoramas.csv"), || 2.0)
                .unwrap()
                .metres,
            2.0
        );
        std::fs::write(sets.join("sets.json"), r#"{"k_b": "far"}"#).unwrap();
        let e = resolve(None, &sets.join("a.csv"), || 1.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("sets.json") && e.contains("`kb`"), "{e}");
    }
}
