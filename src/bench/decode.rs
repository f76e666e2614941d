//! `coldforge bench decode`: JPEG decoding, one thread, side by side on the same bytes: coldforge's
//! decoder (libjpeg-turbo's pixels), the image crate's (zune-jpeg, which coldforge used before) and, in
//! the `turbojpeg` build, libjpeg-turbo itself; each decode is compared with coldforge's, pixel by pixel.

use crate::{Error, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// What to decode.
#[derive(Debug, Clone)]
pub struct Options {
    /// A shard folder of JPEG samples (None: the built-in panorama, turned by a different number of
    /// columns for each sample, encoded as shards encode it).
    pub data: Option<PathBuf>,
    /// Samples (spread evenly over the folder's keys).
    pub samples: usize,
    /// Timed runs over all the samples (after one warm-up).
    pub runs: usize,
}

/// One decoder.
#[derive(Debug, Clone, Serialize)]
pub struct Item {
    /// The decoder.
    pub decoder: String,
    /// Median time of one image (µs).
    pub us_per_image: f64,
    /// Images per second at that time.
    pub images_per_s: f64,
    /// This decoder's time over coldforge's.
    pub time_vs_coldforge: f64,
    /// Samples it decodes to exactly coldforge's pixels.
    pub identical_samples: usize,
    /// The largest difference from coldforge's pixels, in levels.
    pub max_difference: u8,
}

/// The measured settings.
#[derive(Debug, Clone, Serialize)]
pub struct Settings {
    /// What was decoded.
    pub source: String,
    /// Samples.
    pub samples: usize,
    /// Their size, width × height.
    pub size: [u32; 2],
    /// Their mean size in bytes.
    pub mean_bytes: f64,
    /// Timed runs.
    pub runs: usize,
    /// Threads (always 1).
    pub threads: usize,
}

/// `bench decode`'s report.
pub type Report = super::Report<Settings, Item>;

type Decoder = fn(&[u8]) -> std::result::Result<image::RgbImage, String>;

fn coldforge(bytes: &[u8]) -> std::result::Result<image::RgbImage, String> {
    crate::image_io::decode_jpeg(bytes).map_err(String::from)
}

fn image_crate(bytes: &[u8]) -> std::result::Result<image::RgbImage, String> {
    image::load_from_memory_with_format(bytes, image::ImageFormat::Jpeg)
        .map(|i| i.to_rgb8())
        .map_err(|e| e.to_string())
}

#[cfg(feature = "turbojpeg")]
fn libjpeg_turbo(bytes: &[u8]) -> std::result::Result<image::RgbImage, String> {
    let i = turbojpeg::decompress(bytes, turbojpeg::PixelFormat::RGB).map_err(|e| e.to_string())?;
    image::RgbImage::from_raw(i.width as u32, i.height as u32, i.pixels)
        .ok_or_else(|| "libjpeg-turbo gave a buffer of another size".to_string())
}

/// The samples' bytes and what they are.
fn samples(o: &Options) -> Result<(Vec<Vec<u8>>, String)> {
    let n = o.samples.max(1);
    match &o.data {
        Some(dir) => {
            let table = crate::dataset::keys::KeyTable::open(dir)?;
            if table.header().codec != crate::shard::Codec::Jpg {
                return Err(Error::invalid(format!(
                    "{}: its samples are not JPEG (codec {}): give a folder materialized with --codec jpg",
                    dir.display(),
                    table.header().codec.ext()
                )));
            }
            let keys = crate::dataset::read_config(dir)?.keys();
            let step = (keys.len() / n).max(1);
            let bytes = keys
                .iter()
                .step_by(step)
                .take(n)
                .map(|k| table.read(k).map(|(b, _)| b))
                .collect::<Result<Vec<_>>>()?;
            Ok((
                bytes,
                format!("{}: {} JPEG samples", dir.display(), keys.len()),
            ))
        }
        None => {
            let (pano, name) = super::inputs::panorama(None)?;
            // `coldforge materialize`'s default quality.
            let quality = 95;
            let bytes = (0..n)
                .map(|i| {
                    let roll = (i as u32 * 37) % pano.width();
                    crate::image_io::encode_jpeg_rolled(&pano, roll, quality)
                })
                .collect::<Result<Vec<_>>>()?;
            Ok((bytes, format!("{name}, turned, at quality {quality}")))
        }
    }
}

/// Runs the benchmark.
///
/// # Errors
/// An unreadable folder, one of other samples than JPEG, a sample a decoder refuses.
pub fn run(o: &Options) -> Result<Report> {
    let (files, source) = samples(o)?;
    let decoders: &[(&str, Decoder)] = &[
        ("coldforge", coldforge),
        ("image crate (zune-jpeg)", image_crate),
        #[cfg(feature = "turbojpeg")]
        ("libjpeg-turbo (system library)", libjpeg_turbo),
    ];
    let reference: Vec<image::RgbImage> = files
        .iter()
        .map(|b| coldforge(b))
        .collect::<std::result::Result<_, _>>()
        .map_err(|e| Error::damaged(Path::new(&source), e))?;
    let mut items = Vec::new();
    let mut base_us = f64::NAN;
    for &(name, decode) in decoders {
        let (mut identical, mut max_difference) = (0, 0u8);
        for (bytes, want) in files.iter().zip(&reference) {
            let got = decode(bytes).map_err(|e| Error::invalid(format!("{name}: {e}")))?;
            let worst = got
                .as_raw()
                .iter()
                .zip(want.as_raw())
                .map(|(a, b)| a.abs_diff(*b))
                .max()
                .unwrap_or(0);
            identical += usize::from(worst == 0 && got.dimensions() == want.dimensions());
            max_difference = max_difference.max(worst);
        }
        let t = super::time(name, o.runs, || {
            for bytes in &files {
                std::hint::black_box(decode(bytes).ok());
            }
        });
        let us = t.median_us / files.len() as f64;
        if base_us.is_nan() {
            base_us = us;
        }
        items.push(Item {
            decoder: name.to_string(),
            us_per_image: us,
            images_per_s: 1e6 / us,
            time_vs_coldforge: us / base_us,
            identical_samples: identical,
            max_difference,
        });
    }
    let size = reference[0].dimensions();
    Ok(Report {
        bench: "decode",
        settings: Settings {
            source,
            samples: files.len(),
            size: [size.0, size.1],
            mean_bytes: files.iter().map(Vec::len).sum::<usize>() as f64 / files.len() as f64,
            runs: o.runs,
            threads: 1,
        },
        items,
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_decoder_is_timed_and_compared() {
        let r = super::run(&super::Options {
            data: None,
            samples: 3,
            runs: 1,
        })
        .unwrap();
        assert_eq!(r.settings.samples, 3);
        assert_eq!(r.items[0].identical_samples, 3);
        assert_eq!(r.items[0].max_difference, 0);
        // zune-jpeg rounds otherwise: a few levels, not more.
        assert!(
            (1..=8).contains(&r.items[1].max_difference),
            "{:?}",
            r.items[1]
        );
    }
}
