//! Evaluating a trained run: a Siamese branch's room discrimination on a pair list (`eval.json`), or a
//! room classifier's accuracy per test set, lighting condition and room against the majority-room share
//! (`classify-eval.json`). Both return typed reports that the command prints and the demo reads.

use crate::loader::Images;
use crate::localize::places::PlaceSet;
use crate::manifest::Table;
use crate::progress::Progress;
use crate::train::arch::Arch;
use crate::train::backend::Compute;
use crate::train::config::TrainConfig;
use crate::train::eval::{self, Layer, RoomEval, descriptors_of};
use crate::train::rundir::RunDir;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// `RUNDIR/eval.json` (`schemas/eval.schema.json`): a Siamese run's room discrimination on a pair list.
/// Fields in name order, as eval.json has always listed them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairEval {
    /// The network's extractor.
    pub arch: Arch,
    /// The pairs' images (a panorama manifest or a shard folder).
    pub data: PathBuf,
    /// Head layer sizes.
    pub head: Vec<usize>,
    /// Input size, height and width.
    pub input: [usize; 2],
    /// The run folder.
    pub model: PathBuf,
    /// The pair list.
    pub pairs: PathBuf,
    /// The accuracies.
    pub result: RoomEval,
}

impl PairEval {
    /// Reads an `eval.json`.
    ///
    /// # Errors
    /// An unreadable file, or not this layout.
    pub fn read(path: &Path) -> Result<PairEval> {
        crate::files::read_json(path)
    }
}

/// Room discrimination of `rundir`'s branch on the pair list `pairs` (columns a_key, b_key, a_room,
/// b_room) over the images of `data`, "same room" below `threshold`, the network on `device`; writes
/// `RUNDIR/eval.json`.
///
/// # Errors
/// A run without weights, an unreadable pair list or image, a pair list without pairs.
pub fn evaluate_pairs(
    rundir: &RunDir,
    pairs: &Path,
    data: &Path,
    threshold: f64,
    device: Compute,
    progress: &dyn Progress,
) -> Result<PairEval> {
    let (config, model) = rundir.load_trained(device)?;
    let images = if data.is_dir() {
        Images::shards(data)?.0
    } else {
        Images::panoramas(data)?.0
    };
    let table = Table::read(pairs, &["a_key", "b_key", "a_room", "b_room"])?;
    if table.is_empty() {
        return Err(Error::invalid(format!(
            "{}: no pairs to evaluate",
            pairs.display()
        )));
    }
    // Each image is described once, however many pairs it is in.
    let mut keys: Vec<String> = Vec::new();
    let mut slot: HashMap<String, usize> = HashMap::new();
    let mut rows = Vec::with_capacity(table.len());
    for r in 0..table.len() {
        let mut id = |k: &str| {
            *slot.entry(k.to_string()).or_insert_with(|| {
                keys.push(k.to_string());
                keys.len() - 1
            })
        };
        let (a, b) = (id(table.text(r, "a_key")), id(table.text(r, "b_key")));
        rows.push((a, b, table.text(r, "a_room") == table.text(r, "b_room")));
    }
    progress.start("descriptors", keys.len() as u64);
    let desc = eval::descriptors(&model, &images, &keys, config.input(), 32, progress)?;
    progress.finish();
    let d: Vec<f64> = rows
        .iter()
        .map(|&(a, b, _)| eval::distance(&desc[a], &desc[b]))
        .collect();
    let same: Vec<bool> = rows.iter().map(|r| r.2).collect();
    let report = PairEval {
        arch: config.model.arch,
        data: data.to_path_buf(),
        head: config.model.head.clone(),
        input: config.model.input,
        model: rundir.dir.clone(),
        pairs: pairs.to_path_buf(),
        result: eval::room_eval(&d, &same, threshold),
    };
    crate::files::write_json(&rundir.dir.join("eval.json"), &report)?;
    Ok(report)
}

/// Right answers out of images.
#[derive(Debug, Default, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Count {
    /// Images classified.
    pub images: usize,
    /// Of them, classified into their room.
    pub right: usize,
    /// right / images.
    pub accuracy: f64,
}

impl Count {
    fn add(&mut self, right: bool) {
        self.images += 1;
        self.right += usize::from(right);
        self.accuracy = self.right as f64 / self.images as f64;
    }
}

/// One test set's accuracy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetAccuracy {
    /// The set's name.
    pub name: String,
    /// Its manifest.
    pub path: PathBuf,
    /// All its images.
    pub all: Count,
    /// Per lighting condition.
    pub conditions: BTreeMap<String, Count>,
}

