//! `coldforge train` and `coldforge evaluate`: the Siamese network on the CPU, and its room-discrimination
//! accuracy on a pair list.

use crate::cli::GlobalArgs;
use anyhow::{Context, bail};
use clap::Args;
use coldforge::train::data::Images;
use coldforge::train::eval::{self, RoomEval};
use coldforge::train::model::{Arch, ModelSpec, parse_head};
use coldforge::train::run::{self, DataSpec, Ended, Objective, RunDir, TrainConfig, Trainer};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Train the Siamese network: two branches sharing weights (a feature extractor of the paper's table, an
/// adaptive pool to 4×16, a fully connected head), contrastive loss, SGD with momentum, on pairs drawn from a
/// shard folder or a panorama manifest (with --plan, augmented on the fly). Writes RUNDIR/config.json,
/// metrics.csv, model.bpk, checkpoints/, loss.png; Ctrl-C saves and stops, --resume continues.
#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  coldforge train --data shards --arch simple2 --input 32x128 --epochs 3 --out run\n  coldforge train --data panoramas/panoramas.csv --plan paper --pairs-per-epoch 977856 --arch vgg16 --out run\n  coldforge train --out run --resume --epochs 6\n  coldforge train --data shards --arch simple1 --out run --eval-pairs test-pairs.csv --eval-data test-panoramas.csv\n\n\
Architectures: simple1, simple2, alexnet, vgg11, vgg13, vgg16, vgg19, vgg11_bn … vgg19_bn, densenet.\nHeads: 500-500-5 (default), 500-100-10, 1000-1000-10, 4096-4096-1000, or any sizes."
)]
pub struct TrainArgs {
    /// Training images: a shard folder, or a panorama manifest (panoramas.csv from `coldforge unwrap`).
    #[arg(long, value_name = "DIR|CSV", required_unless_present = "resume")]
    pub data: Option<PathBuf>,
    /// With a panorama manifest: draw the plan's variants on the fly (a preset name or a plan file).
    #[arg(long, value_name = "PLAN")]
    pub plan: Option<String>,
    /// Seed of the plan's variants.
    #[arg(long, default_value_t = 1, value_name = "S")]
    pub plan_seed: u64,
    /// Room discrimination (labels 0/1) or pose (distance / K_b within a room).
    #[arg(long, value_enum, default_value = "room")]
    pub task: super::pairs::TaskArg,
    /// Share of same-room pairs.
    #[arg(long, default_value_t = 0.5, value_name = "P")]
    pub same: f64,
    /// K_b in metres for the pose task (default: the largest distance between two training images).
    #[arg(long, value_name = "M")]
    pub kb: Option<f64>,
    /// Pairs per epoch (default: the number of training images, as the paper does).
    #[arg(long, value_name = "N")]
    pub pairs_per_epoch: Option<usize>,
    /// Feature extractor.
    #[arg(long, default_value = "simple2", value_name = "ARCH")]
    pub arch: String,
    /// What to train: a Siamese branch on pairs, or a room classifier (the paper's single-CNN baseline).
    #[arg(long, value_enum, default_value = "siamese")]
    pub objective: ObjectiveArg,
    /// Flattening head, layer sizes separated by `-` (default 500-500-5). For --objective classify: the
    /// hidden layers (default 4096-4096, AlexNet's fc6 and fc7); one output per room is added.
    #[arg(long, value_name = "SIZES")]
    pub head: Option<String>,
    /// Epochs in all (with --resume: extend the run to this many).
    #[arg(long, value_name = "E")]
    pub epochs: Option<usize>,
    /// Pairs per step.
    #[arg(long, default_value_t = 16, value_name = "B")]
    pub batch: usize,
    /// Learning rate.
    #[arg(long, default_value_t = 0.001)]
    pub lr: f64,
    /// SGD momentum.
    #[arg(long, default_value_t = 0.9)]
    pub momentum: f64,
    /// Contrastive-loss margin α.
    #[arg(long, default_value_t = 2.0)]
    pub margin: f64,
    /// Input size HxW (images are area-averaged to it), e.g. 32x128 for quick CPU runs.
    #[arg(long, default_value = "128x512", value_name = "HxW")]
    pub input: String,
    /// Seed of the weights and the pairs.
    #[arg(long, default_value_t = 1, value_name = "S")]
    pub seed: u64,
    /// Normalise inputs with ImageNet's mean and deviation (for pretrained weights).
    #[arg(long)]
    pub imagenet: bool,
    /// torchvision-layout feature weights (features.N.weight …) from a .pth or .safetensors file.
    #[arg(long, value_name = "FILE")]
    pub pretrained: Option<PathBuf>,
    /// The run folder.
    #[arg(long, value_name = "RUNDIR")]
    pub out: PathBuf,
    /// Continue the run in --out (its config.json; only --epochs and --skip-bad-samples may change).
    #[arg(long)]
    pub resume: bool,
    /// Leave out samples that cannot be loaded (a damaged shard: see `coldforge verify`) instead of
    /// stopping at the first; each is listed in RUNDIR/skipped.csv with its error.
    #[arg(long)]
    pub skip_bad_samples: bool,
    /// After training, evaluate room discrimination on this pair list (from `coldforge pairs`).
    #[arg(long, value_name = "CSV")]
    pub eval_pairs: Option<PathBuf>,
    /// Images of the evaluation pairs (default: --data).
    #[arg(long, value_name = "DIR|CSV")]
    pub eval_data: Option<PathBuf>,
    /// Distance under which a pair is called "same room".
    #[arg(long, default_value_t = 0.5)]
    pub threshold: f64,
}

