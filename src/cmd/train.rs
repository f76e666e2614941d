//! `coldforge train` and `coldforge evaluate`: the Siamese network on the CPU, and its room-discrimination
//! accuracy on a pair list.

use crate::cli::GlobalArgs;
use crate::cli::args::{DeviceArg, LrScheduleArg, ObjectiveArg, TaskArg, parse_pool, parse_size};
use crate::cli::print_json;
use anyhow::bail;
use clap::Args;
use coldforge::evaluate::{self, ClassifyEval, Count};
use coldforge::progress::Progress as _;
use coldforge::train::backend::Compute;
use coldforge::train::config::Objective;
use coldforge::train::eval::RoomEval;
use coldforge::train::run::{self, Ended};
use coldforge::train::rundir::{RunDir, RunState};
use coldforge::train::setup::{self, TrainOptions};
use std::path::{Path, PathBuf};

/// Train the Siamese network: two branches sharing weights (a feature extractor of the paper's table, by
/// default no pool (--pool HxW adds an adaptive one), a fully connected head), contrastive loss, SGD with momentum, on pairs drawn from a
/// shard folder or a panorama manifest (with --plan, augmented on the fly). Writes RUNDIR/config.json,
/// metrics.csv, model.bpk, checkpoints/, loss.png; Ctrl-C or SIGTERM saves and stops (exit 0), --resume continues.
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
    pub task: TaskArg,
    /// Share of same-room pairs.
    #[arg(long, default_value_t = 0.5, value_name = "P")]
    pub same: f64,
    /// K_b in metres for the pose task (default: the building's, recorded in sets.json or unwrap.json beside
    /// --data or in a shard folder's materialize.json; else the largest distance between two training images).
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
    #[arg(long, value_name = "SIZES", value_parser = crate::cli::args::head_value)]
    pub head: Option<String>,
    /// Epochs in all [default: 5] (with --resume: extend the run to this many).
    #[arg(long, value_name = "E")]
    pub epochs: Option<usize>,
    /// Pairs per step.
    #[arg(long, default_value_t = 16, value_name = "B")]
    pub batch: usize,
    /// Learning rate.
    #[arg(long, default_value_t = 0.001)]
    pub lr: f64,
    /// How the learning rate moves over the run: `constant`, or `cosine` (from --lr down to zero at the
    /// run's last step; with --resume --epochs the decay is recomputed over the new length).
    #[arg(long, value_enum, default_value = "constant", value_name = "SCHEDULE")]
    pub lr_schedule: LrScheduleArg,
    /// SGD momentum.
    #[arg(long, default_value_t = 0.9)]
    pub momentum: f64,
    /// Contrastive-loss margin α (1: descriptor distance on the scale of the labels, which lie in [0, 1]).
    #[arg(long, default_value_t = 1.0)]
    pub margin: f64,
    /// Input size HxW (images are area-averaged to it), e.g. 32x128 for quick CPU runs.
    #[arg(long, default_value = "128x512", value_name = "HxW", value_parser = crate::cli::args::size_value)]
    pub input: String,
    /// Seed of the weights and the pairs.
    #[arg(long, default_value_t = 1, value_name = "S")]
    pub seed: u64,
    /// Normalise inputs with ImageNet's mean and deviation (the default with --pretrained).
    #[arg(long, conflicts_with = "no_imagenet")]
    pub imagenet: bool,
    /// Do not normalise with ImageNet's statistics, even with --pretrained.
    #[arg(long)]
    pub no_imagenet: bool,
    /// Adaptive average pool before the head, HxW cells per channel (e.g. 4x16), or `none`: the head
    /// flattens the last convolutional layer as it is (the paper's reading).
    #[arg(long, default_value = "none", value_name = "none|HxW", value_parser = crate::cli::args::pool_value)]
    pub pool: String,
    /// torchvision-layout feature weights (features.N.weight …) from a .pth or .safetensors file.
    #[arg(long, value_name = "FILE")]
    pub pretrained: Option<PathBuf>,
    /// With --objective classify: classify places, not rooms — each room cut into squares of M metres of
    /// the x/y grid, one output per square that holds a training image (an image's answer is right when
    /// its place's room is its room). A place classifier keeps where in a room an image was taken, which a
    /// room classifier learns to ignore: a better start for --init of a Siamese run.
    #[arg(long, value_name = "M")]
    pub place_cell: Option<f64>,
    /// Start from another run's weights (its --out folder): the extractor and every head layer but the
    /// last, which is drawn afresh; e.g. a room classifier (`--objective classify`) trained on the same
    /// images, as a pretrained-like start made here.
    #[arg(long, value_name = "RUNDIR", conflicts_with = "pretrained")]
    pub init: Option<PathBuf>,
    /// The run folder.
    #[arg(long, value_name = "RUNDIR")]
    pub out: PathBuf,
    /// Continue the run in --out (its config.json; only --epochs, --skip-bad-samples and
    /// --keep-checkpoints may change).
    #[arg(long)]
    pub resume: bool,
    /// Leave out samples that cannot be loaded (a damaged shard: see `coldforge verify`) instead of
    /// stopping at the first; each is listed in RUNDIR/skipped.csv with its error.
    #[arg(long)]
    pub skip_bad_samples: bool,
    /// Keep only the latest N epochs' checkpoints (RUNDIR/checkpoints/epoch-NNN.bpk) besides epoch 0's,
    /// the initial weights [default: every epoch's]: a checkpoint is the whole network's weights.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub keep_checkpoints: Option<u64>,
    /// The most memory a training step may take (e.g. 8GiB, 512MiB). The step's peak is estimated from
    /// the network, input and batch before the first step, and a run that would exceed this (default:
    /// the memory available now) is refused, saying what to lower.
    #[arg(long, value_name = "SIZE", value_parser = crate::cli::args::memory_value)]
    pub max_memory: Option<String>,
    /// Where the network runs (cuda and wgpu need a build with that cargo feature). The starting weights
    /// are the same on every device; a GPU's arithmetic is not bit-identical to the CPU's
    /// (docs/train.md, "Devices"). A resumed run may change device.
    #[arg(long, value_enum, default_value = "cpu")]
    pub device: DeviceArg,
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
    /// Where the network runs (cuda and wgpu need a build with that cargo feature).
    #[arg(long, value_enum, default_value = "cpu")]
    pub device: DeviceArg,
}

