//! `coldforge demo`: the pipeline on a small synthetic building (today: the synthetic building itself).

use crate::cli::GlobalArgs;
use clap::Args;
use coldforge::synth::{self, SynthOptions};
use std::path::PathBuf;
use std::time::Instant;

/// Run the pipeline on a small embedded synthetic building. The stages that exist today run: a
/// synthetic COLD building (2 % of the paper's sequence sizes) is rendered into DIR/building and
/// summarised. Later stages (ingest, unwrap, sets, augmentation, training, localization) join as they land.
#[derive(Debug, Args)]
#[command(
    after_help = "Example:\n  coldforge demo --out demo\n\nRerunning on the same folder reuses finished stages; --fresh starts over."
)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(long, value_name = "DIR", default_value = "coldforge-demo")]
    pub out: PathBuf,
    /// Share of the paper's sequence sizes for the demo building.
    #[arg(long, default_value_t = 0.02, value_name = "F")]
    pub scale: f64,
    /// Seed of the demo building.
    #[arg(long, default_value_t = synth::DEFAULT_SEED, value_name = "S")]
    pub seed: u64,
    /// Start over instead of reusing finished stages.
    #[arg(long)]
    pub fresh: bool,
}

/// Runs `demo`.
pub fn run(args: &DemoArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let opts = SynthOptions {
        out: args.out.join("building"),
        scale: args.scale,
        frames: None,
        seed: args.seed,
        mirror: None,
        force: true,
    };
    let truth_path = opts.out.join("synth.json");
    if truth_path.exists() && !args.fresh {
        if !global.quiet {
            println!(
                "stage synth: reusing {} (pass --fresh to render it again)",
                truth_path.display()
            );
        }
        return Ok(());
    }
    let started = Instant::now();
    if !global.quiet && !global.json {
        println!(
            "stage synth: rendering a synthetic COLD building at scale {}",
            args.scale
        );
    }
    let truth = super::synth::write_building(&opts, global)?;
    let elapsed = started.elapsed().as_secs_f64();
    super::synth::report(&truth, &opts, elapsed, global)?;
    if !global.quiet && !global.json {
        println!("stage synth: {elapsed:.1} s");
    }
    Ok(())
}
