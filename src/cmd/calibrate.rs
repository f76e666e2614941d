//! `coldforge calibrate`: estimate a sequence's mirror centre and radii.

use crate::cli::GlobalArgs;
use anyhow::{Context, bail};
use clap::Args;
use coldforge::omni::calibrate;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// Estimate the mirror of a sequence: its centre and inner and outer radii, from the mean of a sample of
/// its omni images (the mirror stays put while the scene moves), by a robust fit of two concentric
/// circles to the rims. Prints a confidence figure and refuses (exit 1) images that do not show a
/// mirror. Writes a calibration file (schemas/calibration.schema.json) for `coldforge unwrap`; any value
/// can be given by hand instead.
#[derive(Debug, Args)]
#[command(
    after_help = "Example:\n  coldforge calibrate building/cold-freiburg/part_a/seq2_cloudy3 --out calib.json\n  coldforge calibrate SEQDIR --out calib.json --cx 321.5   # keep the estimate, but fix cx"
)]
pub struct CalibrateArgs {
    /// A sequence folder (holding omni_cam/) or a folder of omni JPEGs.
    #[arg(value_name = "SEQDIR")]
    pub seqdir: PathBuf,
    /// The calibration file to write.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Frames to average, spread evenly over the sequence.
    #[arg(long, default_value_t = 40, value_name = "N")]
    pub frames: usize,
    /// Panorama size the calibration unwraps to.
    #[arg(long, default_value = "128x512", value_name = "HxW")]
    pub size: String,
    /// Image angle of panorama column 0 (degrees).
    #[arg(long, default_value_t = 0.0, value_name = "DEG")]
    pub theta0: f64,
    /// Use this centre x instead of the estimate.
    #[arg(long, value_name = "PX")]
    pub cx: Option<f64>,
    /// Use this centre y instead of the estimate.
    #[arg(long, value_name = "PX")]
    pub cy: Option<f64>,
    /// Use this inner radius instead of the estimate.
    #[arg(long, value_name = "PX")]
    pub r_inner: Option<f64>,
    /// Use this outer radius instead of the estimate.
    #[arg(long, value_name = "PX")]
    pub r_outer: Option<f64>,
    /// Do not look for the robot's body (parts of the panorama that never change); write no masks.
    #[arg(long)]
    pub no_masks: bool,
    /// A panorama pixel is part of the robot's body when its brightness varies by less than this
    /// standard deviation (grey levels) over the frames. Default: 3 × the sensor noise measured on the
    /// housing outside the mirror, within 3..15.
    #[arg(long, value_name = "STD")]
    pub mask_threshold: Option<f64>,
}

/// The omni JPEGs of a sequence folder (or of a folder of images), sorted by name.
pub fn omni_images(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let omni = if dir.join("omni_cam").is_dir() {
        dir.join("omni_cam")
    } else {
        dir.to_path_buf()
    };
    let mut files: Vec<PathBuf> = std::fs::read_dir(&omni)
        .with_context(|| format!("cannot read {}", omni.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .is_some_and(|x| x.eq_ignore_ascii_case("jpeg") || x.eq_ignore_ascii_case("jpg"))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        bail!(
            "{}: no .jpeg images (give a sequence folder holding omni_cam/, or a folder of omni images)",
            omni.display()
        );
    }
    Ok(files)
}

/// Runs `calibrate`.
pub fn run(args: &CalibrateArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let (height, width) = super::parse_size(&args.size)?;
    if args.frames == 0 {
        bail!("--frames must be at least 1");
    }
    let files = omni_images(&args.seqdir)?;
    let n = args.frames.min(files.len());
    let picked: Vec<&PathBuf> = (0..n).map(|k| &files[k * files.len() / n]).collect();
    let frames: Vec<image::GrayImage> = picked
        .par_iter()
        .map(|p| {
            image::open(p)
                .map(|i| i.to_luma8())
                .with_context(|| format!("cannot decode {}", p.display()))
        })
        .collect::<anyhow::Result<_>>()?;
    let est = calibrate::estimate(&frames)
        .with_context(|| format!("cannot calibrate {}", args.seqdir.display()))?;
    let mut calib = est.calibration(height, width);
    calib.theta0_deg = args.theta0;
    calib.cx = args.cx.unwrap_or(calib.cx);
    calib.cy = args.cy.unwrap_or(calib.cy);
    calib.r_inner = args.r_inner.unwrap_or(calib.r_inner);
    calib.r_outer = args.r_outer.unwrap_or(calib.r_outer);
    let (w, h) = frames[0].dimensions();
    calib
        .validate(w, h)
        .context("the calibration (with your overrides) is not usable")?;
    if !args.no_masks {
        let threshold = args
            .mask_threshold
            .unwrap_or_else(|| (3.0 * calibrate::housing_noise(&frames, &calib)).clamp(3.0, 15.0));
        calib.masks = calibrate::static_masks(&frames, &calib, threshold)?;
    }
    calib.save(&args.out)?;
    if global.json {
        return super::print_json(
            &serde_json::json!({ "calibration": calib, "estimate": est, "out": args.out }),
        );
    }
    if !global.quiet {
        println!(
            "mirror centre ({:.2}, {:.2}) px, radii {:.2} / {:.2} px, from {} frames of {}×{}",
            calib.cx, calib.cy, calib.r_inner, calib.r_outer, est.frames, w, h
        );
        println!(
            "confidence {:.2} (rays fitting {:.0} %, rim RMS {:.2} / {:.2} px, contrast {:.1}); wrote {}",
            est.confidence,
            est.inliers * 100.0,
            est.rms_inner,
            est.rms_outer,
            est.contrast,
            args.out.display()
        );
        for m in &calib.masks {
            println!(
                "robot body mask: columns {}..{}, rows {}..{}",
                m.x,
                m.x + m.w,
                m.y,
                m.y + m.h
            );
        }
    }
    Ok(())
}
