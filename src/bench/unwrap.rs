//! `coldforge bench unwrap`: JPEG decode of the source, building the sampling map, applying it (bilinear
//! and area), and the PNG encode of the panorama, one thread.

use super::{Timing, time};
use crate::omni::{Calibration, Filter, UnwrapMap, calibrate, unwrap_into};
use crate::{Error, Result};
use serde::Serialize;
use std::path::PathBuf;

/// What to time.
#[derive(Debug, Clone)]
pub struct Options {
    /// An omni JPEG (None: the built-in synthetic frame).
    pub image: Option<PathBuf>,
    /// Its calibration (None: estimated from the image; for the built-in frame, its true mirror).
    pub calib: Option<PathBuf>,
    /// Timed runs per item.
    pub runs: usize,
    /// Write the source, the calibration and the bilinear panorama here (for bench/unwrap_opencv.py).
    pub export: Option<PathBuf>,
}

/// Average taps per panorama pixel of each filter.
#[derive(Debug, Clone, Serialize)]
pub struct Taps {
    /// Bilinear.
    pub bilinear: f64,
    /// Area.
    pub area: f64,
}

/// The measured settings.
#[derive(Debug, Clone, Serialize)]
pub struct Settings {
    /// The source image's name.
    pub source: String,
    /// Its width and height.
    pub source_size: [u32; 2],
    /// The panorama's height and width.
    pub panorama_size: [u32; 2],
    /// Threads (always 1).
    pub threads: usize,
    /// Timed runs per item.
    pub runs: usize,
    /// Average taps per pixel.
    pub taps_per_pixel: Taps,
}

/// `bench unwrap`'s report.
pub type Report = super::Report<Settings, Timing>;

/// Runs the benchmark.
///
/// # Errors
/// An unreadable image or calibration, a calibration that does not fit, an export that cannot be written.
pub fn run(o: &Options) -> Result<Report> {
    let (jpeg, calib, source) = match &o.image {
        Some(path) => {
            let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
            let calib = match &o.calib {
                Some(c) => Calibration::load(c)?,
                None => {
                    let rgb =
                        crate::image_io::decode_image(&bytes).map_err(|e| Error::image(path, e))?;
                    let grey = image::DynamicImage::ImageRgb8(rgb).to_luma8();
                    let est = calibrate::estimate(&[grey], &calibrate::Hints::default())?;
                    if est.confidence < calibrate::MIN_CONFIDENCE {
                        return Err(Error::invalid(format!(
                            "{}: the mirror estimated from this one frame has confidence {:.2} (below {:.2}; {}): give its calibration with ⟨calib⟩",
                            path.display(),
                            est.confidence,
                            calibrate::MIN_CONFIDENCE,
                            est.figures()
                        )));
                    }
                    est.calibration(128, 512)
                }
            };
            (bytes, calib, path.display().to_string())
        }
        None => {
            let (bytes, calib) = super::inputs::builtin_frame()?;
            let calib = match &o.calib {
                Some(c) => Calibration::load(c)?,
                None => calib,
            };
            (bytes, calib, "built-in synthetic frame".to_string())
        }
    };
    let decode = || crate::image_io::decode_jpeg(&jpeg);
    let src = decode()
        .map_err(|e| Error::image(&source, format!("cannot decode the source JPEG: {e}")))?;
    let (w, h) = src.dimensions();
    let mut items: Vec<Timing> = vec![time("jpeg decode (coldforge)", o.runs, decode)];
    let build_runs = (o.runs / 30).max(3);
    items.push(time("map build, bilinear", build_runs, || {
        UnwrapMap::new(&calib, w, h, Filter::Bilinear)
    }));
    items.push(time("map build, area", build_runs, || {
        UnwrapMap::new(&calib, w, h, Filter::Area)
    }));
    let mut out = image::RgbImage::new(calib.width, calib.height);
    let mut taps = Vec::new();
    for (name, filter) in [
        ("unwrap, bilinear", Filter::Bilinear),
        ("unwrap, area", Filter::Area),
    ] {
        let map = UnwrapMap::new(&calib, w, h, filter)?;
        taps.push(map.mean_taps());
        items.push(time(name, o.runs, || unwrap_into(&src, &map, &mut out)));
    }
    let map = UnwrapMap::new(&calib, w, h, Filter::Bilinear)?;
    unwrap_into(&src, &map, &mut out);
    items.push(time("png encode of the panorama", o.runs.min(100), || {
        let mut buf = std::io::Cursor::new(Vec::new());
        out.write_to(&mut buf, image::ImageFormat::Png)
            .map(|_| buf.into_inner().len())
    }));
    if let Some(dir) = &o.export {
        crate::files::create_dir(dir)?;
        crate::files::write_atomic(&dir.join("source.jpeg"), &jpeg)?;
        calib.save(&dir.join("calib.json"))?;
        crate::image_io::save_by_extension(&out, &dir.join("pano_bilinear.png"))?;
    }
    Ok(Report {
        bench: "unwrap",
        settings: Settings {
            source,
            source_size: [w, h],
            panorama_size: [calib.height, calib.width],
            threads: 1,
            runs: o.runs,
            taps_per_pixel: Taps {
                bilinear: taps[0],
                area: taps[1],
            },
        },
        items,
    })
}
