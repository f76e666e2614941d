//! A training run: the step (forward both images, contrastive loss, backward, SGD with momentum), the
//! epoch loop over the pair sampler with the loader ahead of it, and the run folder — config.json,
//! metrics.csv, checkpoints, state.json (for --resume and Ctrl-C), loss.png.

use super::backend::Compute;
use super::commit::Commit;
use super::data::{Batch, Images, InputSpec, Loader};
use super::loss::contrastive;
use super::model::Branch;
use super::spec::ModelSpec;
use crate::pairs::{PairConfig, PairSampler, Pool, Task};
use crate::{Error, Result};
use burn::nn::loss::CrossEntropyLossConfig;
use burn::optim::{GradientsParams, ModuleOptimizer, SgdConfig, momentum::MomentumConfig};
use burn::prelude::*;
use burn::store::{BurnpackStore, ModuleSnapshot};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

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

/// The model and its optimizer, and one training step.
pub struct Trainer {
    model: Option<Branch>,
    optim: ModuleOptimizer,
    device: Device,
    lr: f64,
    margin: f64,
    objective: Objective,
}

impl Trainer {
    /// A fresh model (weights drawn from `seed`) and its SGD optimizer, training on `compute`.
    ///
    /// # Errors
    /// An invalid model spec, a device this build or machine does not have.
    pub fn new(
        spec: &ModelSpec,
        lr: f64,
        momentum: f64,
        margin: f64,
        seed: u64,
        compute: Compute,
    ) -> Result<Trainer> {
        let device = compute.training()?;
        // The weights are drawn on the CPU whatever the device, so a seed gives the same starting
        // weights everywhere (a GPU's generator draws other numbers); then they move to the device.
        let cpu = super::backend::training();
        cpu.seed(seed);
        device.seed(seed);
        let model = Branch::new(spec, &cpu)?.drawn();
        let model = if compute == Compute::Cpu {
            model
        } else {
            model.fork(&device)
        };
        let optim = SgdConfig::new()
            .with_momentum(Some(
                MomentumConfig::new()
                    .with_momentum(momentum)
                    .with_dampening(0.0),
            ))
            .init();
        Ok(Trainer {
            model: Some(model),
            optim,
            device,
            lr,
            margin,
            objective: Objective::Siamese,
        })
    }

    /// The same trainer for `objective` (a classifier's batches hold one image each, labelled by room).
    pub fn with_objective(mut self, objective: Objective) -> Trainer {
        self.objective = objective;
        self
    }

    /// The model.
    pub fn model(&self) -> &Branch {
        self.model
            .as_ref()
            .expect("the model is present between steps")
    }

    /// Sets the learning rate of the next steps.
    pub fn set_lr(&mut self, lr: f64) {
        self.lr = lr;
    }

    /// One step on a batch; returns the batch's mean loss.
    pub fn step(&mut self, batch: &Batch, input: InputSpec) -> f32 {
        let shape = [batch.len, 3, input.h, input.w];
        let a = Tensor::<4>::from_data(TensorData::new(batch.a.clone(), shape), &self.device);
        if self.objective == Objective::Classify {
            let rooms: Vec<i64> = batch.labels.iter().map(|&l| l as i64).collect();
            let targets =
                Tensor::<1, Int>::from_data(TensorData::new(rooms, [batch.len]), &self.device);
            let model = self
                .model
                .take()
                .expect("the model is present between steps");
            let loss = CrossEntropyLossConfig::new()
                .init(&self.device)
                .forward(model.forward(a), targets);
            let value = loss.clone().into_scalar::<f32>();
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            self.model = Some(self.optim.step(self.lr, model, grads));
            return value;
        }
        let b = Tensor::<4>::from_data(TensorData::new(batch.b.clone(), shape), &self.device);
        let y = Tensor::<1>::from_data(
            TensorData::new(batch.labels.clone(), [batch.len]),
            &self.device,
        );
        let model = self
            .model
            .take()
            .expect("the model is present between steps");
        let (da, db) = model.forward_pair(a, b);
        let loss = contrastive(da, db, y, self.margin);
        let value = loss.clone().into_scalar::<f32>();
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        self.model = Some(self.optim.step(self.lr, model, grads));
        value
    }

