//! `coldforge materialize`: a plan × a set of panoramas → sharded archives.

use crate::cli::GlobalArgs;
use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use coldforge::manifest;
use coldforge::materialize::{self, Config, Source};
use coldforge::omni::{Calibration, Filter, UnwrapMap, unwrap};
use coldforge::plan::Plan;
use coldforge::shard::Codec;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Materialize an augmented training set: every source panorama × every variant of the plan, written as
/// WebDataset shards (`NAME-000000.tar.zst`: per sample `KEY.<jpg|png|npy>` + `KEY.json`, each sample one
/// zstd frame) and `index.json`. Samples are spread over shards by a seeded permutation. Deterministic for
/// a plan, seed and set; a killed run resumes (complete shards are kept); `--worker K/N` writes the shards
/// of worker K of N and `--merge` assembles index.json once all are there.
#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  coldforge materialize --plan paper --set panoramas/panoramas.csv --out shards\n  coldforge materialize --plan paper --set panoramas.csv --out shards --worker 0/4   # on 4 machines\n  coldforge materialize --merge --out shards\n\nSources: a panorama manifest from `coldforge unwrap` (column `panorama`), or a frames/set manifest of omni\nframes with --calib (unwrapped on the fly)."
)]
pub struct MaterializeArgs {
    /// The plan: `paper` (352 variants per source) or a plan file (JSON).
    #[arg(long, value_name = "paper|FILE", required_unless_present = "merge")]
    pub plan: Option<String>,
    /// The source manifest.
    #[arg(long, value_name = "CSV", required_unless_present = "merge")]
    pub set: Option<PathBuf>,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Unwrap omni frames with this calibration (when the manifest has no `panorama` column).
    #[arg(long, value_name = "FILE")]
    pub calib: Option<PathBuf>,
    /// Image codec.
    #[arg(long, value_enum, default_value_t = CodecArg::Jpg)]
    pub codec: CodecArg,
    /// JPEG quality.
    #[arg(long, default_value_t = 95, value_name = "Q", value_parser = clap::value_parser!(u8).range(1..=100))]
    pub quality: u8,
    /// Samples per shard.
    #[arg(long, default_value_t = 4096, value_name = "N")]
    pub shard_size: usize,
    /// Plan seed.
    #[arg(long, default_value_t = 1, value_name = "S")]
    pub seed: u64,
    /// Shard name prefix.
    #[arg(long, default_value = "train", value_name = "NAME")]
    pub name: String,
    /// zstd level of the sample frames.
    #[arg(long, default_value_t = 3, value_name = "L")]
    pub zstd_level: i32,
    /// Write only the shards of worker K of N (0-based), e.g. 0/4.
    #[arg(long, value_name = "K/N")]
    pub worker: Option<String>,
    /// Assemble index.json from the shards in --out (after distributed workers).
    #[arg(long)]
    pub merge: bool,
}

/// The codec.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum CodecArg {
    /// JPEG.
    Jpg,
    /// PNG.
    Png,
    /// Raw uint8 NumPy arrays.
    Npy,
}

fn parse_worker(text: &str) -> anyhow::Result<(usize, usize)> {
    let parsed = text.split_once('/').and_then(|(k, n)| {
        Some((
            k.trim().parse::<usize>().ok()?,
            n.trim().parse::<usize>().ok()?,
        ))
    });
    match parsed {
        Some((k, n)) if n >= 1 && k < n => Ok((k, n)),
        _ => bail!("--worker `{text}`: expected K/N with 0 ≤ K < N, e.g. 0/4"),
    }
}