/// Evaluate a trained model's room discrimination on a pair list.
#[derive(Debug, Args)]
#[command(
    after_help = "Example:\n  coldforge pairs --from test-panoramas.csv --count 7000 --out test-pairs.csv\n  coldforge evaluate --model run --pairs test-pairs.csv --data test-panoramas.csv"
)]
pub struct EvaluateArgs {
    /// The run folder of `coldforge train`.
    #[arg(long, value_name = "RUNDIR")]
    pub model: PathBuf,
    /// The pair list (columns a_key, b_key, a_room, b_room); not for a room classifier.
    #[arg(long, value_name = "CSV")]
    pub pairs: Option<PathBuf>,
    /// The pairs' images: a panorama manifest or a shard folder. For a room classifier: one or more
    /// panorama manifests (test sets), whose rooms it classifies.
    #[arg(long, value_name = "DIR|CSV", num_args = 1.., required = true)]
    pub data: Vec<PathBuf>,
    /// Distance under which a pair is called "same room".
    #[arg(long, default_value_t = 0.5)]
    pub threshold: f64,
}

/// Runs `train`.
pub fn run(args: &TrainArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let rundir = RunDir {
        dir: args.out.clone(),
    };
    let config = if args.resume {
        let mut c = rundir.read_config().with_context(|| {
            format!("--resume: {} holds no run to continue", args.out.display())
        })?;
        if let Some(e) = args.epochs {
            c.epochs = e;
        }
        c.skip_bad_samples |= args.skip_bad_samples;
        c
    } else {
        if rundir.config().exists() {
            bail!(
                "{} already holds a run (config.json); continue it with --resume, or give another --out",
                args.out.display()
            );
        }
        new_config(args)?
    };
    let (images, pool) = config.data.open()?;
    let sampler = run::sampler(&config, pool)?;
    let mut trainer = Trainer::new(
        &config.model,
        config.lr,
        config.momentum,
        config.margin,
        config.seed,
    )?
    .with_objective(config.objective);
    let state = rundir.read_state()?;
    if let (Some(file), false) = (
        &config.pretrained,
        args.resume && state != run::RunState::default(),
    ) {
        let report = trainer.load_pretrained(config.model.arch, file)?;
        println!("pretrained: {report}");
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    run::write_json(&rundir.config(), &config)?;
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = Arc::clone(&stop);
        // A second Ctrl-C while saving kills as usual.
        let _ = ctrlc::set_handler(move || {
            if stop.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
        });
    }
    let steps = config.pairs_per_epoch.div_ceil(config.batch);
    println!(
        "train: {} + head {:?} at {}x{}, {} task, {} pairs/epoch × {} epochs (batch {}, {} steps/epoch), backend {}; from {}",
        config.model.arch.name(),
        config.model.head,
        config.model.input[0],
        config.model.input[1],
        config.task.as_str(),
        config.pairs_per_epoch,
        config.epochs,
        config.batch,
        steps,
        config.backend,
        sampler.first().origin
    );
    let bar = coldforge::progress::bar((config.epochs * steps) as u64, "train", global.quiet);
    bar.set_position((state.epochs_done * steps + state.steps_done) as u64);
    let ended = run::train(
        &rundir,
        &config,
        images,
        sampler,
        trainer,
        &stop,
        |epoch, _, loss| {
            bar.set_message(format!("e{epoch} {loss:.4}"));
            bar.inc(1);
        },
    )?;
    bar.finish_and_clear();
    for (epoch, loss) in rundir.read_losses()? {
        println!("  epoch {epoch}: loss {loss:.5}");
    }
    if let Ok(mut skipped) = csv::Reader::from_path(rundir.skipped()) {
        eprintln!(
            "warning: {} damaged sample(s) left out of training, listed in {} (run `coldforge verify` on the shard folder)",
            skipped.records().count(),
            rundir.skipped().display()
        );
    }
    if let Ended::Interrupted(s) = ended {
        println!(
            "interrupted: saved after {} epoch(s) and {} step(s); continue with `coldforge train --out {} --resume`",
            s.epochs_done,
            s.steps_done,
            args.out.display()
        );
        return Ok(());
    }
    println!(
        "run: {} (model.bpk, metrics.csv, loss.png)",
        args.out.display()
    );
    if config.objective == Objective::Classify {
        if let Some(data) = &args.eval_data {
            super::classify::evaluate_and_report(&rundir, std::slice::from_ref(data), global)?;
        }
        return Ok(());
    }
    if let Some(pairs) = &args.eval_pairs {
        let data = args
            .eval_data
            .clone()
            .unwrap_or_else(|| config.data.path.clone());
        evaluate_and_report(&rundir, pairs, &data, args.threshold, global)?;
    }
    Ok(())
}

