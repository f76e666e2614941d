//! `coldforge bench effects`: every effect on one panorama, one thread, the cost of the image copy before
//! each run measured alone and subtracted.

use super::{Timing, time};
use crate::augment::Recipe;
use crate::{Error, Result};
use serde::Serialize;
use std::path::PathBuf;

/// The recipes timed, one per effect (and the light shapes), with the paper's parameters.
pub const EFFECT_RECIPES: [&str; 11] = [
    "brightness(50)",
    "brightness(-50)",
    "contrast(1.35)",
    "equalize",
    "sharpen",
    "blur",
    "saturation(1.7)",
    "rotate(115)",
    "light(shape=circle, cx=100, cy=60, size=40, peak=160, sign=-1)",
    "light(shape=square, cx=510, cy=30, size=40, peak=100, sign=+1)",
    "light(shape=trapezoid, cx=300, cy=90, size=40, peak=160, sign=+1)",
];

/// The JPEG encode at the shards' default quality, of the same image every run (followed by the
/// build's encoder).
pub const JPEG_ITEM: &str = "jpeg(q95), the shards' encoder";

/// The last item: the same encode of [`TURNED_COPIES`] copies of the panorama, each turned by a
/// different number of columns, in turn: an image not coded just before, as in a shard (the
/// branch predictor and the caches have not just seen it: 7 % slower than the first item on an AMD
/// EPYC, and OpenCV's 12 %; docs/performance.md).
pub const JPEG_FRESH_ITEM: &str = "jpeg(q95) of 64 turned copies in turn";

/// The copies the last item cycles through (12.6 MB at 128 × 512: more than a core's caches).
pub const TURNED_COPIES: usize = 64;

/// What to time.
#[derive(Debug, Clone)]
pub struct Options {
    /// A panorama (None: the built-in synthetic one).
    pub image: Option<PathBuf>,
    /// Timed runs per effect.
    pub runs: usize,
    /// Write the panorama here as pano.png (for bench/effects_opencv.py).
    pub export: Option<PathBuf>,
}

/// The measured settings.
#[derive(Debug, Clone, Serialize)]
pub struct Settings {
    /// The panorama's name.
    pub source: String,
    /// Its height and width.
    pub size: [u32; 2],
    /// Threads (always 1).
    pub threads: usize,
    /// Timed runs per effect.
    pub runs: usize,
    /// Whether the copy's time was subtracted (always).
    pub copy_subtracted: bool,
}

/// `bench effects`'s report.
pub type Report = super::Report<Settings, Timing>;

/// The shards' JPEG encode at q95 of `images`, one a run in turn, as `item` followed by the build's
/// encoder.
///
/// # Errors
/// An encoder failure.
fn time_encode(item: &str, runs: usize, images: &[image::RgbImage]) -> Result<Timing> {
    let (mut next, mut failed) = (0, None);
    let mut timing = time(item, runs, || {
        next = (next + 1) % images.len();
        if let Err(e) = crate::image_io::encode_jpeg(&images[next], 95) {
            failed = Some(e);
        }
    });
    if let Some(e) = failed {
        return Err(e);
    }
    timing.item = format!("{item}: {}", crate::image_io::jpeg_encoder_name());
    Ok(timing)
}

/// Runs the benchmark.
///
/// # Errors
/// An unreadable image, an export that cannot be written.
pub fn run(o: &Options) -> Result<Report> {
    let (img, source) = super::inputs::panorama(o.image.as_deref())?;
    let mut items = Vec::new();
    let mut work = img.clone();
    for text in EFFECT_RECIPES {
        let recipe = Recipe::parse(text).map_err(|e| Error::invalid(e.to_string()))?;
        // In place on a copy refreshed each run, so every run starts from the same image; the copy's cost
        // is timed alone below and is not part of any effect.
        items.push(time(text, o.runs, || {
            work.copy_from_slice(&img);
            recipe.apply_mut(&mut work);
        }));
    }
    let copy = time("(copy of the image, included above)", o.runs, || {
        work.copy_from_slice(&img)
    });
    for t in &mut items {
        t.median_us = (t.median_us - copy.median_us).max(0.0);
        t.min_us = (t.min_us - copy.min_us).max(0.0);
    }
    items.push(copy);
    // The shards' JPEG encode (no copy: it only reads the image) of the same panorama every run, then
    // of turned copies in turn.
    items.push(time_encode(JPEG_ITEM, o.runs, std::slice::from_ref(&img))?);
    let copies: Vec<image::RgbImage> = (0..TURNED_COPIES as u32)
        .map(|k| crate::augment::geometric::roll(&img, k * 7919 % img.width()))
        .collect();
    items.push(time_encode(JPEG_FRESH_ITEM, o.runs, &copies)?);
    if let Some(dir) = &o.export {
        crate::files::create_dir(dir)?;
        crate::image_io::save_by_extension(&img, &dir.join("pano.png"))?;
    }
    Ok(Report {
        bench: "effects",
        settings: Settings {
            source,
            size: [img.height(), img.width()],
            threads: 1,
            runs: o.runs,
            copy_subtracted: true,
        },
        items,
    })
}
