//! Starting a training run: a new run's config from its options (checked before anything is written), or
//! a resumed run's from its folder; then the data, the pair sampler and the trainer, ready for
//! [`super::run::train`].

use super::arch::Arch;
use super::backend::Compute;
use super::config::{DataSpec, Objective, TrainConfig};
use super::run;
use super::rundir::{RunDir, RunState};
use super::spec::{ModelSpec, head_text, parse_head, pool_text};
use super::trainer::Trainer;
use crate::loader::Images;
use crate::pairs::{PairSampler, Pool, Task};
use crate::{Error, Result};
use std::path::PathBuf;

/// What a new run trains, on what, and how (`coldforge train --help` says what each does).
#[derive(Debug, Clone, PartialEq)]
pub struct TrainOptions {
    /// A shard folder or a panorama manifest.
    pub data: PathBuf,
    /// With a panorama manifest: the plan whose variants are made on the fly.
    pub plan: Option<String>,
    /// Seed of the plan's variants.
    pub plan_seed: u64,
    /// Room or pose labels.
    pub task: Task,
    /// Share of same-room pairs.
    pub same: f64,
    /// K_b for the pose task (None: the building's, recorded beside the data ([`crate::sets::kb`]), else
    /// the largest distance between two training images).
    pub kb: Option<f64>,
    /// Pairs per epoch (None: one per training image).
    pub pairs_per_epoch: Option<usize>,
    /// The feature extractor's name.
    pub arch: String,
    /// Siamese branch or room classifier.
    pub objective: Objective,
    /// Head layer sizes, `-`-separated (None: 500-500-5, or 4096-4096 for a classifier).
    pub head: Option<String>,
    /// Epochs (None: 5).
    pub epochs: Option<usize>,
    /// Pairs per step.
    pub batch: usize,
    /// Learning rate (at the first step).
    pub lr: f64,
    /// How the learning rate moves over the run.
    pub lr_schedule: super::schedule::LrSchedule,
    /// SGD momentum.
    pub momentum: f64,
    /// Contrastive-loss margin.
    pub margin: f64,
    /// Input height and width.
    pub input: [usize; 2],
    /// Seed of the weights and the pairs.
    pub seed: u64,
    /// ImageNet normalisation of the inputs (None: with pretrained weights only).
    pub imagenet: Option<bool>,
    /// The adaptive pool before the head (None: none, the paper's reading).
    pub pool: Option<[usize; 2]>,
    /// torchvision-layout feature weights to start from.
    pub pretrained: Option<PathBuf>,
    /// Another coldforge run to start from: its extractor and every head layer but the last.
    pub init: Option<PathBuf>,
    /// Leave out samples that cannot be loaded.
    pub skip_bad_samples: bool,
    /// Keep only the latest this many epochs' checkpoints besides epoch 0's (None: all).
    pub keep_checkpoints: Option<usize>,
    /// For a classifier: classify places (squares of this side in metres within each room), not rooms.
    pub place_cell: Option<f64>,
    /// The most memory a step may take, bytes (None: what the machine has available).
    pub max_memory: Option<f64>,
    /// Where the network runs.
    pub device: Compute,
}

impl TrainOptions {
    /// A Siamese simple2 network on `data` with `coldforge train`'s defaults: the room task, half
    /// same-room pairs, pairs per epoch = images, 5 epochs, batch 16, SGD at a constant 0.001 with
    /// momentum 0.9, margin 1, input 128 × 512, no pool, head 500-500-5, seed 1, on the CPU.
    pub fn new(data: PathBuf) -> TrainOptions {
        TrainOptions {
            data,
            plan: None,
            plan_seed: 1,
            task: Task::Room,
            same: 0.5,
            kb: None,
            pairs_per_epoch: None,
            arch: "simple2".into(),
            objective: Objective::Siamese,
            head: None,
            epochs: None,
            batch: 16,
            lr: 0.001,
            lr_schedule: super::schedule::LrSchedule::Constant,
            momentum: 0.9,
            margin: 1.0,
            input: [128, 512],
            seed: 1,
            imagenet: None,
            pool: None,
            pretrained: None,
            init: None,
            skip_bad_samples: false,
            keep_checkpoints: None,
            place_cell: None,
            max_memory: None,
            device: Compute::Cpu,
        }
    }

    /// Where the training images come from.
    pub fn data_spec(&self) -> DataSpec {
        DataSpec {
            path: self.data.clone(),
            plan: self.plan.clone(),
            plan_seed: self.plan_seed,
        }
    }
}

