//! The images of a map or test set: each with its key, room, position and lighting condition, and where
//! its panorama comes from — a panorama manifest (`coldforge unwrap`'s `panoramas.csv`), or a set of omni
//! frames unwrapped in memory with a calibration.

use crate::manifest::{self, Table};
use crate::omni::FrameUnwrapper;
use crate::{Error, Result};
use image::RgbImage;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// One image of a set: what localization needs to know about it.
#[derive(Debug, Clone, PartialEq)]
pub struct Place {
    /// The image's key.
    pub key: String,
    /// Its room label.
    pub room: String,
    /// Position, metres.
    pub x: f64,
    /// Position, metres.
    pub y: f64,
    /// Lighting condition (`cloudy`, `night`, `sunny`), or empty when the manifest does not say.
    pub condition: String,
}

/// A map or test set.
pub struct PlaceSet {
    /// Its name: the `set` column's value when every row has the same one (set manifests and the panorama
    /// manifests unwrapped from them), else the manifest's file stem (e.g. `test2_night`).
    pub name: String,
    /// The manifest.
    pub path: PathBuf,
    /// Its images, in manifest order.
    pub places: Vec<Place>,
    files: Vec<PathBuf>,
    unwrapping: Option<Arc<FrameUnwrapper>>,
}

impl PlaceSet {
    /// Reads a manifest with `key`, `room`, `x`, `y` and either `panorama` (a panorama manifest) or `file`
    /// (omni frames, which need `unwrapping`); `condition` is used where present.
    ///
    /// # Errors
    /// An unreadable manifest, a bad field (naming the line and column), a duplicate key, omni frames
    /// without a calibration.
    pub fn read(path: &Path, unwrapping: Option<&Arc<FrameUnwrapper>>) -> Result<PlaceSet> {
        let table = Table::read(path, &["key", "room", "x", "y"])?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let (column, unwrapping) = if table.has_column("panorama") {
            ("panorama", None)
        } else if table.has_column("file") {
            let Some(u) = unwrapping else {
                return Err(Error::invalid(format!(
                    "{} lists omni frames (a `file` column, no `panorama` column): unwrap them first \
                     (`coldforge unwrap --manifest {} --calib CALIB --out DIR`, then pass DIR/panoramas.csv) \
                     or pass ⟨calib⟩ CALIB to unwrap them in memory",
                    path.display(),
                    path.display()
                )));
            };
            ("file", Some(Arc::clone(u)))
        } else {
            return Err(Error::format(
                path,
                Some(1),
                "no `panorama` or `file` column: give a panorama manifest (from `coldforge unwrap`) or a set manifest",
            ));
        };
        let has_condition = table.has_column("condition");
        let mut places = Vec::with_capacity(table.len());
        let mut files = Vec::with_capacity(table.len());
        let mut seen: HashMap<String, u64> = HashMap::with_capacity(table.len());
        let rows = manifest::labelled_rows(&table)?;
        for (row, (key, room, x, y)) in rows.into_iter().enumerate() {
            if let Some(first) = seen.insert(key.clone(), table.line(row)) {
                return Err(Error::format(
                    path,
                    Some(table.line(row)),
                    format!(
                        "key {key} appears twice (lines {first} and {}); keys must be unique",
                        table.line(row)
                    ),
                ));
            }
            let file = table.text(row, column);
            if file.is_empty() {
                return Err(table.field_error(row, column, "an image path"));
            }
            files.push(manifest::resolve(file, dir));
            let condition = if has_condition {
                table.text(row, "condition").to_string()
            } else {
                String::new()
            };
            places.push(Place {
                key,
                room,
                x,
                y,
                condition,
            });
        }
        // A set manifest (and the panorama manifest unwrapped from it) names its set in every row.
        let set_name = (table.has_column("set") && !table.is_empty())
            .then(|| table.text(0, "set"))
            .filter(|n| !n.is_empty() && (0..table.len()).all(|r| table.text(r, "set") == *n));
        let name = match set_name {
            Some(n) => n.to_string(),
            None => path
                .file_stem()
                .map_or_else(|| "set".into(), |s| s.to_string_lossy().into_owned()),
        };
        Ok(PlaceSet {
            name,
            path: path.to_path_buf(),
            places,
            files,
            unwrapping,
        })
    }

    /// A set from places and their panorama files (for tests and library users).
    pub fn from_parts(name: &str, places: Vec<Place>, files: Vec<PathBuf>) -> PlaceSet {
        assert_eq!(places.len(), files.len(), "one file per place");
        PlaceSet {
            name: name.to_string(),
            path: PathBuf::from(name),
            places,
            files,
            unwrapping: None,
        }
    }

    /// The number of images.
    pub fn len(&self) -> usize {
        self.places.len()
    }

    /// Whether the set has no images.
    pub fn is_empty(&self) -> bool {
        self.places.is_empty()
    }

    /// The image file of place `i` (a panorama, or an omni frame that is unwrapped on loading).
    pub fn file(&self, i: usize) -> &Path {
        &self.files[i]
    }

    /// The panorama of place `i`.
    ///
    /// # Errors
    /// An unreadable or corrupt image (naming the file and key).
    pub fn load(&self, i: usize) -> Result<RgbImage> {
        let path = &self.files[i];
        let img = crate::image_io::open_rgb(path)
            .map_err(|e| Error::image(path, format!("key {}: {e}", self.places[i].key)))?;
        match &self.unwrapping {
            Some(u) => u.unwrap(&img, path),
            None => Ok(img),
        }
    }

    /// What the in-memory unwrapping depends on (the calibration as JSON), empty for panoramas.
    pub fn unwrapping_fingerprint(&self) -> Vec<u8> {
        self.unwrapping.as_ref().map_or_else(Vec::new, |u| {
            serde_json::to_vec(u.calibration()).expect("a calibration serialises")
        })
    }

    /// Images per room.
    pub fn room_counts(&self) -> BTreeMap<&str, usize> {
        let mut counts = BTreeMap::new();
        for p in &self.places {
            *counts.entry(p.room.as_str()).or_insert(0) += 1;
        }
        counts
    }
}
