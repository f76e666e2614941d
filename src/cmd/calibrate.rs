//! `coldforge calibrate`: estimate a sequence's mirror centre and radii.

use crate::cli::GlobalArgs;
use clap::Args;
use coldforge::omni::sequence;
use std::path::PathBuf;

/// Estimate the mirror of a sequence: its centre and inner and outer radii, from the mean of a sample of
/// its omni images (the mirror stays put while the scene moves), by a robust fit of two concentric
/// circles to the rims. Any of --cx --cy --r-inner --r-outer is held fixed while the rest is estimated.
/// Prints a confidence figure; refuses (exit 1) images that do not show a mirror, and a confidence below
/// 0.5 unless --accept-low-confidence. Writes a calibration file (schemas/calibration.schema.json, the
/// confidence included) for `coldforge unwrap`.
#[derive(Debug, Args)]
#[command(
    after_help = "Example:\n  coldforge calibrate building/cold-freiburg/part_a/seq2_cloudy3 --out calib.json\n  coldforge calibrate SEQDIR --out calib.json --r-outer 600   # hold r_outer, estimate the rest"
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
    #[arg(long, default_value = "128x512", value_name = "HxW", value_parser = crate::cli::args::size_value)]
    pub size: String,
    /// Image angle of panorama column 0 (degrees).
    #[arg(long, default_value_t = 0.0, value_name = "DEG")]
    pub theta0: f64,
    /// Hold the centre x at this value (the rest is estimated around it).
    #[arg(long, value_name = "PX")]
    pub cx: Option<f64>,
    /// Hold the centre y at this value.
    #[arg(long, value_name = "PX")]
    pub cy: Option<f64>,
    /// Hold the inner radius (the camera's reflection) at this value.
    #[arg(long, value_name = "PX")]
    pub r_inner: Option<f64>,
    /// Hold the outer radius (the mirror's rim) at this value, e.g. when the rim runs out of the frame.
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
    /// Write the calibration even when its confidence is below 0.5 (the file records the confidence;
    /// `unwrap` warns).
    #[arg(long)]
    pub accept_low_confidence: bool,
}

/// Runs `calibrate`.
pub fn run(args: &CalibrateArgs, global: &GlobalArgs) -> anyhow::Result<()> {
    let (height, width) = crate::cli::args::parse_size(&args.size)?;
    let result = sequence::calibrate_sequence(&sequence::Options {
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
        accept_low_confidence: args.accept_low_confidence,
    })?;
    let (calib, est) = (&result.calibration, &result.estimate);
    calib.save(&args.out)?;
    for note in &result.notes {
        eprintln!("warning: {}", crate::cli::phrased(note));
    }
    if global.json {
        return crate::cli::print_json(&serde_json::json!({
            "calibration": calib,
            "estimate": est,
            "notes": result.notes,
            "out": args.out
        }));
    }
    if !global.quiet {
        let (w, h) = result.frame_size;
        println!(
            "mirror centre ({:.2}, {:.2}) px, radii {:.2} / {:.2} px, from {} frame(s) of {}×{}",
            calib.cx, calib.cy, calib.r_inner, calib.r_outer, est.frames, w, h
        );
        if !est.held.is_empty() {
            println!("held as given: {}", est.held.join(", "));
        }
        println!(
            "confidence {:.2} ({}); wrote {}",
            est.confidence,
            est.figures(),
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
