//! The command line's contact with the library: its shape (clap derive: the global options and one
//! variant per subcommand), the mirrors of library values and the argument parsers (`args`), the progress
//! bars (`progress`) and JSON output. Command files (`cmd/`) take everything CLI-shaped from here.

pub mod args;
pub mod progress;
pub mod steps;

use crate::cmd;
use clap::{Args, Parser, Subcommand};

/// coldforge: omnidirectional robot-image datasets — COLD ingest, unwrapping, augmentation, shards,
/// Siamese training and localization.
#[derive(Debug, Parser)]
#[command(name = "coldforge", version, propagate_version = true)]
#[command(
    after_help = "Start with `coldforge demo`: the whole pipeline on a small synthetic building."
)]
pub struct Cli {
    /// Options every subcommand takes.
    #[command(flatten)]
    pub global: GlobalArgs,
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// Options shared by every subcommand.
#[derive(Debug, Clone, Args)]
pub struct GlobalArgs {
    /// Worker threads for parallel work (default: all cores). Outputs do not depend on it.
    #[arg(long, global = true, value_name = "N")]
    pub threads: Option<usize>,
    /// No progress bars and no summary table (errors are still printed).
    #[arg(long, short, global = true)]
    pub quiet: bool,
    /// Print the summary as JSON on stdout, for programs.
    #[arg(long, global = true)]
    pub json: bool,
    /// When stderr is not a terminal (a job's log), one progress line every SECS seconds instead of a bar.
    #[arg(long, global = true, value_name = "SECS", default_value_t = 30.0, value_parser = progress::parse_every)]
    pub progress_every: f64,
}

impl GlobalArgs {
    /// Progress for the library to report to: a bar on a terminal, plain lines every `--progress-every`
    /// seconds otherwise, nothing with `--quiet`.
    pub fn bars(&self) -> progress::Bars {
        progress::Bars::new(self.quiet, self.progress_every)
    }

    /// Prints `message` unless `--quiet`: on stdout, or on stderr with `--json` (stdout is the JSON's).
    pub fn say(&self, message: &str) {
        let message = phrased(message);
        match (self.quiet, self.json) {
            (true, _) => {}
            (false, false) => println!("{message}"),
            (false, true) => eprintln!("{message}"),
        }
    }
}

/// The exit code of a usage error (clap's convention): a wrong option or value, before any work.
pub const EXIT_USAGE: u8 = 2;

/// The exit code of `verify` when it found damage (the run itself worked).
pub const EXIT_DAMAGE: u8 = 3;

/// An error that ends the process with `code` instead of 1 (README, "Exit codes").
#[derive(Debug)]
pub struct Exit {
    /// The process's exit code.
    pub code: u8,
    /// What is printed after `coldforge: `.
    pub message: String,
}

impl std::fmt::Display for Exit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for Exit {}

/// A library setting as its flag: `max_memory` → `--max-memory`.
pub fn flag(setting: &str) -> String {
    format!("--{}", setting.replace('_', "-"))
}

/// A library text (a message, warning or note) with every setting it names written as its flag.
pub fn phrased(text: &str) -> String {
    coldforge::error::phrase_settings(text, &flag)
}

/// A library or command error's message as the command line prints it ([`error_message`]).
pub fn message(e: impl Into<anyhow::Error>) -> String {
    error_message(&e.into())
}

/// An error's message as the command line prints it: the chain of what was being done, each
/// library error with its settings written as flags.
pub fn error_message(err: &anyhow::Error) -> String {
    err.chain()
        .map(|cause| match cause.downcast_ref::<coldforge::Error>() {
            Some(e) => e.render(&flag),
            None => phrased(&cause.to_string()),
        })
        .collect::<Vec<_>>()
        .join(": ")
}

/// The process's stop flag, once [`stop_on_signal`] has installed it.
static STOP: std::sync::OnceLock<std::sync::Arc<std::sync::atomic::AtomicBool>> =
    std::sync::OnceLock::new();

/// Whether a signal has asked this process to stop (never, before [`stop_on_signal`] was called).
pub fn stop_requested() -> bool {
    STOP.get()
        .is_some_and(|s| s.load(std::sync::atomic::Ordering::SeqCst))
}

/// A flag set by the first SIGINT (Ctrl-C), SIGTERM (a scheduler's stop: a Slurm time limit, a
/// Kubernetes eviction) or SIGHUP, for long work to stop cleanly at its next safe point; a second signal
/// ends the process at once (exit 130). One handler and one flag per process: the demo runs materialize
/// and train in one process, and both stop on it.
pub fn stop_on_signal() -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    Arc::clone(STOP.get_or_init(|| {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        // Fails only if a handler is already set, which nothing else in the binary does.
        let _ = ctrlc::set_handler(move || {
            if flag.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
        });
        stop
    }))
}

/// Prints `value` as pretty JSON on stdout.
pub fn print_json<T: serde::Serialize>(value: &T) -> anyhow::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    serde_json::to_writer_pretty(&mut out, value)?;
    writeln!(out)?;
    Ok(())
}

/// Prints rows as a Markdown table: the first is the header; a row of `---` cells is the separator.
pub fn print_rows(rows: &[Vec<String>]) {
    for row in rows {
        if row.iter().all(|c| c == "---") {
            println!("|{}", "---|".repeat(row.len()));
        } else {
            println!("| {} |", row.join(" | "));
        }
    }
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Render a synthetic building in the COLD layout (omni images, places.lst, poses in names).
    Synth(cmd::synth::SynthArgs),
    /// Scan COLD sequence folders into frames, rooms and rejects manifests.
    Ingest(cmd::ingest::IngestArgs),
    /// Build the paper's training, map and test sets (or your own) from a frames manifest.
    Sets(cmd::sets::SetsArgs),
    /// Estimate a sequence's mirror centre and radii (writes a calibration file).
    Calibrate(cmd::calibrate::CalibrateArgs),
    /// Unwrap omni images into panoramas.
    Unwrap(cmd::unwrap::UnwrapArgs),
    /// Apply a recipe of effects to one image.
    Apply(cmd::apply::ApplyArgs),
    /// A labelled contact sheet of every effect on one image.
    Preview(cmd::preview::PreviewArgs),
    /// Plan × set → sharded training archives.
    Materialize(cmd::materialize::MaterializeArgs),
    /// Sample labelled image pairs (room or pose task) into a pair list.
    Pairs(cmd::pairs::PairsArgs),
    /// Train the Siamese network (burn, on the CPU).
    Train(cmd::train::TrainArgs),
    /// Room-discrimination accuracy of a trained model on a pair list.
    Evaluate(cmd::train::EvaluateArgs),
    /// A trained model as safetensors + an architecture file, for PyTorch (`coldforge.load_torch`).
    Export(cmd::export::ExportArgs),
    /// Global localization of test sets against the visual map (models and HOG/gist baselines).
    Localize(cmd::localize::LocalizeArgs),
    /// Check a shard folder against its index.
    Verify(cmd::verify::VerifyArgs),
    /// Write one sample of a shard folder by key.
    Get(cmd::get::GetArgs),
    /// Built-in benchmarks (median µs per item on one thread).
    Bench(cmd::bench::BenchArgs),
    /// Run the pipeline on a small synthetic building (the main job).
    Demo(cmd::demo::DemoArgs),
    /// Run the paper's experiments on a building and write its tables with our figures.
    Experiment(cmd::experiment::ExperimentArgs),
}