    /// The device the steps run on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Waits until the device has finished every operation queued so far. A GPU runs a step's backward
    /// pass and weight update after `step` has returned (only the loss is read back); a timing that
    /// stops at `step` would leave them out. On the CPU the work is done when `step` returns.
    ///
    /// # Errors
    /// An operation the device failed to execute.
    pub fn sync(&self) -> Result<()> {
        self.device
            .sync()
            .map_err(|e| Error::invalid(format!("the {:?} device failed: {e:?}", self.device)))
    }

    /// Saves the weights and the optimizer state.
    ///
    /// # Errors
    /// A write failure.
    pub fn save(&self, model: &Path, optim: &Path) -> Result<()> {
        save_model(self.model(), model)?;
        self.optim.to_record().save(optim).map_err(|e| {
            Error::format(
                optim,
                None,
                format!("cannot save the optimizer state: {e:?}"),
            )
        })
    }

    /// Loads weights and optimizer state saved by [`Trainer::save`].
    ///
    /// # Errors
    /// A missing or mismatched file.
    pub fn load(&mut self, model: &Path, optim: &Path) -> Result<()> {
        let mut m = self
            .model
            .take()
            .expect("the model is present between steps");
        let loaded = load_model_into(&mut m, model);
        self.model = Some(m);
        loaded?;
        let record = burn::optim::OptimizerRecord::load(optim).map_err(|e| {
            Error::format(
                optim,
                None,
                format!("cannot read the optimizer state: {e:?}"),
            )
        })?;
        let optim = std::mem::replace(&mut self.optim, SgdConfig::new().init());
        self.optim = optim.load_record(record);
        Ok(())
    }

    /// Loads torchvision-layout feature weights into the model (see [`super::pretrained`]).
    ///
    /// # Errors
    /// As [`super::pretrained::load`].
    pub fn load_pretrained(&mut self, arch: super::arch::Arch, file: &Path) -> Result<String> {
        let mut m = self
            .model
            .take()
            .expect("the model is present between steps");
        let r = super::pretrained::load(&mut m, arch, file);
        self.model = Some(m);
        r
    }

    /// Loads another run's weights (`model.bpk`) into the model: the extractor and every head layer but
    /// the last, which keeps its fresh weights; returns what was loaded.
    ///
    /// # Errors
    /// A missing file or one whose tensors do not fit (naming the file).
    pub fn load_init(&mut self, weights: &Path) -> Result<String> {
        let mut m = self
            .model
            .take()
            .expect("the model is present between steps");
        let r = load_all_but_last_layer(&mut m, weights);
        self.model = Some(m);
        r
    }

    /// The model without autodiff, for descriptors.
    pub fn inference_model(&self) -> Branch {
        self.model().valid()
    }
}

/// Saves a model's weights (burnpack).
///
/// # Errors
/// A write failure.
pub fn save_model(model: &Branch, path: &Path) -> Result<()> {
    let mut store = BurnpackStore::from_file(path)
        .overwrite(true)
        .auto_extension(false);
    // A GPU's weights are brought to the CPU first, after its queue has drained, rather than read
    // back one by one by the store while it writes: that hung wgpu on Mesa's software driver.
    let device = model.device();
    let on_cpu;
    let model = if device.clone().without_autodiff() == super::backend::inference() {
        model
    } else {
        device.sync().map_err(|e| {
            Error::format(
                path,
                None,
                format!("cannot read the weights off the {device:?}: {e:?}"),
            )
        })?;
        on_cpu = model.valid().to_device(&super::backend::inference());
        &on_cpu
    };
    model
        .save_into(&mut store)
        .map_err(|e| Error::format(path, None, format!("cannot save the model: {e:?}")))
}

/// Loads weights saved by [`save_model`] into a model of the same spec.
///
/// # Errors
/// A missing file or one for another model.
pub fn load_model_into(model: &mut Branch, path: &Path) -> Result<()> {
    if !path.exists() {
        return Err(Error::file_not_found(
            path,
            format!("{} does not exist", path.display()),
        ));
    }
    let mut store = BurnpackStore::from_file(path).auto_extension(false);
    model.load_from(&mut store).map(|_| ()).map_err(|e| {
        Error::format(
            path,
            None,
            format!("cannot load the weights (another architecture or head?): {e:?}"),
        )
    })
}

