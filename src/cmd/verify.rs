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
        // One line per shard: its own problems, then how many samples are damaged and the first.
        for (shard, of_shard) in group_by_shard(&problems) {
            let (whole, samples): (Vec<&dataset::Problem>, Vec<&dataset::Problem>) =
                of_shard.iter().partition(|p| p.key.is_none());
            for p in &whole {
                eprintln!("{shard}: {}", p.problem);
            }
            if let Some(first) = samples.first() {
                eprintln!(
                    "{shard}: {} damaged sample(s), the first {}: {}",
                    samples.len(),
                    first.key.as_deref().unwrap_or_default(),
                    first.problem
                );
            }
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
                "{}: {} problem(s) found in {} file(s) ({})",
                args.dir.display(),
                problems.len(),
                group_by_shard(&problems).len(),
                if global.json {
                    "listed in the JSON"
                } else {
                    "listed above; --json lists every sample"
                }
            ),
        }
        .into());
    }
    Ok(())
}

/// The problems per shard, in the order the shards were first named.
fn group_by_shard(problems: &[dataset::Problem]) -> Vec<(&str, Vec<&dataset::Problem>)> {
    let mut groups: Vec<(&str, Vec<&dataset::Problem>)> = Vec::new();
    for p in problems {
        match groups.iter_mut().find(|(s, _)| *s == p.shard) {
            Some((_, list)) => list.push(p),
            None => groups.push((&p.shard, vec![p])),
        }
    }
    groups
}
