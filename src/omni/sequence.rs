//! Calibrating a sequence (`coldforge calibrate`): pick frames spread over its omni images, estimate the
//! mirror holding the user's values fixed, refuse a low confidence, check the result against the frames,
//! find the robot's body.

use super::Calibration;
use super::calibrate::{self, Estimate};
use crate::{Error, Result};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// What to calibrate, and the values the user fixes.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// A sequence folder (holding `omni_cam/`) or a folder of omni JPEGs.
    pub dir: PathBuf,
    /// Frames to average, spread evenly over the sequence (at least 1).
    pub frames: usize,
    /// Panorama height the calibration unwraps to.
    pub height: u32,
    /// Panorama width.
    pub width: u32,
    /// Image angle of panorama column 0 (degrees).
    pub theta0_deg: f64,
    /// Centre x instead of the estimate.
    pub cx: Option<f64>,
    /// Centre y instead of the estimate.
    pub cy: Option<f64>,
    /// Inner radius instead of the estimate.
    pub r_inner: Option<f64>,
    /// Outer radius instead of the estimate.
    pub r_outer: Option<f64>,
    /// Look for the robot's body (panorama parts that never change) and record it as masks.
    pub masks: bool,
    /// Body threshold (grey-level standard deviation); None: 3 × the housing's noise, within 3..15.
    pub mask_threshold: Option<f64>,
    /// Write the calibration even when its confidence is below [`calibrate::MIN_CONFIDENCE`].
    pub accept_low_confidence: bool,
}

impl Options {
    /// Calibrate `frames` frames of `dir` at the panorama size 128 × 512, column 0 at 0°, estimating
    /// every value, with masks, refusing a low confidence (`coldforge calibrate`'s defaults).
    pub fn new(dir: PathBuf, frames: usize) -> Options {
        Options {
            dir,
            frames,
            height: 128,
            width: 512,
            masks: true,
            ..Options::default()
        }
    }
}

/// Frames needed to tell the robot's body (static) from the scene (moving).
pub const MASK_MIN_FRAMES: usize = 8;

/// A sequence's calibration and how it was reached.
#[derive(Debug, Clone)]
pub struct SequenceCalibration {
    /// The calibration to write.
    pub calibration: Calibration,
    /// The estimate behind it.
    pub estimate: Estimate,
    /// The frames' size (width, height).
    pub frame_size: (u32, u32),
    /// What the user should know about the result (e.g. masks skipped, a low confidence accepted).
    pub notes: Vec<String>,
}

/// The omni JPEGs of a sequence folder (or of a folder of images), sorted by name.
///
/// # Errors
/// An unreadable folder, or one without `.jpeg`/`.jpg` images.
pub fn omni_images(dir: &Path) -> Result<Vec<PathBuf>> {
    let omni = if dir.join("omni_cam").is_dir() {
        dir.join("omni_cam")
    } else {
        dir.to_path_buf()
    };
    let mut files: Vec<PathBuf> = std::fs::read_dir(&omni)
        .map_err(|e| Error::io(&omni, e).context("cannot read"))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .is_some_and(|x| x.eq_ignore_ascii_case("jpeg") || x.eq_ignore_ascii_case("jpg"))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(Error::invalid(format!(
            "{}: no .jpeg images (give a sequence folder holding omni_cam/, or a folder of omni images)",
            omni.display()
        )));
    }
    Ok(files)
}

/// Estimates the calibration of `o.dir`, holding the values the user gave.
///
/// # Errors
/// No frames, an image that does not decode, frames that show no mirror, a confidence below
/// [`calibrate::MIN_CONFIDENCE`] (unless accepted), given values that make the calibration unusable.
pub fn calibrate_sequence(o: &Options) -> Result<SequenceCalibration> {
    if o.frames == 0 {
        return Err(Error::invalid("⟨frames⟩ must be at least 1"));
    }
    let files = omni_images(&o.dir)?;
    let n = o.frames.min(files.len());
    let picked: Vec<&PathBuf> = (0..n).map(|k| &files[k * files.len() / n]).collect();
    let frames: Vec<image::GrayImage> = picked
        .par_iter()
        .map(|p| {
            crate::image_io::open_rgb(p)
                .map(|i| image::DynamicImage::ImageRgb8(i).to_luma8())
                .map_err(|e| Error::image(p, e))
        })
        .collect::<Result<_>>()?;
    let hints = calibrate::Hints {
        cx: o.cx,
        cy: o.cy,
        r_inner: o.r_inner,
        r_outer: o.r_outer,
    };
    let est = calibrate::estimate(&frames, &hints)
        .map_err(|e| e.context(format!("cannot calibrate {}", o.dir.display())))?;
    let mut notes = Vec::new();
    if est.confidence < calibrate::MIN_CONFIDENCE {
        let why = format!(
            "confidence {:.2} is below {:.2} (centre ({:.1}, {:.1}), radii {:.1} / {:.1} px; {})",
            est.confidence,
            calibrate::MIN_CONFIDENCE,
            est.cx,
            est.cy,
            est.r_inner,
            est.r_outer,
            est.figures()
        );
        if !o.accept_low_confidence {
            return Err(Error::invalid(format!(
                "cannot calibrate {}: {why}. Check that the frames show the whole mirror, sharp and not \
                 overexposed; give the values you know (⟨cx⟩ ⟨cy⟩ ⟨r_inner⟩ ⟨r_outer⟩: the rest is estimated \
                 around them); or pass ⟨accept_low_confidence⟩ to write it anyway (the file records the \
                 confidence and `unwrap` warns)",
                o.dir.display()
            )));
        }
        notes.push(format!("accepted although {why}"));
    }
    let mut calib = est.calibration(o.height, o.width);
    calib.theta0_deg = o.theta0_deg;
    let (w, h) = frames[0].dimensions();
    calib
        .validate(w, h)
        .map_err(|e| e.context("the calibration (with the values you gave) is not usable"))?;
    if o.masks && frames.len() < MASK_MIN_FRAMES {
        notes.push(format!(
            "no robot-body masks: telling the body from the scene needs at least {MASK_MIN_FRAMES} frames, \
             and {} were read",
            frames.len()
        ));
    } else if o.masks {
        let threshold = o
            .mask_threshold
            .unwrap_or_else(|| (3.0 * calibrate::housing_noise(&frames, &calib)).clamp(3.0, 15.0));
        calib.masks = calibrate::static_masks(&frames, &calib, threshold)?;
    }
    Ok(SequenceCalibration {
        calibration: calib,
        estimate: est,
        frame_size: (w, h),
        notes,
    })
}