/// Loads [`save_model`]'s weights of `path` into `model`, all but the head's last layer.
fn load_all_but_last_layer(model: &mut Branch, path: &Path) -> Result<String> {
    let last = model.head_len() - 1;
    // Everything but `head.{last}.*`: the regex crate has no look-ahead, so name what is kept.
    let kept = format!(
        "^(backbone\\.|head\\.({})\\.)",
        (0..last)
            .map(|i| i.to_string())
            .collect::<Vec<_>>()
            .join("|")
    );
    let mut store = BurnpackStore::from_file(path)
        .auto_extension(false)
        .with_regex(&kept)
        .allow_partial(true);
    let result = model.load_from(&mut store).map_err(|e| {
        Error::format(
            path,
            None,
            format!("cannot load the weights to start from: {e:?}"),
        )
    })?;
    if let Some(e) = result.errors.first() {
        return Err(Error::format(path, None, format!("{e:?}")));
    }
    let missing: Vec<&str> = result
        .missing
        .iter()
        .map(|(p, _)| p.as_str())
        .filter(|p| !p.starts_with(&format!("head.{last}.")))
        .collect();
    if let Some(first) = missing.first() {
        return Err(Error::format(
            path,
            None,
            format!("{} tensor(s) missing, e.g. {first}", missing.len()),
        ));
    }
    Ok(format!(
        "{} tensors (extractor and head layers 1–{last}) from {}; the last layer drawn afresh",
        result.applied.len(),
        path.display()
    ))
}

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