/// Runs `train`.
pub fn run(args: &TrainArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let rundir = RunDir {
        dir: args.out.clone(),
    };
    let session = if args.resume {
        setup::resume(
            &rundir,
            args.epochs,
            args.skip_bad_samples,
            args.keep_checkpoints.map(|n| n as usize),
            max_memory(args)?,
            args.device.into(),
        )?
    } else {
        setup::start(&rundir, &options(args)?)?
    };
    if let Some(report) = &session.pretrained {
        let from = if session.config.init.is_some() {
            "init"
        } else {
            "pretrained"
        };
        global.say(&format!("{from}: {report}"));
    }
    let (config, state) = (session.config, session.state);
    // Ctrl-C or SIGTERM: save a checkpoint and exit 0; a second signal while saving kills as usual.
    let stop = crate::cli::stop_on_signal();
    let steps = config.pairs_per_epoch.div_ceil(config.batch);
    let (what, per) = match config.objective {
        Objective::Classify => match config.place_cell {
            Some(cell) => (
                format!(
                    "place classifier ({} places of {cell} m × {cell} m)",
                    config.rooms.len()
                ),
                "images",
            ),
            None => ("room classifier".to_string(), "images"),
        },
        Objective::Siamese => (format!("{} task", config.task.as_str()), "pairs"),
    };
    global.say(&format!(
        "train: {} + head {:?} at {}x{}, {what}, {} {per}/epoch × {} epochs (batch {}, {} steps/epoch), backend {}; from {}",
        config.model.arch.name(),
        config.model.head,
        config.model.input[0],
        config.model.input[1],
        config.pairs_per_epoch,
        config.epochs,
        config.batch,
        steps,
        config.backend,
        session.sampler.first().origin
    ));
    if config.objective == Objective::Siamese && config.task == coldforge::pairs::Task::Pose {
        global.say(&format!("  K_b = {} m ({})", config.k_b, config.k_b_origin));
    }
    global.say(&format!(
        "  memory: a step needs {} (estimated)",
        session.memory.describe()
    ));
    let bar = global.bars();
    bar.start("train", (config.epochs * steps) as u64);
    bar.set_position((state.epochs_done * steps + state.steps_done) as u64);
    let ended = run::train(
        &rundir,
        &config,
        session.images,
        session.sampler,
        session.trainer,
        &stop,
        |epoch, _, loss| {
            bar.message(format!("e{epoch} {loss:.4}"));
            bar.advance(1);
        },
    )?;
    bar.finish();
    for (epoch, loss) in rundir.read_losses()? {
        global.say(&format!("  epoch {epoch}: loss {loss:.5}"));
    }
    if let Ok(mut skipped) = csv::Reader::from_path(rundir.skipped()) {
        eprintln!(
            "warning: {} damaged sample(s) left out of training, listed in {} (run `coldforge verify` on the shard folder)",
            skipped.records().count(),
            rundir.skipped().display()
        );
    }
    let losses = rundir.read_losses()?;
    // What --json prints: the run's state, its losses and (when asked) its evaluation.
    let summary = |state: RunState, finished: bool, evaluation: Option<serde_json::Value>| {
        print_json(&serde_json::json!({
            "out": &args.out,
            "finished": finished,
            "epochs_done": state.epochs_done,
            "steps_done": state.steps_done,
            "losses": losses.iter().map(|(e, l)| serde_json::json!({"epoch": e, "loss": l})).collect::<Vec<_>>(),
            "evaluation": evaluation,
        }))
    };
    if let Ended::Interrupted(s) = ended {
        if global.json {
            return summary(s, false, None);
        }
        println!(
            "interrupted: saved after {} epoch(s) and {} step(s); continue with `coldforge train --out {} --resume`",
            s.epochs_done,
            s.steps_done,
            args.out.display()
        );
        return Ok(());
    }
    global.say(&format!(
        "run: {} (model.bpk, metrics.csv, loss.png)",
        args.out.display()
    ));
    let done = RunState {
        epochs_done: config.epochs,
        ..Default::default()
    };
    if config.objective == Objective::Classify {
        let mut evaluation = None;
        if let Some(data) = &args.eval_data {
            evaluation = Some(classify_and_report(
                &rundir,
                std::slice::from_ref(data),
                args.device.into(),
                global,
            )?);
        }
        return if global.json {
            summary(done, true, evaluation)
        } else {
            Ok(())
        };
    }
    let mut evaluation = None;
    if let Some(pairs) = &args.eval_pairs {
        let data = args
            .eval_data
            .clone()
            .unwrap_or_else(|| config.data.path.clone());
        evaluation = Some(evaluate_and_report(
            &rundir,
            pairs,
            &data,
            args.threshold,
            args.device.into(),
            global,
        )?);
    }
    if global.json {
        return summary(done, true, evaluation);
    }
    Ok(())
}

