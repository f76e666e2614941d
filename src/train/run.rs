//! The epoch loop of a training run: the pair sampler with the loader ahead of it, each step, and each
//! epoch's files committed at once (metrics.csv, skipped.csv, state.json for resuming and Ctrl-C,
//! checkpoints, loss.png).

use super::commit::Commit;
use super::config::{Objective, TrainConfig};
use super::rundir::{RunDir, RunState};
use super::trainer::Trainer;
use super::weights::save_model;
use crate::loader::{
    Batches, Dtype, ImageBatches, Images, PairBatches, Part, Ring, epoch_pairs, image_order,
};
use crate::pairs::{PairConfig, PairSampler, Pool};
use crate::{Error, Result};
use serde::Serialize;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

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
        let batches: Box<dyn Batches> = match config.objective {
            Objective::Siamese => Box::new(PairBatches::new(
                Arc::clone(&sampler),
                Arc::clone(&images),
                epoch_pairs(&sampler, epoch as u64, Part::whole(config.batch), skip),
                config.batch,
                config.input(),
                Dtype::F32,
            )),
            Objective::Classify => {
                let order = image_order(
                    sampler.first().len(),
                    config.pairs_per_epoch,
                    config.seed,
                    epoch as u64,
                );
                Box::new(ImageBatches::new(
                    Arc::clone(&sampler),
                    Arc::clone(&images),
                    order.get(skip..).unwrap_or(&[]).to_vec(),
                    config.batch,
                    config.input(),
                ))
            }
        };
        // Every thread may be making a batch while three made ones wait for the step.
        let threads = loader_threads();
        let mut loader = Ring::start(batches, threads, threads + 3);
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
        sums.waited += loader.waited().as_secs_f64();
        sums.idle += loader.idle().as_secs_f64();
        drop(loader);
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
        loss_png(run, config)?;
        if stop.load(Ordering::SeqCst) && state.epochs_done < config.epochs {
            return Ok(Ended::Interrupted(state));
        }
    }
    // Drawn again from metrics.csv: a run killed after its last commit may not have drawn it.
    loss_png(run, config)?;
    Ok(Ended::Finished)
}

/// The run's loss.png from its metrics.csv: the loss per epoch, named by its objective.
fn loss_png(run: &RunDir, config: &TrainConfig) -> Result<()> {
    let name = run
        .dir
        .file_name()
        .map_or_else(|| "this run".into(), |n| n.to_string_lossy().into_owned());
    crate::chart::loss_chart(&[(name, run.read_losses()?)], config.objective.loss_name())
        .save_png(&run.loss_plot())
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

/// The loader's worker threads: one per core (each makes whole batches; the model's step runs between
/// them on burn's own threads).
fn loader_threads() -> usize {
    std::thread::available_parallelism().map_or(2, std::num::NonZero::get)
}