impl TrainConfig {
    /// A new run's config, checked, from its options and its training images' pool.
    ///
    /// # Errors
    /// A bad head or architecture, an input the network cannot take, a batch of 0, a learning rate or
    /// margin that is not positive, pretrained weights for an architecture without torchvision's layout.
    pub fn new(o: &TrainOptions, pool: &Pool) -> Result<TrainConfig> {
        let (head, rooms) = match o.objective {
            Objective::Siamese => (
                parse_head(o.head.as_deref().unwrap_or("500-500-5"))?,
                Vec::new(),
            ),
            Objective::Classify => {
                let mut head = parse_head(o.head.as_deref().unwrap_or("4096-4096"))?;
                head.push(pool.rooms.len());
                (head, pool.rooms.clone())
            }
        };
        let model = ModelSpec {
            arch: Arch::parse(&o.arch)?,
            head,
            input: o.input,
            pool: o.pool,
        };
        model.validate()?;
        if o.batch == 0 {
            return Err(Error::invalid("⟨batch⟩ 0: a step needs at least one pair"));
        }
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !(positive(o.lr) && positive(o.margin)) {
            return Err(Error::invalid("⟨lr⟩ and ⟨margin⟩ must be positive numbers"));
        }
        if o.pretrained.is_some() && !model.arch.has_torchvision_features() {
            return Err(Error::invalid(format!(
                "⟨pretrained⟩: {} has no torchvision feature layout; use alexnet, a vgg or densenet",
                model.arch.name()
            )));
        }
        let init = match &o.init {
            Some(dir) => {
                if o.pretrained.is_some() {
                    return Err(Error::invalid(
                        "⟨init⟩ and ⟨pretrained⟩ both set where the weights start: give one",
                    ));
                }
                Some(init_from(dir, &model)?)
            }
            None => None,
        };
        let kb = crate::sets::kb::resolve(o.kb, crate::pairs::list::recorded_k_b(&o.data)?, || {
            pool.max_distance()
        });
        // The inputs are normalised as the weights were trained: ImageNet's for torchvision weights, the
        // starting run's for --init.
        let imagenet = o.imagenet.unwrap_or(match &init {
            Some((_, from)) => from.imagenet,
            None => o.pretrained.is_some(),
        });
        Ok(TrainConfig {
            format: crate::formats::TRAIN.into(),
            model,
            data: o.data_spec(),
            task: o.task,
            same: o.same,
            k_b: kb.metres,
            k_b_origin: kb.origin,
            pairs_per_epoch: o.pairs_per_epoch.unwrap_or(pool.len()),
            epochs: o.epochs.unwrap_or(5),
            batch: o.batch,
            lr: o.lr,
            lr_schedule: o.lr_schedule,
            momentum: o.momentum,
            margin: o.margin,
            seed: o.seed,
            imagenet,
            pretrained: o.pretrained.clone(),
            init: init.map(|(dir, _)| dir),
            backend: o.device.backend().into(),
            objective: o.objective,
            rooms,
            place_cell: o.place_cell,
            skip_bad_samples: o.skip_bad_samples,
            keep_checkpoints: o.keep_checkpoints,
        })
    }
}

/// The run folder `dir` to start a new run of `model` from, with its config: it must have trained weights
/// of the same extractor, input and pool, and the same head up to the last layer (which is drawn afresh:
/// the descriptor of a Siamese run, the room outputs of a classifier).
fn init_from(dir: &std::path::Path, model: &ModelSpec) -> Result<(PathBuf, TrainConfig)> {
    let from = RunDir {
        dir: dir.to_path_buf(),
    };
    if !from.config().is_file() {
        return Err(Error::file_not_found(
            from.config(),
            format!(
                "⟨init⟩ {}: not a run folder (no config.json); give the ⟨out⟩ folder of a finished `coldforge train`",
                dir.display()
            ),
        ));
    }
    let config = from.read_config()?;
    if !from.model().is_file() {
        return Err(Error::file_not_found(
            from.model(),
            format!(
                "⟨init⟩ {}: no trained weights yet ({} is missing)",
                dir.display(),
                from.model().display()
            ),
        ));
    }
    let theirs = &config.model;
    let keep = model.head.len() - 1;
    let same_head =
        theirs.head.len() == model.head.len() && theirs.head[..keep] == model.head[..keep];
    if theirs.arch != model.arch
        || theirs.input != model.input
        || theirs.pool != model.pool
        || !same_head
    {
        return Err(Error::invalid(format!(
            "⟨init⟩ {}: it trained {} at {}x{}, pool {}, head {}; this run is {} at {}x{}, pool {}, head {}: the extractor, input, pool and every head layer but the last must match",
            dir.display(),
            theirs.arch.name(),
            theirs.input[0],
            theirs.input[1],
            pool_text(theirs.pool),
            head_text(&theirs.head),
            model.arch.name(),
            model.input[0],
            model.input[1],
            pool_text(model.pool),
            head_text(&model.head),
        )));
    }
    Ok((dir.to_path_buf(), config))
}

/// A run ready to train: its config (written to `config.json`), images, pairs, trainer and how far it got.
pub struct Session {
    /// The run's config.
    pub config: TrainConfig,
    /// The training images by key.
    pub images: Images,
    /// The pairs.
    pub sampler: PairSampler,
    /// The network and its optimizer.
    pub trainer: Trainer,
    /// Epochs and steps already done (all zero for a new run).
    pub state: RunState,
    /// What loading pretrained weights did, when they were loaded.
    pub pretrained: Option<String>,
    /// The estimated peak memory of a step.
    pub memory: super::memory::Estimate,
}