fn new_config(args: &TrainArgs) -> anyhow::Result<TrainConfig> {
    let data = args
        .data
        .clone()
        .expect("clap requires --data without --resume");
    let (h, w) = super::parse_size(&args.input)?;
    let spec = DataSpec {
        path: data,
        plan: args.plan.clone(),
        plan_seed: args.plan_seed,
    };
    let (_, pool) = spec.open()?;
    let objective = Objective::from(args.objective);
    let (head, rooms) = match objective {
        Objective::Siamese => (
            parse_head(args.head.as_deref().unwrap_or("500-500-5"))?,
            Vec::new(),
        ),
        Objective::Classify => {
            let mut head = parse_head(args.head.as_deref().unwrap_or("4096-4096"))?;
            head.push(pool.rooms.len());
            (head, pool.rooms.clone())
        }
    };
    let model = ModelSpec {
        arch: Arch::parse(&args.arch)?,
        head,
        input: [h as usize, w as usize],
    };
    model.validate()?;
    if args.batch == 0 {
        bail!("--batch 0: a step needs at least one pair");
    }
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if !(positive(args.lr) && positive(args.margin)) {
        bail!("--lr and --margin must be positive numbers");
    }
    if args.pretrained.is_some() && !model.arch.has_torchvision_features() {
        bail!(
            "--pretrained: {} has no torchvision feature layout; use alexnet or a vgg",
            model.arch.name()
        );
    }
    let k_b = args.kb.unwrap_or_else(|| pool.max_distance());
    Ok(TrainConfig {
        format: "coldforge-train/1".into(),
        model,
        data: spec,
        task: args.task.into(),
        same: args.same,
        k_b,
        pairs_per_epoch: args.pairs_per_epoch.unwrap_or(pool.len()),
        epochs: args.epochs.unwrap_or(5),
        batch: args.batch,
        lr: args.lr,
        momentum: args.momentum,
        margin: args.margin,
        seed: args.seed,
        imagenet: args.imagenet,
        pretrained: args.pretrained.clone(),
        backend: coldforge::train::backend::NAME.into(),
        objective,
        rooms,
        skip_bad_samples: args.skip_bad_samples,
    })
}

