//! What turns a panorama into a descriptor: a trained Siamese branch, or one of the paper's baselines
//! (HOG, gist). A model's descriptors of a set are cached in its run folder (`descriptors/`), keyed by a
//! SHA-256 of everything they depend on — the weights, the run's config, the device when it is a GPU, and
//! every image's key and bytes — so a cache entry can never be stale.

use super::gist::Gist;
use super::places::PlaceSet;
use crate::progress::Progress;
use crate::train::backend::Compute;
use crate::train::config::{Objective, TrainConfig};
use crate::train::eval::Layer;
use crate::train::model::Branch;
use crate::train::rundir::RunDir;
use crate::{Error, Result};
use rayon::prelude::*;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// The first line of a descriptor cache file ([`crate::formats::DESCRIPTORS`]); then `n dim`, then
/// n × dim little-endian f32.
const CACHE_FORMAT: &str = crate::formats::DESCRIPTORS;

/// A way of describing panoramas.
pub enum Method {
    /// A trained Siamese branch.
    Model {
        /// Its name in tables (the run folder's name).
        name: String,
        /// The run folder.
        run: RunDir,
        /// The run's config.
        config: Box<TrainConfig>,
        /// The branch with its newest weights.
        branch: Box<Branch>,
        /// Where the branch runs.
        device: Compute,
    },
    /// HOG over the grey panorama (see `hog`).
    Hog,
    /// Gist (see `gist`).
    Gist(Box<Gist>),
}

/// Where a set's descriptors came from.
#[derive(Debug, Clone, PartialEq)]
pub enum Origin {
    /// Computed now (and, for a model, written to this cache file).
    Computed(Option<PathBuf>),
    /// Read from this cache file.
    Cached(PathBuf),
}