/// Loads the sources: decoded panoramas (or omni frames unwrapped with `calib`).
pub fn load_sources(
    set: &Path,
    calib: Option<&Path>,
    global: &GlobalArgs,
) -> anyhow::Result<Vec<Source>> {
    let dir = set.parent().unwrap_or(Path::new("."));
    let (frames, extra) = manifest::read_frames_with(set, &["set", "panorama"])?;
    if frames.is_empty() {
        bail!("{}: the manifest has no rows", set.display());
    }
    let has_pano = extra.iter().all(|e| !e[1].is_empty());
    let map = match (has_pano, calib) {
        (true, _) => None,
        (false, Some(c)) => {
            let calib = Calibration::load(c)?;
            let first = manifest::resolve(&frames[0].file, dir);
            let (w, h) = image::image_dimensions(&first)
                .with_context(|| format!("cannot read {}", first.display()))?;
            Some(UnwrapMap::new(&calib, w, h, Filter::Area)?)
        }
        (false, None) => bail!(
            "{}: no `panorama` column; unwrap the frames first (`coldforge unwrap`) or give --calib",
            set.display()
        ),
    };
    let bar = coldforge::progress::bar(frames.len() as u64, "sources", global.quiet);
    let sources = frames
        .par_iter()
        .zip(extra.par_iter())
        .map(|(f, e)| {
            let path = if map.is_some() {
                manifest::resolve(&f.file, dir)
            } else {
                dir.join(&e[1])
            };
            let img = image::open(&path)
                .with_context(|| format!("cannot read source {} (key {})", path.display(), f.key))?
                .to_rgb8();
            let image = match &map {
                Some(m) if img.dimensions() == m.source_dimensions() => unwrap(&img, m),
                Some(_) => bail!(
                    "{}: {}×{}, not the size of the other frames",
                    path.display(),
                    img.width(),
                    img.height()
                ),
                None => img,
            };
            bar.inc(1);
            Ok(Source {
                frame: f.clone(),
                set: e[0].clone(),
                image,
            })
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    bar.finish_and_clear();
    Ok(sources)
}

/// Runs `materialize`.
pub fn run(args: &MaterializeArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    if args.merge {
        let config = materialize::read_config(&args.out)
            .context("nothing to merge: no materialize.json (run the workers first)")?;
        let index = materialize::write_index(&args.out, &config)?;
        if !global.quiet {
            println!(
                "merged {} shards, {} samples → {}",
                index.shards.len(),
                index.total,
                args.out.join("index.json").display()
            );
        }
        return Ok(());
    }
    let (Some(plan_arg), Some(set)) = (&args.plan, &args.set) else {
        bail!("give --plan and --set (or --merge)")
    };
    let plan = if Path::new(plan_arg).is_file() {
        Plan::load(Path::new(plan_arg))?
    } else {
        Plan::preset(plan_arg)?
    };
    if args.shard_size == 0 {
        bail!("--shard-size must be at least 1");
    }
    if !coldforge::manifest::is_valid_key(&args.name) {
        bail!("--name `{}`: use only a-z, 0-9, `_` and `-`", args.name);
    }
    let worker = args
        .worker
        .as_deref()
        .map(parse_worker)
        .transpose()?
        .unwrap_or((0, 1));
    let sources = load_sources(set, args.calib.as_deref(), global)?;
    let config = Config {
        format: "coldforge-shards/1".into(),
        name: args.name.clone(),
        plan,
        seed: args.seed,
        codec: match args.codec {
            CodecArg::Jpg => Codec::Jpg,
            CodecArg::Png => Codec::Png,
            CodecArg::Npy => Codec::Npy,
        },
        quality: args.quality,
        encoder: coldforge::shard::jpeg_encoder_name().into(),
        shard_size: args.shard_size,
        zstd_level: args.zstd_level,
        sources: sources.iter().map(|s| s.frame.key.clone()).collect(),
    };
    // Sample numbers are u32 (the shard order of 977,856 samples is 4 MB, not 8).
    if u32::try_from(config.total()).is_err() {
        bail!(
            "{} sources × {} variants is {} samples, more than {} in one dataset: split the set",
            config.sources.len(),
            config.plan.variants(),
            config.total(),
            u32::MAX
        );
    }
    let bar = coldforge::progress::bar(0, "materialize", global.quiet);
    let report = materialize::materialize(&args.out, &config, &sources, worker, &bar)?;
    bar.finish_and_clear();
    let elapsed = started.elapsed().as_secs_f64();
    if global.json {
        return super::print_json(&serde_json::json!({
            "out": args.out, "report": report, "samples": config.total(), "shards": config.shards(),
            "seconds": elapsed, "images_per_second": report.samples_written as f64 / elapsed.max(1e-9),
        }));
    }
    if !global.quiet {
        println!(
            "{} sources × {} variants = {} samples in {} shards: {} shard(s) written, {} kept, in {elapsed:.1} s ({:.0} images/s){}",
            sources.len(),
            config.plan.variants(),
            config.total(),
            config.shards(),
            report.written,
            report.kept,
            report.samples_written as f64 / elapsed.max(1e-9),
            if report.indexed {
                format!("; index: {}", args.out.join("index.json").display())
            } else {
                "; index.json waits for the other workers (--merge)".into()
            }
        );
    }
    Ok(())
}