/// A new run's options, from the arguments.
pub(crate) fn options(args: &TrainArgs) -> anyhow::Result<TrainOptions> {
    let (h, w) = parse_size(&args.input)?;
    Ok(TrainOptions {
        data: args
            .data
            .clone()
            .expect("clap requires --data without --resume"),
        plan: args.plan.clone(),
        plan_seed: args.plan_seed,
        task: args.task.into(),
        same: args.same,
        kb: args.kb,
        pairs_per_epoch: args.pairs_per_epoch,
        arch: args.arch.clone(),
        objective: args.objective.into(),
        head: args.head.clone(),
        epochs: args.epochs,
        batch: args.batch,
        lr: args.lr,
        lr_schedule: args.lr_schedule.into(),
        momentum: args.momentum,
        margin: args.margin,
        input: [h as usize, w as usize],
        seed: args.seed,
        imagenet: match (args.imagenet, args.no_imagenet) {
            (true, _) => Some(true),
            (_, true) => Some(false),
            _ => None,
        },
        pool: parse_pool(&args.pool)?,
        pretrained: args.pretrained.clone(),
        init: args.init.clone(),
        skip_bad_samples: args.skip_bad_samples,
        keep_checkpoints: args.keep_checkpoints.map(|n| n as usize),
        place_cell: args.place_cell,
        max_memory: max_memory(args)?,
        device: args.device.into(),
    })
}

