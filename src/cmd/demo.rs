//! `coldforge demo`: the whole pipeline on a small synthetic building (`coldforge::demo` holds the stages
//! and the report); this file gives it the way to run one step (with this process's progress bars and
//! stop flag) and the command line of each (`cli::steps`), and prints the paper-style tables.

use crate::cli::{GlobalArgs, print_json, print_rows};
use clap::Args;
use coldforge::demo::{self, Facts, Options, report, shell_line};
use coldforge::pipeline::Step;
use coldforge::synth;
use std::path::PathBuf;

/// Run the whole pipeline on a small synthetic building (10 % of the paper's sequence sizes by default):
/// synth → ingest → sets (the paper's, plus training set 2's source) → calibrate → unwrap → effects →
/// materialize (seq2_cloudy3 × the 12-variant `small` plan, verified) → pairs (room-discrimination test
/// pairs) → train (Simple 1 at 32×128, pose task, on the shards) → evaluate → localize (the model, HOG and
/// gist on the cloudy, night and sunny test sets) → report.html. Each stage prints its time; the run ends
/// with the paper-style tables. Results are synthetic, not COLD results.
#[derive(Debug, Args)]
#[command(
    after_help = "Example:\n  coldforge demo --out demo\n\nRerunning on the same folder reuses finished stages; --fresh starts over. DIR/commands.sh holds every stage's command."
)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(long, value_name = "DIR", default_value = "coldforge-demo")]
    pub out: PathBuf,
    /// Share of the paper's sequence sizes for the demo building (0.1: 56 map and 742 test images).
    #[arg(long, default_value_t = 0.1, value_name = "F")]
    pub scale: f64,
    /// Seed of the demo building and of every later stage.
    #[arg(long, default_value_t = synth::DEFAULT_SEED, value_name = "S")]
    pub seed: u64,
    /// How the comparison table's networks train.
    #[command(flatten)]
    pub recipe: crate::cli::args::RecipeArgs,
    /// Start over instead of reusing finished stages.
    #[arg(long)]
    pub fresh: bool,
}

/// Runs one step of a pipeline in this process, with the progress bars and the stop flag every
/// command has: a signal stops a long step (materialize, train) at its next safe point, and the pipeline
/// after the step in hand, saying to rerun.
pub(crate) fn run_step(step: &Step, global: &GlobalArgs) -> coldforge::Result<()> {
    let stop = crate::cli::stop_on_signal();
    for warning in step.run(&global.bars(), &stop)? {
        eprintln!("warning: {}", crate::cli::phrased(&warning));
    }
    if crate::cli::stop_requested() {
        return Err(coldforge::Error::interrupted(format!(
            "interrupted during `{}`; rerun the same command to go on (finished stages are kept)",
            shell_line(&crate::cli::steps::command_line(step))
        )));
    }
    Ok(())
}

/// Runs `demo`.
pub fn run(args: &DemoArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let options = Options {
        out: args.out.clone(),
        scale: args.scale,
        seed: args.seed,
        recipe: args.recipe.recipe(args.seed)?,
        fresh: args.fresh,
    };
    let facts = demo::run(
        &options,
        &mut |step| run_step(step, global),
        &crate::cli::steps::command_line,
        &|line| global.say(line),
    )?;
    if global.json {
        return print_json(&facts);
    }
    if !global.quiet {
        print_summary(&facts);
    }
    Ok(())
}

/// The paper-style tables: the sets, room discrimination, localization error per lighting condition.
fn print_summary(f: &Facts) {
    println!(
        "\n=== summary (synthetic building, scale {}: not COLD results) ===",
        f.scale
    );
    println!("\nimages per set");
    print_rows(&report::set_rows(&f.sets));
    let r = &f.eval.result;
    println!(
        "\nroom discrimination ({} same-room and {} different-room test pairs)",
        r.same_pairs, r.different_pairs
    );
    print_rows(&r.table_rows(f.config.model.arch.name()));
    println!("ROC AUC {:.4}", r.roc_auc);
    println!("\nmean localization error (the paper's comparison table)");
    print_rows(&report::localization_rows(&f.localize));
    for line in f.experiment.standing() {
        println!("{line}");
    }
    println!("\nstage times");
    for s in &f.stages {
        println!(
            "  {:<12} {}",
            s.name,
            s.seconds
                .map_or("reused".to_string(), |t| format!("{t:.1} s"))
        );
    }
    println!(
        "\ndemo: {:.1} s in all; report: {} · commands: {}",
        f.total_s,
        f.out.join("report.html").display(),
        f.out.join("commands.sh").display()
    );
}

#[cfg(test)]
mod tests {
    use crate::cli::Cli;
    use clap::Parser;

    #[test]
    fn the_demo_command_parses() {
        let cli = Cli::try_parse_from(["coldforge", "demo", "--out", "d"]).unwrap();
        assert!(matches!(cli.command, crate::cli::Command::Demo(_)));
    }
}