/// Starts a new run in `rundir`.
///
/// # Errors
/// A folder that already holds a run, bad data or options (see [`TrainConfig::new`]), a write failure.
pub fn start(rundir: &RunDir, options: &TrainOptions) -> Result<Session> {
    options.device.require_built()?;
    if rundir.config().exists() {
        return Err(Error::invalid(format!(
            "{} already holds a run (config.json); continue it with ⟨resume⟩, or give another ⟨out⟩",
            rundir.dir.display()
        )));
    }
    let (images, pool) = options.data_spec().open()?;
    let pool = match options.place_cell {
        None => pool,
        Some(_) if options.objective != Objective::Classify => {
            return Err(Error::invalid(
                "⟨place_cell⟩ is for a classifier (⟨objective⟩ classify): a Siamese run's pairs are labelled by room and distance",
            ));
        }
        Some(cell) => places(&pool, cell)?,
    };
    let config = TrainConfig::new(options, &pool)?;
    session(
        rundir,
        config,
        images,
        pool,
        false,
        options.max_memory,
        options.device,
    )
}

/// `pool` with each room cut into places: the squares of side `cell` metres of the x/y grid (from the
/// origin) that hold an image, each named `ROOM@I,J` (I = ⌊x / cell⌋, J = ⌊y / cell⌋). A place classifier
/// has to tell apart positions within a room, which a room classifier is trained to ignore.
fn places(pool: &Pool, cell: f64) -> Result<Pool> {
    if !(cell.is_finite() && cell > 0.0) {
        return Err(Error::invalid(format!(
            "⟨place_cell⟩ {cell}: give the side of a place in metres, a positive number (e.g. 2)"
        )));
    }
    let rows = pool
        .items()
        .iter()
        .map(|it| {
            // As integers: a float floor of -0.0 would print as "-0", a second name for place 0.
            let (i, j) = ((it.x / cell).floor() as i64, (it.y / cell).floor() as i64);
            let place = format!("{}@{i},{j}", pool.rooms[it.room]);
            (it.key.clone(), place, it.x, it.y)
        })
        .collect();
    match pool.variants() {
        None => Pool::new(&pool.origin, rows),
        Some(n) => Pool::with_variants(&pool.origin, rows, n),
    }
}

/// Continues the run in `rundir`, extended to `epochs` in all when given; `skip_bad_samples` may be
/// turned on, `keep_checkpoints` set; `max_memory` and `device` as in [`TrainOptions`] (a run may move between devices: the
/// weights and optimizer state are plain numbers).
///
/// # Errors
/// A folder without a run, data that cannot be opened, a step larger than the memory, a write failure.
pub fn resume(
    rundir: &RunDir,
    epochs: Option<usize>,
    skip_bad_samples: bool,
    keep_checkpoints: Option<usize>,
    max_memory: Option<f64>,
    device: Compute,
) -> Result<Session> {
    device.require_built()?;
    let mut config = rundir.read_config().map_err(|e| {
        e.context(format!(
            "⟨resume⟩: {} holds no run to continue",
            rundir.dir.display()
        ))
    })?;
    if let Some(e) = epochs {
        config.epochs = e;
    }
    config.skip_bad_samples |= skip_bad_samples;
    if keep_checkpoints.is_some() {
        config.keep_checkpoints = keep_checkpoints;
    }
    config.backend = device.backend().into();
    let (images, pool) = config.data.open()?;
    let pool = match config.place_cell {
        Some(cell) => places(&pool, cell)?,
        None => pool,
    };
    session(rundir, config, images, pool, true, max_memory, device)
}

fn session(
    rundir: &RunDir,
    config: TrainConfig,
    images: Images,
    pool: Pool,
    resumed: bool,
    max_memory: Option<f64>,
    device: Compute,
) -> Result<Session> {
    // Before anything is allocated or written: refuse a step the machine cannot hold.
    let images_per_step = match config.objective {
        Objective::Siamese => 2 * config.batch,
        Objective::Classify => config.batch,
    };
    let memory = super::memory::check(
        &config.model,
        images_per_step,
        config.batch,
        max_memory,
        device,
    )?;
    let sampler = run::sampler(&config, pool)?;
    let mut trainer = Trainer::new(
        &config.model,
        config.lr,
        config.momentum,
        config.margin,
        config.seed,
        device,
    )?
    .with_objective(config.objective);
    let state = rundir.read_state()?;
    // Pretrained weights start a run; a resumed run that has trained goes on from its own.
    let started = resumed && state != RunState::default();
    let pretrained = match (&config.pretrained, &config.init, started) {
        (Some(file), _, false) => Some(trainer.load_pretrained(config.model.arch, file)?),
        (None, Some(dir), false) => Some(trainer.load_init(&RunDir { dir: dir.clone() }.model())?),
        _ => None,
    };
    crate::files::create_dir(&rundir.dir)?;
    crate::files::write_json(&rundir.config(), &config)?;
    Ok(Session {
        config,
        images,
        sampler,
        trainer,
        state,
        pretrained,
        memory,
    })
}
