//! A run folder's files — config.json, state.json, model and optimizer weights, checkpoints,
//! metrics.csv, skipped.csv, loss.png — and where a run stands.

use super::backend::Compute;
use super::config::TrainConfig;
use super::model::Branch;
use super::weights::load_model_into;
use crate::{Error, Result};
use burn::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Where a run stands (state.json): epochs finished, and steps into the next one.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RunState {
    /// Epochs finished.
    pub epochs_done: usize,
    /// Steps of the next epoch already taken (after a Ctrl-C).
    pub steps_done: usize,
    /// What those steps measured, so that the epoch's metrics row covers the whole epoch when it is
    /// resumed (absent when no step of the next epoch is taken).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub partial: Option<PartialEpoch>,
}

/// The sums of an epoch's steps taken so far.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartialEpoch {
    /// The sum of the trained steps' losses.
    pub loss_sum: f64,
    /// Steps trained (a step whose every sample was damaged is taken, not trained).
    pub trained: usize,
    /// Pairs trained.
    pub pairs: usize,
    /// Seconds spent.
    pub seconds: f64,
    /// Seconds the trainer waited for data.
    pub waited: f64,
    /// Seconds the loader waited for the trainer.
    pub idle: f64,
}

/// The files of a run folder.
pub struct RunDir {
    /// The folder.
    pub dir: PathBuf,
}

impl RunDir {
    /// config.json.
    pub fn config(&self) -> PathBuf {
        self.dir.join("config.json")
    }
    /// state.json.
    pub fn state(&self) -> PathBuf {
        self.dir.join("state.json")
    }
    /// The newest weights (the model descriptors come from).
    pub fn model(&self) -> PathBuf {
        self.dir.join("model.bpk")
    }
    /// The newest optimizer state.
    pub fn optim(&self) -> PathBuf {
        self.dir.join("optim.bpk")
    }
    /// The weights after epoch `e`.
    pub fn checkpoint(&self, e: usize) -> PathBuf {
        self.dir
            .join("checkpoints")
            .join(format!("epoch-{e:03}.bpk"))
    }
    /// metrics.csv.
    pub fn metrics(&self) -> PathBuf {
        self.dir.join("metrics.csv")
    }
    /// skipped.csv: the samples `--skip-bad-samples` left out (`schemas/skipped.schema.json`).
    pub fn skipped(&self) -> PathBuf {
        self.dir.join("skipped.csv")
    }
    /// loss.png.
    pub fn loss_plot(&self) -> PathBuf {
        self.dir.join("loss.png")
    }

    /// Reads config.json.
    ///
    /// # Errors
    /// A missing or malformed file.
    pub fn read_config(&self) -> Result<TrainConfig> {
        let path = self.config();
        let config: TrainConfig = crate::files::read_json(&path)?;
        crate::formats::check_readable(
            &path,
            &config.format,
            crate::formats::TRAIN,
            crate::formats::TRAIN_OLDER,
        )?;
        Ok(config)
    }

    /// The run's model with its newest weights, ready for inference on `compute`, and its config.
    ///
    /// # Errors
    /// A missing or malformed config, no weights yet, weights of another architecture.
    pub fn load_trained(&self, compute: Compute) -> Result<(TrainConfig, Branch)> {
        if !self.dir.is_dir() {
            return Err(Error::file_not_found(
                &self.dir,
                format!(
                    "{} is not a run folder: give the ⟨out⟩ folder of `coldforge train`",
                    self.dir.display()
                ),
            ));
        }
        let config = self.read_config()?;
        let device = super::backend::inference();
        let mut model = Branch::new(&config.model, &device)?;
        let weights = self.model();
        if !weights.exists() {
            return Err(Error::file_not_found(
                &weights,
                format!(
                    "{} has no trained weights yet ({} is missing): train first, or resume with `coldforge train --resume`",
                    self.dir.display(),
                    weights.display()
                ),
            ));
        }
        load_model_into(&mut model, &weights)?;
        let model = match compute {
            Compute::Cpu => model,
            _ => model.to_device(&compute.inference()?),
        };
        Ok((config, model))
    }

    /// Reads state.json (a fresh state when absent).
    ///
    /// # Errors
    /// A malformed file.
    pub fn read_state(&self) -> Result<RunState> {
        let path = self.state();
        if !path.exists() {
            return Ok(RunState::default());
        }
        crate::files::read_json(&path)
    }

    /// Reads metrics.csv's rows (none when absent).
    ///
    /// # Errors
    /// A malformed file.
    pub fn read_losses(&self) -> Result<Vec<(usize, f64)>> {
        let path = self.metrics();
        if !path.exists() {
            return Ok(Vec::new());
        }
        let table = crate::manifest::Table::read(&path, &["epoch", "loss"])?;
        (0..table.len())
            .map(|r| {
                Ok((
                    table.parse(r, "epoch", "an epoch number", |t| t.parse().ok())?,
                    table.parse(r, "loss", "a number", |t| t.parse().ok())?,
                ))
            })
            .collect()
    }
}
