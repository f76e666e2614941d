//! One module per subcommand: its arguments (clap derive; the doc comments are the help), a call into the
//! library, and the printing of what it returns. No pipeline lives here.

pub mod apply;
pub mod bench;
pub mod calibrate;
pub mod demo;
pub mod experiment;
pub mod export;
pub mod get;
pub mod ingest;
pub mod localize;
pub mod materialize;
pub mod pairs;
pub mod preview;
pub mod sets;
pub mod synth;
pub mod train;
pub mod unwrap;
pub mod verify;

use crate::cli::{Cli, Command};

/// Runs the chosen subcommand.
pub fn run(cli: &Cli) -> anyhow::Result<()> {
    coldforge::simd::check_env()?;
    match &cli.command {
        Command::Synth(args) => synth::run(args, &cli.global),
        Command::Ingest(args) => ingest::run(args, &cli.global),
        Command::Sets(args) => sets::run(args, &cli.global),
        Command::Calibrate(args) => calibrate::run(args, &cli.global),
        Command::Unwrap(args) => unwrap::run(args, &cli.global),
        Command::Apply(args) => apply::run(args, &cli.global),
        Command::Preview(args) => preview::run(args, &cli.global),
        Command::Materialize(args) => materialize::run(args, &cli.global),
        Command::Pairs(args) => pairs::run(args, &cli.global),
        Command::Train(args) => train::run(args, &cli.global),
        Command::Evaluate(args) => train::run_evaluate(args, &cli.global),
        Command::Export(args) => export::run(args, &cli.global),
        Command::Localize(args) => localize::run(args, &cli.global),
        Command::Verify(args) => verify::run(args, &cli.global),
        Command::Get(args) => get::run(args, &cli.global),
        Command::Bench(args) => bench::run(args, &cli.global),
        Command::Demo(args) => demo::run(args, &cli.global),
        Command::Experiment(args) => experiment::run(args, &cli.global),
    }
}
