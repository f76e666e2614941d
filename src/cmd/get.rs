//! `coldforge get`: one sample of a shard folder, by key.

use crate::cli::GlobalArgs;
use anyhow::{Context, bail};
use clap::Args;
use coldforge::progress::Silent;
use coldforge::{dataset, shard};
use std::path::PathBuf;

/// Write one sample of a shard folder by key: its image as FILE and its metadata beside it
/// (FILE with the extension .json). Finds it in the key table (index.keys) and reads only that sample's
/// frame.
#[derive(Debug, Args)]
#[command(
    after_help = "Example:\n  coldforge get shards fr-a-seq2-cloudy3-00012-v117 --out sample.jpg"
)]
pub struct GetArgs {
    /// The shard folder.
    #[arg(value_name = "DIR")]
    pub dir: PathBuf,
    /// The sample's key.
    #[arg(value_name = "KEY")]
    pub key: String,
    /// Where to write the image (its metadata goes to the same name with .json).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Regenerate the sample from its source in this manifest (the one materialize read) and check that
    /// the result is the stored bytes.
    #[arg(long, value_name = "CSV")]
    pub regenerate: Option<PathBuf>,
    /// With --regenerate of a folder made from omni frames: the calibration materialize unwrapped
    /// them with (checked against the one materialize.json records).
    #[arg(long, value_name = "FILE", requires = "regenerate")]
    pub calib: Option<PathBuf>,
}

/// What `--json` prints.
#[derive(serde::Serialize)]
struct Summary<'a> {
    key: &'a str,
    image: &'a std::path::Path,
    metadata: &'a std::path::Path,
    bytes: usize,
    /// Whether --regenerate gave the stored bytes (None: not asked).
    regenerated_identical: Option<bool>,
}

/// Runs `get`.
pub fn run(args: &GetArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let table = dataset::KeyTable::open(&args.dir)?;
    table.check_out_path(&args.out)?;
    let (image, json) = table.read(&args.key)?;
    coldforge::files::write_atomic(&args.out, &image)?;
    let meta = args.out.with_extension("json");
    coldforge::files::write_atomic(&meta, &json)?;
    global.say(&format!(
        "{} → {} and {}",
        args.key,
        args.out.display(),
        meta.display()
    ));
    let mut regenerated = None;
    if let Some(set) = &args.regenerate {
        let meta: shard::SampleMeta =
            serde_json::from_slice(&json).context("the stored metadata does not parse")?;
        let sources = dataset::load_sources(set, args.calib.as_deref(), &Silent)?;
        let source = sources
            .iter()
            .find(|s| s.frame.key == meta.source)
            .with_context(|| format!("{}: no source `{}`", set.display(), meta.source))?;
        let config = dataset::read_config(&args.dir)?;
        let unwrapping = dataset::sources::unwrapping(set, args.calib.as_deref())?;
        if let (Some(there), Some(here)) = (&config.unwrap, &unwrapping) {
            let differences = there.differences(here);
            if !differences.is_empty() {
                bail!(
                    "{} was not made the way {} would make it: {}",
                    args.dir.display(),
                    set.display(),
                    differences.join("; ")
                );
            }
        }
        let again = dataset::regenerate(&config, source, meta.variant)?;
        if again != image {
            bail!(
                "regenerating {} from {} gives other bytes than the stored sample",
                args.key,
                set.display()
            );
        }
        global.say(&format!(
            "regenerated from {}: identical to the stored bytes ({} bytes)",
            set.display(),
            image.len()
        ));
        regenerated = Some(true);
    }
    if global.json {
        return crate::cli::print_json(&Summary {
            key: &args.key,
            image: &args.out,
            metadata: &meta,
            bytes: image.len(),
            regenerated_identical: regenerated,
        });
    }
    Ok(())
}
