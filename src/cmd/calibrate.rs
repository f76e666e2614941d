//! `coldforge calibrate`: estimate a sequence's mirror centre and radii.

use crate::cli::GlobalArgs;
use clap::Args;
use coldforge::omni::sequence;
use std::path::PathBuf;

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

/// Runs `calibrate`.
pub fn run(args: &CalibrateArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let (height, width) = crate::cli::args::parse_size(&args.size)?;
    let (calib, est, (w, h)) = sequence::calibrate_sequence(&sequence::Options {
        dir: args.seqdir.clone(),
        frames: args.frames,
        height,
        width,
        theta0_deg: args.theta0,
        cx: args.cx,
        cy: args.cy,
        r_inner: args.r_inner,
        r_outer: args.r_outer,
        masks: !args.no_masks,
        mask_threshold: args.mask_threshold,
    })?;
    calib.save(&args.out)?;
    if global.json {
        return crate::cli::print_json(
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
