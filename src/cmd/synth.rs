//! `coldforge synth`: render a synthetic building in the COLD layout.

use crate::cli::GlobalArgs;
use anyhow::{Context, bail};
use clap::Args;
use coldforge::synth::{self, SynthOptions, SynthTruth, camera::Mirror};
use std::path::PathBuf;
use std::time::Instant;

/// Render a synthetic COLD-Freiburg part A building: six sequences of path 2 (cloudy, night, sunny),
/// 640×480 catadioptric JPEGs named by their pose, `places.lst` room labels, and `synth.json` with the
/// ground truth (the true mirror calibration, the floor plan, K_b, the seed).
#[derive(Debug, Args)]
#[command(
    after_help = "Example:\n  coldforge synth --out building --scale 0.05\n\n\
Writes building/cold-freiburg/part_a/seq2_cloudy3/omni_cam/t<time>_x<x>_y<y>_a<yaw>.jpeg, …/localization/places.lst,\n\
and building/synth.json. The same seed gives byte-identical files, whatever --threads is."
)]
pub struct SynthArgs {
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Share of the paper's sequence sizes: 1.0 writes 2778 + 2900 + 2808 + 2595 + 2707 + 2114 frames.
    #[arg(long, default_value_t = 1.0, value_name = "F")]
    pub scale: f64,
    /// Frames per sequence (overrides --scale).
    #[arg(long, value_name = "N")]
    pub frames: Option<usize>,
    /// Seed of the mirror placement, path offsets, timing and noise.
    #[arg(long, default_value_t = synth::DEFAULT_SEED, value_name = "S")]
    pub seed: u64,
    /// Place the mirror yourself instead of drawing it from the seed: centre x, centre y, inner and outer
    /// radius in pixels, e.g. `331.5,228,40,200`.
    #[arg(long, value_name = "CX,CY,RIN,ROUT")]
    pub mirror: Option<String>,
    /// Replace a building already in --out.
    #[arg(long)]
    pub force: bool,
}

fn parse_mirror(text: &str) -> anyhow::Result<Mirror> {
    let v: Vec<f64> = text
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--mirror `{text}`: expected four numbers CX,CY,RIN,ROUT"))?;
    let [cx, cy, r_inner, r_outer] = v[..] else {
        bail!(
            "--mirror `{text}`: expected four numbers CX,CY,RIN,ROUT, got {}",
            v.len()
        );
    };
    Ok(Mirror {
        cx,
        cy,
        r_inner,
        r_outer,
    })
}

/// Runs `synth`.
pub fn run(args: &SynthArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let opts = SynthOptions {
        out: args.out.clone(),
        scale: args.scale,
        frames: args.frames,
        seed: args.seed,
        mirror: args.mirror.as_deref().map(parse_mirror).transpose()?,
        force: args.force,
    };
    let started = Instant::now();
    let truth = synth::synthesize(&opts, &global.bars()).with_context(|| {
        format!(
            "cannot write the synthetic building to {}",
            opts.out.display()
        )
    })?;
    let elapsed = started.elapsed().as_secs_f64();
    report(&truth, &opts, elapsed, global)
}

/// Prints the summary: a table of frames per room and sequence, or JSON.
pub fn report(
    truth: &SynthTruth,
    opts: &SynthOptions,
    elapsed: f64,
    global: &GlobalArgs,
) -> anyhow::Result<()> {
    let total: usize = truth.sequences.iter().map(|s| s.frames).sum();
    if global.json {
        return crate::cli::print_json(&serde_json::json!({
            "out": opts.out,
            "seed": truth.seed,
            "frames": total,
            "bytes": truth.sequences.iter().map(|s| s.bytes).sum::<u64>(),
            "k_b": truth.k_b,
            "camera": truth.camera,
            "sequences": truth.sequences,
            "seconds": elapsed,
        }));
    }
    if global.quiet {
        return Ok(());
    }
    println!("{}", room_table(truth));
    println!(
        "wrote {total} frames in {elapsed:.1} s ({:.0} frames/s) to {}",
        total as f64 / elapsed.max(1e-9),
        opts.out
            .join(synth::LAB_PART.0)
            .join(synth::LAB_PART.1)
            .display()
    );
    println!(
        "ground truth: {} (mirror centre {:.2}, {:.2}; radii {:.2} / {:.2} px; K_b = {:.2} m; seed {})",
        opts.out.join("synth.json").display(),
        truth.camera.cx,
        truth.camera.cy,
        truth.camera.r_inner,
        truth.camera.r_outer,
        truth.k_b,
        truth.seed
    );
    Ok(())
}

/// Frames per room (rows) and sequence (columns), like the paper's dataset table.
pub fn room_table(truth: &SynthTruth) -> String {
    let columns: Vec<_> = truth
        .sequences
        .iter()
        .map(|s| (s.name.clone(), s.rooms.clone()))
        .collect();
    coldforge::report::room_table(&columns, &coldforge::cold::FREIBURG_A_ROOMS)
}
