//! One module per subcommand: argument handling, I/O and reporting over the library.

pub mod apply;
pub mod bench;
pub mod calibrate;
pub mod classify;
pub mod demo;
pub mod demo_report;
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
        Command::Localize(args) => localize::run(args, &cli.global),
        Command::Verify(args) => verify::run(args, &cli.global),
        Command::Get(args) => get::run(args, &cli.global),
        Command::Bench(args) => bench::run(args, &cli.global),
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

/// Parses a panorama size `HxW` (e.g. `128x512`) into (height, width).
pub fn parse_size(text: &str) -> anyhow::Result<(u32, u32)> {
    let parse = || -> Option<(u32, u32)> {
        let (h, w) = text.split_once(['x', 'X'])?;
        let (h, w) = (h.trim().parse().ok()?, w.trim().parse().ok()?);
        (h >= 1 && w >= 2).then_some((h, w))
    };
    parse().ok_or_else(|| {
        anyhow::anyhow!(
            "size `{text}`: expected HEIGHTxWIDTH, e.g. 128x512 (height ≥ 1, width ≥ 2)"
        )
    })
}
