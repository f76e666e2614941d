//! `coldforge ingest`: COLD sequence folders → frames.csv, rooms.csv, rejects.csv.

use crate::cli::GlobalArgs;

use clap::Args;
use coldforge::ingest::{self, Ingest};
use std::path::PathBuf;
use std::time::Instant;

/// Scan COLD sequence folders into manifests. Every folder under each ROOT whose name holds
/// `seq<N>_<cond><K>` (the original layout, a renamed folder such as `fr_seq2_cloudy3`, or a tar's
/// nested top folder) and has `omni_cam/` is read: each image's pose from its file name, its size from
/// its JPEG header, its room from `localization/places.lst`. Writes `frames.csv` (one row per frame),
/// `rooms.csv` (per sequence and room) and `rejects.csv` (every file or line left out, and why). Image
/// paths in the manifests are relative to --out.
#[derive(Debug, Args)]
#[command(
    after_help = "Example:\n  coldforge synth --out building --scale 0.05\n  coldforge ingest building --out manifests\n\n\
Frames written + rejected images = every file found in the omni_cam/ folders. With --strict, any reject is an\n\
error (exit 1) and no frames.csv is written."
)]
pub struct IngestArgs {
    /// Folders to scan (searched recursively).
    #[arg(required = true, value_name = "ROOT")]
    pub roots: Vec<PathBuf>,
    /// Output folder for the manifests.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Treat any reject as an error.
    #[arg(long)]
    pub strict: bool,
}

/// Runs `ingest`.
pub fn run(args: &IngestArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    let result = ingest::ingest_into(&args.roots, &args.out, args.strict, &global.bars())?;
    report(&result, args, started.elapsed().as_secs_f64(), global)
}

/// Prints the summary table (or JSON).
pub fn report(
    result: &Ingest,
    args: &IngestArgs,
    elapsed: f64,
    global: &GlobalArgs,
) -> anyhow::Result<()> {
    let image_rejects = result.rejects.iter().filter(|r| r.is_image_file).count();
    // A sequence that gave no frame is said loudly (on stderr, whatever the output form).
    for warning in result.warnings(&args.out) {
        eprintln!("warning: {warning}");
    }
    if global.json {
        return crate::cli::print_json(&serde_json::json!({
            "out": args.out,
            "files_found": result.files_found,
            "frames": result.frames.len(),
            "rejected_files": image_rejects,
            "other_problems": result.rejects.len() - image_rejects,
            "sequences": result.sequences,
            "seconds": elapsed,
        }));
    }
    if global.quiet {
        return Ok(());
    }
    // Name columns by sequence alone unless several labs or parts are mixed.
    let mixed = result
        .sequences
        .iter()
        .any(|s| (&s.lab, &s.part) != (&result.sequences[0].lab, &result.sequences[0].part));
    let columns: Vec<_> = result
        .sequences
        .iter()
        .map(|s| (label(s, mixed), s.rooms.clone()))
        .collect();
    println!(
        "{}",
        coldforge::report::room_table(&columns, &coldforge::cold::FREIBURG_A_ROOMS)
    );
    println!(
        "{} frames from {} files in {} sequence(s) in {elapsed:.2} s; {image_rejects} file(s) rejected, {} other problem(s) (see {})",
        result.frames.len(),
        result.files_found,
        result.sequences.len(),
        result.rejects.len() - image_rejects,
        args.out.join("rejects.csv").display()
    );
    println!(
        "wrote {}, {}",
        args.out.join("frames.csv").display(),
        args.out.join("rooms.csv").display()
    );
    Ok(())
}

fn label(s: &ingest::SequenceSummary, mixed: bool) -> String {
    if mixed {
        format!("{}{}", ingest::key_prefix(&s.lab, &s.part), s.seq)
    } else {
        s.seq.clone()
    }
}