impl Method {
    /// The model of a run folder, run on `device`.
    ///
    /// # Errors
    /// Not a run folder, no weights, a device this build or machine does not have.
    pub fn model(dir: &Path, device: Compute) -> Result<Method> {
        let run = RunDir {
            dir: dir.to_path_buf(),
        };
        let (config, branch) = run.load_trained(device)?;
        if config.objective == Objective::Classify && config.model.head.len() < 2 {
            return Err(Error::invalid(format!(
                "{}: a room classifier with a one-layer head has no inner layer to describe with",
                dir.display()
            )));
        }
        let name = dir.file_name().map_or_else(
            || dir.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        Ok(Method::Model {
            name,
            run,
            config: Box::new(config),
            branch: Box::new(branch),
            device,
        })
    }

    /// A baseline by name: `hog` or `gist`.
    ///
    /// # Errors
    /// Another name.
    pub fn baseline(name: &str) -> Result<Method> {
        match name {
            "hog" => Ok(Method::Hog),
            "gist" => Ok(Method::Gist(Box::default())),
            other => Err(Error::invalid(format!(
                "unknown descriptor `{other}`: the baselines are hog and gist (a trained model: ⟨model⟩ RUNDIR)"
            ))),
        }
    }

    /// Its name in tables and files.
    pub fn name(&self) -> &str {
        match self {
            Method::Model { name, .. } => name,
            Method::Hog => "hog",
            Method::Gist(_) => "gist",
        }
    }

    /// Whether this is a classifier (of rooms or places) described by its penultimate layer
    /// (`--descriptor cnn`).
    pub fn is_classifier(&self) -> bool {
        matches!(self, Method::Model { config, .. } if config.objective == Objective::Classify)
    }

    /// A one-line description (architecture, head, input size; or the baseline's parameters).
    pub fn describe_self(&self) -> String {
        match self {
            Method::Model { config, run, .. } => {
                let head: Vec<String> = config.model.head.iter().map(usize::to_string).collect();
                let kind = match (config.objective, config.place_cell) {
                    (Objective::Siamese, _) => "Siamese".to_string(),
                    (Objective::Classify, None) => format!(
                        "room classifier of {} rooms, described by its head's penultimate layer,",
                        config.rooms.len()
                    ),
                    (Objective::Classify, Some(m)) => format!(
                        "place classifier of {} places ({m} m squares of each room), described by its head's penultimate layer,",
                        config.rooms.len()
                    ),
                };
                format!(
                    "{kind} {}, head {}, input {}×{} ({})",
                    config.model.arch.name(),
                    head.join("-"),
                    config.model.input[0],
                    config.model.input[1],
                    run.dir.display()
                )
            }
            Method::Hog => format!(
                "HOG (9 bins, 8-px cells, 2×2 blocks, on {}×{} grey)",
                super::hog::SIZE.0,
                super::hog::SIZE.1
            ),
            Method::Gist(_) => format!(
                "gist (Gabor {} scales × {} orientations, {}×{} grid, on {}×{} grey)",
                super::gist::SCALES,
                super::gist::ORIENTATIONS,
                super::gist::GRID,
                super::gist::GRID,
                super::gist::SIZE.0,
                super::gist::SIZE.1
            ),
        }
    }

    /// The descriptors of every image of `set`, in order, computed now.
    ///
    /// # Errors
    /// An image that cannot be loaded.
    pub fn describe(&self, set: &PlaceSet, progress: &dyn Progress) -> Result<Vec<Vec<f32>>> {
        match self {
            Method::Model { config, branch, .. } => crate::train::eval::descriptors_of(
                branch,
                set.len(),
                |i| set.load(i),
                config.input(),
                32,
                match config.objective {
                    Objective::Siamese => Layer::Output,
                    Objective::Classify => Layer::Penultimate,
                },
                progress,
            ),
            Method::Hog => (0..set.len())
                .into_par_iter()
                .map(|i| {
                    let d = super::hog::describe(&set.load(i)?);
                    progress.advance(1);
                    d
                })
                .collect(),
            Method::Gist(g) => (0..set.len())
                .into_par_iter()
                .map(|i| {
                    let d = g.describe(&set.load(i)?);
                    progress.advance(1);
                    Ok(d)
                })
                .collect(),
        }
    }

    /// The descriptors of `set`: from the run folder's cache when it has them, else computed (and cached,
    /// for a model).
    ///
    /// # Errors
    /// An image that cannot be loaded; a cache that cannot be written.
    pub fn describe_cached(
        &self,
        set: &PlaceSet,
        progress: &dyn Progress,
    ) -> Result<(Vec<Vec<f32>>, Origin)> {
        progress.start(&format!("{} {}", self.name(), set.name), set.len() as u64);
        let described = self.describe_cached_quietly(set, progress);
        progress.finish();
        described
    }

    fn describe_cached_quietly(
        &self,
        set: &PlaceSet,
        progress: &dyn Progress,
    ) -> Result<(Vec<Vec<f32>>, Origin)> {
        let Method::Model { run, .. } = self else {
            return Ok((self.describe(set, progress)?, Origin::Computed(None)));
        };
        let key = self.fingerprint(set)?;
        let path = run
            .dir
            .join("descriptors")
            .join(format!("{}-{}.f32", set.name, &key[..16]));
        if let Some(d) = read_cache(&path, set.len()) {
            return Ok((d, Origin::Cached(path)));
        }
        let d = self.describe(set, progress)?;
        write_cache(&path, &d)?;
        Ok((d, Origin::Computed(Some(path))))
    }

    /// SHA-256 (hex) of what a model's descriptors of `set` depend on.
    fn fingerprint(&self, set: &PlaceSet) -> Result<String> {
        let mut h = Sha256::new();
        h.update(CACHE_FORMAT);
        if let Method::Model { run, device, .. } = self {
            for file in [run.model(), run.config()] {
                h.update(std::fs::read(&file).map_err(|e| Error::io(&file, e))?);
            }
            // A GPU's descriptors differ from the CPU's in the last bits: each device has its own entries,
            // so a CPU run never reads a GPU's (the CPU's keys are those of earlier versions).
            if *device != Compute::Cpu {
                h.update(device.backend());
            }
        }
        h.update(set.unwrapping_fingerprint());
        for (i, p) in set.places.iter().enumerate() {
            let file = set.file(i);
            let bytes = std::fs::read(file).map_err(|e| Error::io(file, e))?;
            h.update((p.key.len() as u64).to_le_bytes());
            h.update(&p.key);
            h.update((bytes.len() as u64).to_le_bytes());
            h.update(bytes);
        }
        Ok(format!("{:x}", h.finalize()))
    }
}

/// A cache file's descriptors, or None when it is absent or not whole (then they are computed again).
fn read_cache(path: &Path, n: usize) -> Option<Vec<Vec<f32>>> {
    let bytes = std::fs::read(path).ok()?;
    let text_end = bytes.iter().position(|&b| b == b'\n')?;
    let header = std::str::from_utf8(&bytes[..text_end]).ok()?;
    let mut parts = header.split(' ');
    if parts.next()? != CACHE_FORMAT {
        return None;
    }
    let count: usize = parts.next()?.parse().ok()?;
    let dim: usize = parts.next()?.parse().ok()?;
    let body = &bytes[text_end + 1..];
    if count != n || dim == 0 || body.len() != count * dim * 4 {
        return None;
    }
    let values: Vec<f32> = body
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
        .collect();
    Some(values.chunks(dim).map(<[f32]>::to_vec).collect())
}

fn write_cache(path: &Path, descriptors: &[Vec<f32>]) -> Result<()> {
    let dim = descriptors.first().map_or(0, Vec::len);
    let mut bytes = format!("{CACHE_FORMAT} {} {dim}\n", descriptors.len()).into_bytes();
    for d in descriptors {
        for v in d {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    let dir = path.parent().expect("a cache file has a folder");
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    crate::files::write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cache_files_round_trip_and_partial_files_are_ignored() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d/map-0123.f32");
        let d = vec![vec![1.5, -2.0, 0.25], vec![3.0, 4.0, f32::MIN_POSITIVE]];
        write_cache(&path, &d).unwrap();
        assert_eq!(read_cache(&path, 2), Some(d));
        assert_eq!(read_cache(&path, 3), None);
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 1]).unwrap();
        assert_eq!(read_cache(&path, 2), None);
        assert!(Method::baseline("sift").is_err());
    }
}
