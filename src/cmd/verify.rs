//! `coldforge verify`: check a shard folder against its index.

use crate::cli::GlobalArgs;
use clap::Args;
use coldforge::dataset;
use std::path::PathBuf;

/// Check every shard of a folder against its index.json: present, size and SHA-256, sample counts; every
/// sample's zstd frame decompresses (its checksum catches a flipped byte), its members are KEY.<ext> and
/// KEY.json, its image decodes and its metadata matches the schema. Reports every problem with the shard
/// and key; exit 3 if there is any (1 when the folder or its index cannot be read).
#[derive(Debug, Args)]
#[command(after_help = "Example:\n  coldforge verify shards")]
pub struct VerifyArgs {
    /// The shard folder.
    #[arg(value_name = "DIR")]
    pub dir: PathBuf,
}

/// Runs `verify`.
pub fn run(args: &VerifyArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let index = dataset::read_index(&args.dir)?;
    let problems = dataset::verify(&args.dir, &index, &global.bars());
    if global.json {
        crate::cli::print_json(
            &serde_json::json!({ "shards": index.shards.len(), "samples": index.total, "problems": problems }),
        )?;
    } else {
        for p in &problems {
            eprintln!(
                "{}{}: {}",
                p.shard,
                p.key.as_ref().map(|k| format!(" {k}")).unwrap_or_default(),
                p.problem
            );
        }
        if !global.quiet && problems.is_empty() {
            println!(
                "{}: {} shards, {} samples, all verified",
                args.dir.display(),
                index.shards.len(),
                index.total
            );
        }
    }
    if !problems.is_empty() {
        return Err(crate::cli::Exit {
            code: crate::cli::EXIT_DAMAGE,
            message: format!(
                "{}: {} problem(s) found (listed above)",
                args.dir.display(),
                problems.len()
            ),
        }
        .into());
    }
    Ok(())
}