fn max_memory(args: &TrainArgs) -> anyhow::Result<Option<f64>> {
    Ok(args
        .max_memory
        .as_deref()
        .map(coldforge::train::memory::parse_size)
        .transpose()?)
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
        let report = classify_and_report(&rundir, &args.data, args.device.into(), global)?;
        return if global.json {
            print_json(&report)
        } else {
            Ok(())
        };
    }
    let Some(pairs) = &args.pairs else {
        bail!("--pairs CSV is needed to evaluate a Siamese run (make one with `coldforge pairs`)");
    };
    let [data] = args.data.as_slice() else {
        bail!("a Siamese run is evaluated on one --data (the pairs' images)");
    };
    let report = evaluate_and_report(
        &rundir,
        pairs,
        data,
        args.threshold,
        args.device.into(),
        global,
    )?;
    if global.json {
        print_json(&report)?;
    }
    Ok(())
}

fn evaluate_and_report(
    rundir: &RunDir,
    pairs: &Path,
    data: &Path,
    threshold: f64,
    device: Compute,
    global: &GlobalArgs,
) -> anyhow::Result<serde_json::Value> {
    let report = evaluate::evaluate_pairs(rundir, pairs, data, threshold, device, &global.bars())?;
    if !global.quiet && !global.json {
        print_table(report.arch.name(), &report.result);
        println!("  written: {}", rundir.dir.join("eval.json").display());
    }
    Ok(serde_json::to_value(&report)?)
}

/// Classifies the test sets with a room classifier and prints its accuracy per set and condition.
fn classify_and_report(
    rundir: &RunDir,
    data: &[PathBuf],
    device: Compute,
    global: &GlobalArgs,
) -> anyhow::Result<serde_json::Value> {
    let report = evaluate::evaluate_classifier(rundir, data, device, &global.bars())?;
    if !global.quiet && !global.json {
        print_classify(&report, &rundir.dir.join("classify-eval.json"));
    }
    Ok(serde_json::to_value(&report)?)
}

/// The paper's accuracy table layout: network, global, same-room and different-room accuracy.
fn print_table(arch: &str, r: &RoomEval) {
    println!(
        "room discrimination: {} same-room and {} different-room pairs",
        r.same_pairs, r.different_pairs
    );
    crate::cli::print_rows(&r.table_rows(arch));
    println!("ROC AUC {:.4}", r.roc_auc);
}

/// The room classifier's accuracy per set, per lighting condition, and against the majority room.
fn print_classify(r: &ClassifyEval, out: &Path) {
    let pct = |c: &Count| format!("{:.2} %", 100.0 * c.accuracy);
    println!(
        "room classification: {} images of {} set(s), {} rooms",
        r.overall.images,
        r.sets.len(),
        r.rooms.len()
    );
    println!("| set | images | accuracy |");
    println!("|---|---|---|");
    for s in &r.sets {
        println!("| {} | {} | {} |", s.name, s.all.images, pct(&s.all));
    }
    println!("| all | {} | {} |", r.overall.images, pct(&r.overall));
    let heads: Vec<String> = r
        .conditions
        .keys()
        .map(|c| format!("{c} accuracy"))
        .collect();
    println!("| Network | {} | all |", heads.join(" | "));
    println!("|---|{}---|", "---|".repeat(heads.len()));
    let cells: Vec<String> = r.conditions.values().map(pct).collect();
    println!(
        "| {} | {} | {} |",
        r.arch,
        cells.join(" | "),
        pct(&r.overall)
    );
    println!(
        "always answering the most frequent room ({}) would score {:.2} %",
        r.majority_room,
        100.0 * r.majority_share
    );
    println!("  written: {}", out.display());
}
