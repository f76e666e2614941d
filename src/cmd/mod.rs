//! One module per subcommand: argument handling, I/O and reporting over the library.

pub mod demo;
pub mod ingest;
pub mod sets;
pub mod synth;

use crate::cli::{Cli, Command};

/// Runs the chosen subcommand.
pub fn run(cli: &Cli) -> anyhow::Result<()> {
    match &cli.command {
        Command::Synth(args) => synth::run(args, &cli.global),
        Command::Ingest(args) => ingest::run(args, &cli.global),
        Command::Sets(args) => sets::run(args, &cli.global),
        Command::Demo(args) => demo::run(args, &cli.global),
    }
}

/// Prints `value` as pretty JSON on stdout.
pub fn print_json<T: serde::Serialize>(value: &T) -> anyhow::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    serde_json::to_writer_pretty(&mut out, value)?;
    writeln!(out)?;
    Ok(())
}
