//! `coldforge pairs`: labelled pairs for the Siamese trainer, written as a CSV pair list.

use crate::cli::GlobalArgs;
use crate::cli::args::TaskArg;
use clap::Args;
use coldforge::pairs::{Pool, Task, list};
use std::path::PathBuf;

/// Sample labelled pairs of images. The first image of a pair is uniform over the set; the second is from
/// the same room with probability --same, else uniform over the other rooms' images. Room task: label 0 =
/// same room, 1 = different rooms. Pose task: distance / K_b within a room, 1 across rooms. A shard folder's
/// augmented samples inherit their source's room and pose. Deterministic for a seed; each epoch differs.
#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  coldforge pairs --from sets/training1.csv --task room --same 0.5 --out pairs.csv\n  coldforge pairs --from shards --task pose --count 977856 --epochs 2 --out pairs.csv\n  coldforge pairs --from shards --with sets/map.csv --same 0.1 --out anchors-vs-map.csv\n\n\
Columns: epoch, a_key, b_key, label, a_room, b_room, distance_m (schemas/pairs.schema.json, docs/pairs.md)."
)]
pub struct PairsArgs {
    /// Where the images come from: a set manifest (frames or panoramas CSV) or a shard folder.
    #[arg(long, value_name = "CSV|DIR")]
    pub from: PathBuf,
    /// Draw the second image of each pair from here instead (e.g. augmented anchors against the map).
    #[arg(long, value_name = "CSV|DIR")]
    pub with: Option<PathBuf>,
    /// What the label means.
    #[arg(long, value_enum, default_value = "room")]
    pub task: TaskArg,
    /// Share of pairs whose second image is from the first image's room (0 to 1).
    #[arg(long, default_value_t = 0.5, value_name = "P")]
    pub same: f64,
    /// Pairs per epoch (default: the number of images in --from, as the paper does).
    #[arg(long, value_name = "N")]
    pub count: Option<usize>,
    /// Epochs (each a different draw).
    #[arg(long, default_value_t = 1, value_name = "E")]
    pub epochs: u64,
    /// Seed.
    #[arg(long, default_value_t = 1, value_name = "S")]
    pub seed: u64,
    /// K_b in metres for the pose task (default: the building's, recorded in sets.json or unwrap.json
    /// beside --from or in a shard folder's materialize.json; else the largest distance between two images
    /// of the pools).
    #[arg(long, value_name = "M")]
    pub kb: Option<f64>,
    /// Allow pairing an image with itself.
    #[arg(long)]
    pub allow_self: bool,
    /// The pair list to write (CSV).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

/// Runs `pairs`.
pub fn run(args: &PairsArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let first = Pool::open(&args.from)?;
    let second = args.with.as_deref().map(Pool::open).transpose()?;
    let request = list::PairRequest {
        task: args.task.into(),
        same: args.same,
        kb: args.kb,
        count: args.count,
        seed: args.seed,
        allow_self: args.allow_self,
    };
    let list::Drawn { sampler, k_b_from } = request.sampler(&args.from, first, second)?;
    let k_b = sampler.config().k_b;
    let count = sampler.config().count;
    let summaries = list::write_pair_list(&sampler, args.epochs, &args.out, &global.bars())?;
    let expected = sampler.expected_same_share();
    if global.json {
        return crate::cli::print_json(&serde_json::json!({
            "out": args.out,
            "task": sampler.config().task,
            "same": args.same,
            "expected_same_share": expected,
            "lonely_images": sampler.lonely(),
            "k_b": k_b,
            "k_b_from": k_b_from,
            "first": { "origin": sampler.first().origin, "images": sampler.first().len(), "rooms": sampler.first().room_counts() },
            "second": { "origin": sampler.second().origin, "images": sampler.second().len(), "rooms": sampler.second().room_counts() },
            "seed": args.seed,
            "epochs": summaries,
        }));
    }
    if global.quiet {
        return Ok(());
    }
    let (a, b) = (sampler.first(), sampler.second());
    println!(
        "pairs: {} × {} epoch(s) → {} (task {}, seed {})",
        count,
        args.epochs,
        args.out.display(),
        sampler.config().task.as_str(),
        args.seed
    );
    println!(
        "  first image:  {} ({} images, {} rooms)",
        a.origin,
        a.len(),
        a.rooms.len()
    );
    if args.with.is_some() {
        println!(
            "  second image: {} ({} images, {} rooms)",
            b.origin,
            b.len(),
            b.rooms.len()
        );
    }
    if sampler.config().task == Task::Pose {
        println!("  K_b = {k_b} m ({k_b_from})");
    }
    for s in &summaries {
        println!(
            "  epoch {}: same-room share {:.4} ({} of {}; asked {}, expected {:.4})",
            s.epoch, s.same_room_share, s.same_room, s.pairs, args.same, expected
        );
    }
    if sampler.lonely() > 0 {
        let whom = if args.with.is_some() {
            format!("have no image of their room in {}", b.origin)
        } else {
            "are alone in their room".to_string()
        };
        println!(
            "  note: {} image(s) of {} {whom}, so their same-room draws became different-room pairs (hence the expected share)",
            sampler.lonely(),
            a.origin
        );
    }
    Ok(())
}