/// The `--objective` values.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ObjectiveArg {
    /// A Siamese branch on labelled pairs (contrastive loss).
    Siamese,
    /// A room classifier (cross-entropy), one output per room.
    Classify,
}

impl From<ObjectiveArg> for Objective {
    fn from(o: ObjectiveArg) -> Objective {
        match o {
            ObjectiveArg::Siamese => Objective::Siamese,
            ObjectiveArg::Classify => Objective::Classify,
        }
    }
}

/// Runs `evaluate`.
pub fn run_evaluate(args: &EvaluateArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let rundir = RunDir {
        dir: args.model.clone(),
    };
    if rundir.read_config()?.objective == Objective::Classify {
        if args.pairs.is_some() {
            bail!(
                "{} is a room classifier: it is evaluated on panorama manifests (--data), not pairs",
                args.model.display()
            );
        }
        return super::classify::evaluate_and_report(&rundir, &args.data, global);
    }
    let Some(pairs) = &args.pairs else {
        bail!("--pairs CSV is needed to evaluate a Siamese run (make one with `coldforge pairs`)");
    };
    let [data] = args.data.as_slice() else {
        bail!("a Siamese run is evaluated on one --data (the pairs' images)");
    };
    evaluate_and_report(&rundir, pairs, data, args.threshold, global)
}

fn evaluate_and_report(
    rundir: &RunDir,
    pairs: &Path,
    data: &Path,
    threshold: f64,
    global: &GlobalArgs,
) -> anyhow::Result<()> {
    let (config, model) = rundir.load_trained()?;
    let images = if data.is_dir() {
        Images::shards(data)?.0
    } else {
        Images::panoramas(data)?.0
    };
    let table = coldforge::manifest::Table::read(pairs, &["a_key", "b_key", "a_room", "b_room"])?;
    if table.is_empty() {
        bail!("{}: no pairs to evaluate", pairs.display());
    }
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
    let bar = coldforge::progress::bar(keys.len() as u64, "descriptors", global.quiet);
    let desc = eval::descriptors(&model, &images, &keys, config.input(), 32, |n| {
        bar.inc(n as u64)
    })?;
    bar.finish_and_clear();
    let d: Vec<f64> = rows
        .iter()
        .map(|&(a, b, _)| eval::distance(&desc[a], &desc[b]))
        .collect();
    let same: Vec<bool> = rows.iter().map(|r| r.2).collect();
    let result = eval::room_eval(&d, &same, threshold);
    let report = serde_json::json!({
        "model": rundir.dir,
        "arch": config.model.arch,
        "head": config.model.head,
        "input": config.model.input,
        "pairs": pairs,
        "data": data,
        "result": result,
    });
    run::write_json(&rundir.dir.join("eval.json"), &report)?;
    if global.json {
        return super::print_json(&report);
    }
    print_table(&config, &result);
    println!("  written: {}", rundir.dir.join("eval.json").display());
    Ok(())
}

/// The paper's accuracy table layout: network, global, same-room and different-room accuracy.
fn print_table(config: &TrainConfig, r: &RoomEval) {
    let pct = |v: f64| format!("{:.2} %", 100.0 * v);
    println!(
        "room discrimination: {} same-room and {} different-room pairs",
        r.same_pairs, r.different_pairs
    );
    println!(
        "| Network | Threshold | Global Test Accuracy | Same Room Accuracy | Different Room Accuracy |"
    );
    println!("|---|---|---|---|---|");
    for (what, a) in [("", r.at_threshold), (" (best threshold)", r.best)] {
        println!(
            "| {}{what} | {:.4} | {} | {} | {} |",
            config.model.arch.name(),
            a.threshold,
            pct(a.overall),
            pct(a.same_room),
            pct(a.different_room)
        );
    }
    println!("ROC AUC {:.4}", r.roc_auc);
}
