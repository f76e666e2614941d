//! `coldforge ingest`: COLD sequence folders → frames.csv, rooms.csv, rejects.csv.

use crate::cli::GlobalArgs;
use anyhow::{Context, bail};
use clap::Args;
use coldforge::ingest::{self, Ingest};
use coldforge::manifest;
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
    let result = execute(args, global)?;
    report(&result, args, started.elapsed().as_secs_f64(), global)
}

/// Ingests and writes the manifests (no summary); shared with `demo`.
pub fn execute(args: &IngestArgs, global: &GlobalArgs) -> anyhow::Result<Ingest> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let bar = coldforge::progress::bar(0, "ingest", global.quiet);
    let result = ingest::ingest(&args.roots, &args.out, &bar)?;
    bar.finish_and_clear();
    write_rejects(&args.out, &result)?;
    if result.sequences.is_empty() {
        bail!(
            "no COLD sequence found under {}: expected folders named like seq2_cloudy3 holding omni_cam/ (see rejects.csv for what was found)",
            args.roots
                .iter()
                .map(|r| r.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if args.strict && !result.rejects.is_empty() {
        let first: Vec<String> = result
            .rejects
            .iter()
            .take(5)
            .map(|r| format!("  {}: {}", r.file, r.reason))
            .collect();
        bail!(
            "--strict: {} reject(s), the first:\n{}\nall are in {}; no frames.csv was written",
            result.rejects.len(),
            first.join("\n"),
            args.out.join("rejects.csv").display()
        );
    }
    manifest::write_frames(&args.out.join("frames.csv"), &result.frames, None)?;
    manifest::write_csv(
        &args.out.join("rooms.csv"),
        &ingest::ROOM_COLUMNS,
        ingest::room_rows(&result.frames),
    )?;
    Ok(result)
}

fn write_rejects(out: &std::path::Path, result: &Ingest) -> anyhow::Result<()> {
    manifest::write_csv(
        &out.join("rejects.csv"),
        &["file", "reason"],
        result
            .rejects
            .iter()
            .map(|r| [r.file.as_str(), r.reason.as_str()]),
    )?;
    Ok(())
}

/// Prints the summary table (or JSON).
pub fn report(
    result: &Ingest,
    args: &IngestArgs,
    elapsed: f64,
    global: &GlobalArgs,
) -> anyhow::Result<()> {
    let image_rejects = result.rejects.iter().filter(|r| r.is_image_file).count();
    if global.json {
        return super::print_json(&serde_json::json!({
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
