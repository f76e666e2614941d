//! `coldforge materialize`: a plan × a set of panoramas → sharded archives.

use crate::cli::args::{CodecArg, ContainerArg, parse_worker_from};
use crate::cli::{GlobalArgs, print_json};
use anyhow::{Context, bail};
use clap::Args;
use coldforge::dataset;
use coldforge::dataset::write::{Request, materialize_request};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Materialize an augmented training set: every source panorama × every variant of the plan, written as
/// WebDataset shards (`NAME-000000.tar.zst`: per sample `KEY.<jpg|png|npy>`, `KEY.json` and `KEY.cls`,
/// each sample one zstd frame; or plain `NAME-000000.tar` with `--container tar`, plus a wids index
/// `shardindex.json`) and `index.json`. Samples are spread over shards by a seeded permutation. Deterministic for
/// a plan, seed and set; a killed run resumes (complete shards are kept); `--worker K/N` writes the shards
/// of worker K of N and `--merge` assembles the key table index.keys and index.json once all are there.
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
    /// Unwrap omni frames with this calibration (a frames or set manifest; refused with a manifest of
    /// panoramas, whose `panorama` column is used). Recorded in materialize.json by content.
    #[arg(long, value_name = "FILE")]
    pub calib: Option<PathBuf>,
    /// Image codec.
    #[arg(long, value_enum, default_value_t = CodecArg::Jpg)]
    pub codec: CodecArg,
    /// Shard container: per-sample zstd frames, or plain tar (for wids, DALI, `tar`; JPEG and PNG hardly
    /// compress, so it is about as small).
    #[arg(long, value_enum, default_value_t = ContainerArg::TarZst)]
    pub container: ContainerArg,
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
    /// Write only the shards of worker K of N (0-based), e.g. 0/4; `slurm` takes K and N from a Slurm job
    /// array's environment, `k8s/N` K from a Kubernetes Indexed Job's JOB_COMPLETION_INDEX.
    #[arg(long, value_name = "K/N|slurm|k8s/N", value_parser = crate::cli::args::worker_value)]
    pub worker: Option<String>,
    /// Assemble index.json from the shards in --out (after distributed workers).
    #[arg(long)]
    pub merge: bool,
}

/// What `--json` prints.
#[derive(Serialize)]
struct Summary<'a> {
    images_per_second: f64,
    out: &'a Path,
    report: dataset::MaterializeReport,
    samples: usize,
    seconds: f64,
    shards: usize,
}

/// The shard folder the arguments ask for (not `--merge`).
pub(crate) fn request(args: &MaterializeArgs) -> anyhow::Result<Request> {
    let (Some(plan), Some(set)) = (&args.plan, &args.set) else {
        bail!("give --plan and --set (or --merge)")
    };
    let worker = args
        .worker
        .as_deref()
        .map(|w| parse_worker_from(w, |name| std::env::var(name).ok()))
        .transpose()?
        .unwrap_or((0, 1));
    Ok(Request {
        plan: plan.clone(),
        set: set.clone(),
        calib: args.calib.clone(),
        out: args.out.clone(),
        name: args.name.clone(),
        seed: args.seed,
        codec: args.codec.into(),
        quality: args.quality,
        shard_size: args.shard_size,
        zstd_level: args.zstd_level,
        container: args.container.into(),
        worker,
    })
}

/// Runs `materialize`.
pub fn run(args: &MaterializeArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    if args.merge {
        let config = dataset::read_config(&args.out)
            .context("nothing to merge: no materialize.json (run the workers first)")?;
        let index = dataset::write_index(&args.out, &config)?;
        if global.json {
            return print_json(&serde_json::json!({
                "out": &args.out,
                "shards": index.shards.len(),
                "samples": index.total,
                "index": args.out.join("index.json"),
            }));
        }
        global.say(&format!(
            "merged {} shards, {} samples → {}",
            index.shards.len(),
            index.total,
            args.out.join("index.json").display()
        ));
        return Ok(());
    }
    let request = request(args)?;
    // Ctrl-C or SIGTERM: the shard in hand is finished, then the run stops (exit 1) and says to rerun.
    let stop = crate::cli::stop_on_signal();
    let done = materialize_request(&request, &global.bars(), &stop)?;
    for warning in &done.warnings {
        eprintln!("warning: {}", crate::cli::phrased(warning));
    }
    let (report, config) = (done.report, done.config);
    if report.interrupted {
        anyhow::bail!(
            "interrupted: {} shard(s) written now, {} kept; the other shards of {} are not written yet: rerun the same command to resume (complete shards are kept)",
            report.written,
            report.kept,
            args.out.display()
        );
    }
    let elapsed = started.elapsed().as_secs_f64();
    let rate = report.samples_written as f64 / elapsed.max(1e-9);
    if global.json {
        return print_json(&Summary {
            images_per_second: rate,
            out: &args.out,
            samples: config.total(),
            shards: config.shards(),
            seconds: elapsed,
            report,
        });
    }
    global.say(&format!(
        "{} sources × {} variants = {} samples in {} shards: {} shard(s) written, {} kept, in {elapsed:.1} s ({rate:.0} images/s){}",
        done.sources,
        config.plan.variants(),
        config.total(),
        config.shards(),
        report.written,
        report.kept,
        if report.indexed {
            format!("; index: {}", args.out.join("index.json").display())
        } else {
            "; index.json waits for the other workers (--merge)".into()
        }
    ));
    Ok(())
}