/// `RUNDIR/classify-eval.json` (`schemas/classify-eval.schema.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassifyEval {
    /// [`crate::formats::CLASSIFY_EVAL`].
    pub format: String,
    /// The run folder.
    pub model: PathBuf,
    /// The extractor's name.
    pub arch: String,
    /// The classes, in output order: rooms, or places (`ROOM@I,J`) of a place classifier (an image is
    /// right when its class's room is its room).
    pub rooms: Vec<String>,
    /// Per test set.
    pub sets: Vec<SetAccuracy>,
    /// Per lighting condition, over every set.
    pub conditions: BTreeMap<String, Count>,
    /// Per room, over every set.
    pub per_room: BTreeMap<String, Count>,
    /// Every image.
    pub overall: Count,
    /// The most frequent room of the images.
    pub majority_room: String,
    /// Its share: what always answering it would score.
    pub majority_share: f64,
}

/// The rooms a classifier knows, each once, in output order.
fn known_rooms(config: &TrainConfig) -> Vec<&str> {
    let mut rooms: Vec<&str> = Vec::new();
    for k in 0..config.rooms.len() {
        let room = config.class_room(k);
        if !rooms.contains(&room) {
            rooms.push(room);
        }
    }
    rooms
}

/// Classifies every image of the panorama manifests `data` with `rundir`'s room classifier on `device`;
/// writes `RUNDIR/classify-eval.json`.
///
/// # Errors
/// A bad or empty manifest, a room the classifier does not know, an image that cannot be loaded.
pub fn evaluate_classifier(
    rundir: &RunDir,
    data: &[PathBuf],
    device: Compute,
    progress: &dyn Progress,
) -> Result<ClassifyEval> {
    let (config, model) = rundir.load_trained(device)?;
    let mut sets = Vec::new();
    let mut conditions: BTreeMap<String, Count> = BTreeMap::new();
    let mut per_room: BTreeMap<String, Count> = BTreeMap::new();
    let mut overall = Count::default();
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    for path in data {
        let set = PlaceSet::read(path, None)?;
        if set.is_empty() {
            return Err(Error::invalid(format!(
                "{} has no images to classify",
                path.display()
            )));
        }
        let unknown: Vec<&str> = set
            .room_counts()
            .into_keys()
            .filter(|r| !(0..config.rooms.len()).any(|k| config.class_room(k) == *r))
            .collect();
        if !unknown.is_empty() {
            return Err(Error::invalid(format!(
                "{} has rooms the classifier was not trained on: {} (it knows {})",
                path.display(),
                unknown.join(", "),
                known_rooms(&config).join(", ")
            )));
        }
        progress.start(&set.name, set.len() as u64);
        let scores = descriptors_of(
            &model,
            set.len(),
            |i| set.load(i),
            config.input(),
            32,
            Layer::Output,
            progress,
        )?;
        progress.finish();
        let mut result = SetAccuracy {
            name: set.name.clone(),
            path: path.clone(),
            all: Count::default(),
            conditions: BTreeMap::new(),
        };
        for (place, s) in set.places.iter().zip(&scores) {
            let best = (0..s.len())
                .max_by(|&a, &b| s[a].total_cmp(&s[b]).then(b.cmp(&a)))
                .expect("one score per room");
            let right = config.class_room(best) == place.room;
            result.all.add(right);
            result
                .conditions
                .entry(place.condition.clone())
                .or_default()
                .add(right);
            conditions
                .entry(place.condition.clone())
                .or_default()
                .add(right);
            per_room.entry(place.room.clone()).or_default().add(right);
            overall.add(right);
            *seen.entry(place.room.clone()).or_insert(0) += 1;
        }
        sets.push(result);
    }
    let (majority_room, majority) = seen
        .iter()
        .max_by_key(|(_, n)| **n)
        .map(|(r, n)| (r.clone(), *n))
        .unwrap_or_default();
    let report = ClassifyEval {
        format: crate::formats::CLASSIFY_EVAL.into(),
        model: rundir.dir.clone(),
        arch: config.model.arch.name().to_string(),
        rooms: config.rooms.clone(),
        sets,
        conditions,
        per_room,
        overall,
        majority_room,
        majority_share: majority as f64 / overall.images.max(1) as f64,
    };
    crate::files::write_json(&rundir.dir.join("classify-eval.json"), &report)?;
    Ok(report)
}
