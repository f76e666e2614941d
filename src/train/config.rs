//! What a run trains, on what, and how (`TrainConfig`, recorded in config.json): the data, the
//! objective, the model, the schedule.

use super::spec::ModelSpec;
use crate::Result;
use crate::loader::{Images, InputSpec};
use crate::pairs::{Pool, Task};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Where the training images come from (recorded in config.json).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataSpec {
    /// A shard folder, or a panorama manifest.
    pub path: PathBuf,
    /// For a panorama manifest: make the plan's variants on the fly (plan name or file).
    pub plan: Option<String>,
    /// The plan's seed.
    pub plan_seed: u64,
}

impl DataSpec {
    /// Opens the images and their pool.
    ///
    /// # Errors
    /// A missing or malformed source.
    pub fn open(&self) -> Result<(Images, Pool)> {
        match &self.plan {
            Some(plan) => Images::open(
                &self.path,
                Some(crate::plan::Plan::resolve(plan)?),
                self.plan_seed,
            ),
            None => Images::open(&self.path, None, self.plan_seed),
        }
    }
}

/// What a run trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Objective {
    /// A Siamese branch on labelled pairs (contrastive loss): the paper's network.
    #[default]
    Siamese,
    /// One network classifying the room of each image (cross-entropy): the paper's single-CNN baseline,
    /// whose penultimate layer serves as a descriptor.
    Classify,
}

impl Objective {
    /// The loss it trains with, as a chart names it.
    pub fn loss_name(self) -> &'static str {
        match self {
            Objective::Siamese => "Contrastive",
            Objective::Classify => "Cross-entropy",
        }
    }
}

/// Everything a run depends on (config.json): rebuilds the model and replays the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// The format tag, [`crate::formats::TRAIN`].
    pub format: String,
    /// The network.
    pub model: ModelSpec,
    /// The images.
    pub data: DataSpec,
    /// Room or pose labels.
    pub task: Task,
    /// Share of same-room pairs.
    pub same: f64,
    /// K_b for the pose task (m).
    pub k_b: f64,
    /// Where K_b came from (`--kb`, a sets.json …); absent in older configs.
    #[serde(default)]
    pub k_b_origin: String,
    /// Pairs per epoch.
    pub pairs_per_epoch: usize,
    /// Epochs to train in all.
    pub epochs: usize,
    /// Pairs per step.
    pub batch: usize,
    /// SGD learning rate (at the first step).
    pub lr: f64,
    /// How the learning rate moves over the run; absent in older configs: constant.
    #[serde(default)]
    pub lr_schedule: super::schedule::LrSchedule,
    /// SGD momentum (dampening 0, as PyTorch's SGD).
    pub momentum: f64,
    /// The contrastive loss's margin α.
    pub margin: f64,
    /// Seed of the weights and the pairs.
    pub seed: u64,
    /// ImageNet normalisation of the inputs (for pretrained weights).
    pub imagenet: bool,
    /// Pretrained feature weights loaded at the start (a .pth or .safetensors file).
    pub pretrained: Option<PathBuf>,
    /// The run whose extractor and head (all but the last layer) started this one (`--init`); absent in
    /// older configs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init: Option<PathBuf>,
    /// The backend that trained it.
    pub backend: String,
    /// Siamese (pairs) or classify (rooms); absent in older configs: siamese.
    #[serde(default)]
    pub objective: Objective,
    /// For classify: the class of each output, in order: a room, or with `place_cell` a place
    /// (`ROOM@I,J`, see [`TrainConfig::class_room`]).
    #[serde(default)]
    pub rooms: Vec<String>,
    /// For classify: the side in metres of the squares that cut each room into places, one output per
    /// place (`--place-cell`); absent: one output per room.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub place_cell: Option<f64>,
    /// Leave out samples that cannot be loaded (a damaged shard), listing them in `skipped.csv`, instead
    /// of stopping; absent in older configs: false.
    #[serde(default)]
    pub skip_bad_samples: bool,
    /// How many of the latest epochs' checkpoints are kept besides the initial weights' (epoch 0);
    /// None: every epoch's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub keep_checkpoints: Option<usize>,
}

impl TrainConfig {
    /// The room of output `class` of a classifier: the class itself, or a place's room (`ROOM@I,J`).
    pub fn class_room(&self, class: usize) -> &str {
        let name = &self.rooms[class];
        match self.place_cell {
            Some(_) => name
                .rsplit_once('@')
                .map_or(name.as_str(), |(room, _)| room),
            None => name,
        }
    }

    /// The loader's input spec.
    pub fn input(&self) -> InputSpec {
        InputSpec {
            h: self.model.input[0],
            w: self.model.input[1],
            imagenet: self.imagenet,
            skip_bad: self.skip_bad_samples,
        }
    }
}
