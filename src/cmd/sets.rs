//! `coldforge sets`: the paper's training, map and test sets (or a user's) from a frames manifest.

use crate::cli::GlobalArgs;
use anyhow::bail;
use clap::Args;
use coldforge::sets::{self, Definition, Summary};
use std::path::PathBuf;

/// Build experimental sets from a frames manifest. The `paper` preset gives the sets of Cabrera et al.
/// (COLD-Freiburg part A, path 2): training1 (cloudy3 + night1 + sunny3), map (every 5th cloudy3 frame in
/// time order), test1_cloudy (cloudy2), test2_night (night2), test3_sunny (sunny2) and test4 (tests 1–3).
/// Each set is written as NAME.csv (the frames columns plus `set`); sets.json gives the counts per set and
/// room and K_b, the largest distance between two frames of the building.
#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  coldforge sets --manifests manifests --preset paper --out sets\n  coldforge sets --manifests manifests --definition my-sets.json --out sets\n\n\
A definition file is JSON (schemas/setdef.schema.json); src/sets/paper.json is the paper preset, a starting point."
)]
pub struct SetsArgs {
    /// Folder holding frames.csv (from `coldforge ingest`).
    #[arg(long, value_name = "DIR")]
    pub manifests: PathBuf,
    /// A built-in set definition.
    #[arg(
        long,
        value_name = "NAME",
        conflicts_with = "definition",
        required_unless_present = "definition"
    )]
    pub preset: Option<String>,
    /// A set definition file (JSON).
    #[arg(long, value_name = "FILE")]
    pub definition: Option<PathBuf>,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Runs `sets`.
pub fn run(args: &SetsArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let summary = sets::write_sets(&definition(args)?, &args.manifests, &args.out)?;
    report(&summary, args, global)
}

/// The definition the arguments name.
fn definition(args: &SetsArgs) -> anyhow::Result<Definition> {
    Ok(match (&args.preset, &args.definition) {
        (_, Some(file)) => Definition::load(file)?,
        (Some(name), None) => Definition::preset(name)?,
        (None, None) => bail!("give --preset paper or --definition FILE"),
    })
}

/// Prints the summary table (or JSON).
pub fn report(summary: &Summary, args: &SetsArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    if global.json {
        return crate::cli::print_json(&summary);
    }
    if !global.quiet {
        let columns: Vec<_> = summary
            .sets
            .iter()
            .map(|s| (s.name.clone(), s.rooms.clone()))
            .collect();
        println!(
            "{}",
            coldforge::report::room_table(&columns, &coldforge::cold::FREIBURG_A_ROOMS)
        );
        println!(
            "K_b = {:.2} m over {} frames of the building",
            summary.k_b, summary.k_b_frames
        );
        println!(
            "wrote {} set(s) and sets.json to {}",
            summary.sets.len(),
            args.out.display()
        );
    }
    Ok(())
}