/// One metrics.csv row.
#[derive(Debug, Clone, Serialize)]
pub struct EpochMetrics {
    /// The epoch (1-based).
    pub epoch: usize,
    /// Mean loss of its steps.
    pub loss: f64,
    /// Pairs trained on in this row.
    pub pairs: usize,
    /// Pairs per second.
    pub pairs_per_s: f64,
    /// Seconds.
    pub seconds: f64,
    /// Share of the time the model waited for the loader.
    pub data_wait_share: f64,
    /// Share of the time the loader was idle (ahead of the model, its queue full).
    pub loader_idle_share: f64,
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Ended {
    /// Every epoch done.
    Finished,
    /// Stopped by the flag (Ctrl-C) after this state was saved.
    Interrupted(RunState),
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

/// The sampler of a config over its pool.
///
/// # Errors
/// As [`PairSampler::new`].
pub fn sampler(config: &TrainConfig, pool: Pool) -> Result<PairSampler> {
    PairSampler::new(
        pool,
        None,
        PairConfig {
            task: config.task,
            same: config.same,
            k_b: config.k_b,
            count: config.pairs_per_epoch,
            seed: config.seed,
            allow_self: false,
        },
    )
}

/// Trains (or resumes) the run in `run`, epoch by epoch, until every epoch is done or `stop` is set.
///
/// # Errors
/// A data, model or write failure.
pub fn train(
    run: &RunDir,
    config: &TrainConfig,
    images: Images,
    sampler: PairSampler,
    mut trainer: Trainer,
    stop: &AtomicBool,
    mut on_step: impl FnMut(usize, usize, f32),
) -> Result<Ended> {
    std::fs::create_dir_all(run.dir.join("checkpoints")).map_err(|e| Error::io(&run.dir, e))?;
    // A run killed while its files changed: finish the change it committed, or drop the one it had not.
    super::commit::recover(&run.dir)?;
    let mut state = run.read_state()?;
    if run.model().exists() {
        trainer.load(&run.model(), &run.optim())?;
    } else {
        // The initial weights: `--epochs 0` gives an untrained baseline to evaluate.
        let mut commit = Commit::begin(&run.dir)?;
        trainer.save(&commit.stage(&run.model()), &commit.stage(&run.optim()))?;
        save_model(trainer.model(), &commit.stage(&run.checkpoint(0)))?;
        commit.finish()?;
    }
    let sampler = Arc::new(sampler);
    let images = Arc::new((images, None));
    let steps_per_epoch = config.pairs_per_epoch.div_ceil(config.batch);
    while state.epochs_done < config.epochs {
        let epoch = state.epochs_done;
        let started = Instant::now();
        let skip = state.steps_done * config.batch;
        let mut loader = match config.objective {
            Objective::Siamese => Loader::start(
                Arc::clone(&sampler),
                Arc::clone(&images),
                epoch as u64,
                skip,
                config.batch,
                config.input(),
                3,
            ),
            Objective::Classify => Loader::start_images(
                Arc::clone(&sampler),
                Arc::clone(&images),
                super::data::image_order(
                    sampler.first().len(),
                    config.pairs_per_epoch,
                    config.seed,
                    epoch as u64,
                ),
                skip,
                config.batch,
                config.input(),
                3,
            ),
        };
        // The epoch's sums so far: a resumed epoch continues those of its first part.
        let mut sums = state.partial.unwrap_or_default();
        let mut steps = 0usize;
        let mut skipped: Vec<[String; 4]> = Vec::new();
        let mut interrupted = false;
        while let Some(batch) = loader.next_batch() {
            let batch = batch?;
            let step = state.steps_done + steps + 1;
            skipped.extend(batch.skipped.iter().map(|(key, error)| {
                [
                    (epoch + 1).to_string(),
                    step.to_string(),
                    key.clone(),
                    error.clone(),
                ]
            }));
            if batch.len == 0 {
                // Every sample of the batch was damaged and left out: the step is spent, untrained.
                steps += 1;
                on_step(epoch + 1, step, f32::NAN);
                continue;
            }
            trainer.set_lr(config.lr_schedule.rate(
                config.lr,
                epoch * steps_per_epoch + step - 1,
                config.epochs * steps_per_epoch,
            ));
            let loss = trainer.step(&batch, config.input());
            if !loss.is_finite() {
                return Err(Error::invalid(format!(
                    "the loss became {loss} at epoch {} step {}: lower the learning rate",
                    epoch + 1,
                    state.steps_done + steps + 1
                )));
            }
            sums.loss_sum += f64::from(loss);
            sums.trained += 1;
            steps += 1;
            sums.pairs += batch.len;
            on_step(epoch + 1, state.steps_done + steps, loss);
            if stop.load(Ordering::SeqCst) && state.steps_done + steps < steps_per_epoch {
                interrupted = true;
                break;
            }
        }
        sums.waited += loader.waited.as_secs_f64();
        sums.idle += loader.finish()?.as_secs_f64();
        sums.seconds += started.elapsed().as_secs_f64();
        if !interrupted && state.steps_done + steps != steps_per_epoch {
            // The loader ended early without an error of its own: never an epoch marked done short.
            return Err(Error::invalid(format!(
                "the data loader of epoch {} ended after {} of its {steps_per_epoch} steps",
                epoch + 1,
                state.steps_done + steps
            )));
        }
        let mut commit = Commit::begin(&run.dir)?;
        trainer.save(&commit.stage(&run.model()), &commit.stage(&run.optim()))?;
        if !skipped.is_empty() {
            commit.write(
                &run.skipped(),
                &with_rows(&run.skipped(), &SKIPPED_COLUMNS, &skipped)?,
            )?;
        }
        if interrupted {
            state.steps_done += steps;
            state.partial = Some(sums);
            commit.write(&run.state(), &json_bytes(&state))?;
            commit.finish()?;
            return Ok(Ended::Interrupted(state));
        }
        save_model(trainer.model(), &commit.stage(&run.checkpoint(epoch + 1)))?;
        let row = EpochMetrics {
            epoch: epoch + 1,
            loss: sums.loss_sum / sums.trained.max(1) as f64,
            pairs: sums.pairs,
            pairs_per_s: sums.pairs as f64 / sums.seconds,
            seconds: sums.seconds,
            data_wait_share: sums.waited / sums.seconds,
            loader_idle_share: sums.idle / sums.seconds,
        };
        commit.write(
            &run.metrics(),
            &with_rows(&run.metrics(), &METRICS_COLUMNS, &[row.cells()])?,
        )?;
        state = RunState {
            epochs_done: epoch + 1,
            steps_done: 0,
            partial: None,
        };
        commit.write(&run.state(), &json_bytes(&state))?;
        commit.finish()?;
        if let Some(keep) = config.keep_checkpoints {
            // After the commit, so a run killed here has them all; epoch 0 (the initial weights) stays.
            for e in 1..(epoch + 1).saturating_sub(keep.max(1)) + 1 {
                let old = run.checkpoint(e);
                if old.exists() {
                    std::fs::remove_file(&old).map_err(|err| Error::io(&old, err))?;
                }
            }
        }
        crate::plot::loss_curve(&run.read_losses()?, &run.loss_plot())?;
        if stop.load(Ordering::SeqCst) && state.epochs_done < config.epochs {
            return Ok(Ended::Interrupted(state));
        }
    }
    // Drawn again from metrics.csv: a run killed after its last commit may not have drawn it.
    crate::plot::loss_curve(&run.read_losses()?, &run.loss_plot())?;
    Ok(Ended::Finished)
}

fn json_bytes<T: Serialize>(value: &T) -> Vec<u8> {
    let mut bytes = serde_json::to_vec_pretty(value).expect("a run file serializes");
    bytes.push(b'\n');
    bytes
}

impl EpochMetrics {
    /// The row's cells, in [`METRICS_COLUMNS`] order.
    fn cells(&self) -> [String; 7] {
        [
            self.epoch.to_string(),
            self.loss.to_string(),
            self.pairs.to_string(),
            format!("{:.3}", self.pairs_per_s),
            format!("{:.3}", self.seconds),
            format!("{:.4}", self.data_wait_share),
            format!("{:.4}", self.loader_idle_share),
        ]
    }
}

/// The columns of metrics.csv.
pub const METRICS_COLUMNS: [&str; 7] = [
    "epoch",
    "loss",
    "pairs",
    "pairs_per_s",
    "seconds",
    "data_wait_share",
    "loader_idle_share",
];

/// The columns of skipped.csv.
pub const SKIPPED_COLUMNS: [&str; 4] = ["epoch", "step", "key", "error"];

/// A CSV file's bytes with `rows` added: its present bytes (or the header, for a new file), then the
/// rows.
///
/// # Errors
/// A file that cannot be read, a row that cannot be written.
fn with_rows<const N: usize>(
    path: &Path,
    columns: &[&str; N],
    rows: &[[String; N]],
) -> Result<Vec<u8>> {
    let present = path.exists();
    let old = if present {
        std::fs::read(path).map_err(|e| Error::io(path, e))?
    } else {
        Vec::new()
    };
    let mut w = csv::Writer::from_writer(old);
    let failed = |e: csv::Error| Error::format(path, None, format!("cannot write: {e}"));
    if !present {
        w.write_record(columns).map_err(failed)?;
    }
    for row in rows {
        w.write_record(row).map_err(failed)?;
    }
    w.into_inner()
        .map_err(|e| Error::format(path, None, e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::arch::Arch;

    fn spec(head: &[usize]) -> ModelSpec {
        ModelSpec {
            arch: Arch::Simple1,
            head: head.to_vec(),
            input: [8, 32],
            pool: Some([2, 4]),
        }
    }

    fn to_vec(t: Tensor<2>) -> Vec<f32> {
        t.into_data().try_to_vec().unwrap()
    }

    #[test]
    fn an_init_run_gives_its_extractor_and_head_but_the_last_layer() {
        let dir = tempfile::tempdir().unwrap();
        let weights = dir.path().join("model.bpk");
        // A "classifier" with 3 outputs, and a fresh Siamese branch of another seed with 5.
        let from = Trainer::new(&spec(&[6, 3]), 0.01, 0.9, 1.0, 7, Compute::Cpu).unwrap();
        save_model(from.model(), &weights).unwrap();
        let mut to = Trainer::new(&spec(&[6, 5]), 0.01, 0.9, 1.0, 8, Compute::Cpu).unwrap();
        let device = super::super::backend::inference();
        let x = Tensor::<4>::from_data(
            TensorData::new(
                (0..2 * 3 * 8 * 32)
                    .map(|i| (i % 17) as f32 / 17.0)
                    .collect::<Vec<f32>>(),
                [2, 3, 8, 32],
            ),
            &device,
        );
        let before = to_vec(to.inference_model().penultimate(x.clone()));
        let fresh_last = to_vec(to.inference_model().forward(x.clone()));
        let report = to.load_init(&weights).unwrap();
        assert!(report.contains("the last layer drawn afresh"), "{report}");
        let want = to_vec(from.inference_model().penultimate(x.clone()));
        let got = to_vec(to.inference_model().penultimate(x.clone()));
        assert_eq!(
            got, want,
            "the extractor and the first head layer are the init run's"
        );
        assert_ne!(
            before, want,
            "the seeds differ, so the check is not vacuous"
        );
        // The last layer kept its fresh weights: the output differs from before only through the
        // layers below it, so it is not the old output either.
        let out = to_vec(to.inference_model().forward(x));
        assert_eq!(out.len(), 2 * 5);
        assert_ne!(out, fresh_last);
        // Weights of another extractor are refused, naming the file.
        let other = ModelSpec {
            arch: Arch::Simple2,
            ..spec(&[6, 3])
        };
        let simple2 = Trainer::new(&other, 0.01, 0.9, 1.0, 7, Compute::Cpu).unwrap();
        let wrong = dir.path().join("simple2.bpk");
        save_model(simple2.model(), &wrong).unwrap();
        let e = to.load_init(&wrong).unwrap_err().to_string();
        assert!(e.contains("simple2.bpk"), "{e}");
    }
}
