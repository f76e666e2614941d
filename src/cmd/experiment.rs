//! `coldforge experiment`: the paper's experiments on a building (`coldforge::experiment` holds the
//! cells, their reuse and the report); this file parses, runs and prints the tables.

use crate::cli::{GlobalArgs, print_json, print_rows};
use clap::Args;
use coldforge::experiment::{self, Layout};
use std::path::PathBuf;

/// Run a grid of the paper's experiments on a building: every cell an ordinary train + evaluate run
/// folder under OUT/runs (one `localize` over all of them and HOG and gist), reused on a rerun, so a
/// killed experiment resumes. Writes OUT/experiment.json, OUT/tables.md (the paper's tables, ours beside
/// the paper's figures) and OUT/report.html.
#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  coldforge synth --out building --scale 0.1\n  coldforge experiment --building building --table comparison --out exp\n  coldforge experiment --building building --table ratios --table margin --budget 30 --out exp\n\nTables: comparison, ratios, augmentation, architectures, batch, heads, margin, pool, all."
)]
pub struct ExperimentArgs {
    /// The building: a COLD tree (`coldforge synth --out DIR` writes one).
    #[arg(long, value_name = "DIR")]
    pub building: PathBuf,
    /// The tables to run (repeat, or separate with commas).
    #[arg(long, value_name = "NAME", value_delimiter = ',', required = true)]
    pub table: Vec<String>,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Minutes the whole experiment may take: picks the epochs (unless --epochs is given) and the input
    /// (unless --input is given) from one timed training step per network, printed before it starts.
    #[arg(long, value_name = "MINUTES")]
    pub budget: Option<f64>,
    /// Seed of every stage.
    #[arg(long, default_value_t = 2009, value_name = "S")]
    pub seed: u64,
    /// The plan training set 2 is materialized with (a preset name or a plan file).
    #[arg(long, default_value = "small", value_name = "PLAN")]
    pub plan: String,
    /// How every cell trains.
    #[command(flatten)]
    pub recipe: crate::cli::args::RecipeArgs,
    /// Start over instead of reusing finished cells.
    #[arg(long)]
    pub fresh: bool,
}

/// Runs `experiment`.
pub fn run(args: &ExperimentArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let options = experiment::Options {
        layout: Layout {
            out: args.out.clone(),
            building: args.building.clone(),
            seed: args.seed,
        },
        tables: experiment::parse_tables(&args.table)?,
        recipe: args.recipe.recipe(args.seed)?,
        budget_minutes: args.budget,
        epochs_given: args.budget.is_none() || args.recipe.epochs.is_some(),
        input_given: args.budget.is_none() || args.recipe.input.is_some(),
        plan: args.plan.clone(),
        fresh: args.fresh,
    };
    let report = experiment::run(
        &options,
        &mut |step| super::demo::run_step(step, global),
        &crate::cli::steps::command_line,
        &|line| global.say(line),
    )?;
    if global.json {
        return print_json(&report);
    }
    if !global.quiet {
        println!();
        for line in report.preamble() {
            println!("{line}");
        }
        for t in &report.tables {
            println!("\n{}", t.table.name());
            print_rows(&report.table_rows(t));
            if t.table == experiment::PaperTable::Comparison {
                for line in report.standing() {
                    println!("{line}");
                }
            }
        }
        println!(
            "\nwritten: {} · {} · {}",
            args.out.join("experiment.json").display(),
            args.out.join("tables.md").display(),
            args.out.join("report.html").display()
        );
    }
    Ok(())
}
