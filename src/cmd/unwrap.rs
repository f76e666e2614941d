//! `coldforge unwrap`: omni images → panoramas (PNG), with a panorama manifest.

use crate::cli::args::{FilterArg, parse_size};
use crate::cli::{GlobalArgs, print_json};
use anyhow::bail;
use clap::Args;
use coldforge::omni::Calibration;
use coldforge::omni::batch::{self, Inputs, Options};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Unwrap omni images into panoramas with a calibration (from `coldforge calibrate`, or the `camera` of a
/// synth.json). From a manifest (frames or set CSV) it writes DIR/<key>.png and DIR/panoramas.csv — the
/// manifest's columns plus `panorama`; from image paths it writes DIR/<name>.png. The sampling map is
/// computed once and applied to every image in parallel. Existing panoramas are kept unless --force.
#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  coldforge unwrap --manifest sets/map.csv --calib calib.json --out panoramas\n  coldforge unwrap --calib calib.json --out p --filter area frame1.jpeg frame2.jpeg"
)]
pub struct UnwrapArgs {
    /// A frames or set manifest whose images to unwrap.
    #[arg(long, value_name = "CSV", conflicts_with = "images")]
    pub manifest: Option<PathBuf>,
    /// Images to unwrap (instead of --manifest).
    #[arg(value_name = "IMAGE")]
    pub images: Vec<PathBuf>,
    /// The calibration.
    #[arg(long, value_name = "FILE")]
    pub calib: PathBuf,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Panorama size, overriding the calibration's.
    #[arg(long, value_name = "HxW", value_parser = crate::cli::args::size_value)]
    pub size: Option<String>,
    /// Sampling filter.
    #[arg(long, value_enum, default_value_t = FilterArg::Bilinear)]
    pub filter: FilterArg,
    /// Paint the calibration's mask rectangles (the robot's body) black.
    #[arg(long)]
    pub apply_masks: bool,
    /// Rewrite panoramas that already exist.
    #[arg(long)]
    pub force: bool,
}

/// What `--json` prints.
#[derive(Serialize)]
struct Summary<'a> {
    calibration: &'a Calibration,
    failed: usize,
    out: &'a Path,
    seconds: f64,
    skipped: usize,
    written: usize,
}

/// Runs `unwrap`.
pub fn run(args: &UnwrapArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    let mut calib = Calibration::load(&args.calib)?;
    if let Some(warning) = calib.low_confidence_warning(&args.calib) {
        eprintln!("warning: {}", crate::cli::phrased(&warning));
    }
    if let Some(size) = &args.size {
        let (h, w) = parse_size(size)?;
        calib = calib.resized(h, w);
    }
    let inputs = match &args.manifest {
        Some(csv) => Inputs::Manifest(csv.clone()),
        None if args.images.is_empty() => bail!("give --manifest CSV or image paths"),
        None => Inputs::Images(args.images.clone()),
    };
    let options = Options {
        inputs,
        calib,
        calib_path: args.calib.clone(),
        filter: args.filter.into(),
        apply_masks: args.apply_masks,
        force: args.force,
        out: args.out.clone(),
    };
    let report = batch::unwrap_all(&options, &global.bars())?;
    let elapsed = started.elapsed().as_secs_f64();
    if global.json {
        print_json(&Summary {
            calibration: &options.calib,
            failed: report.failed,
            out: &args.out,
            seconds: elapsed,
            skipped: report.skipped,
            written: report.written,
        })?;
    } else {
        global.say(&format!(
            "{} panorama(s) {}×{} written, {} already there, {} failed, in {elapsed:.1} s → {}",
            report.written,
            options.calib.height,
            options.calib.width,
            report.skipped,
            report.failed,
            args.out.display()
        ));
    }
    if let Some((file, reason)) = &report.first_failure {
        bail!(
            "{} image(s) could not be unwrapped (listed in {}), the first: {}: {reason}",
            report.failed,
            args.out.join("rejects.csv").display(),
            file.display()
        );
    }
    Ok(())
}
