//! The source images of a dataset: panoramas of a panorama manifest, or omni frames of a frames or set
//! manifest unwrapped on the fly with a calibration — listed here, read when a shard needs them.

use super::{Source, SourceImage};
use crate::manifest;
use crate::omni::batch::Unwrapping;
use crate::omni::{Calibration, Filter, FrameUnwrapper};
use crate::progress::Progress;
use crate::{Error, Result};
use rayon::prelude::*;
use std::path::Path;
use std::sync::Arc;

/// How the pixels of `set`'s sources are made, for the dataset's config: by `calib` (area filter, no
/// masks: how [`load_sources`] unwraps omni frames), or as the `unwrap.json` beside a panorama manifest
/// records (None when none is there).
///
/// # Errors
/// An unreadable calibration or `unwrap.json`.
pub fn unwrapping(set: &Path, calib: Option<&Path>) -> Result<Option<Unwrapping>> {
    match calib {
        Some(c) => Ok(Some(Unwrapping::of(
            &Calibration::load(c)?,
            Filter::Area,
            false,
        ))),
        None => Ok(crate::omni::batch::provenance_beside(set)?.map(|p| p.unwrapping())),
    }
}

/// The sources of `set`: its `panorama` column's images, or (without one) its omni frames unwrapped
/// with the calibration file `calib` (area filter). Reads the manifest and checks that every image file
/// is there; the pixels are read when a shard needs them ([`Source::load`]).
///
/// # Errors
/// An empty or bad manifest, omni frames without a calibration (or a first frame it cannot unwrap), an
/// image file that is missing.
pub fn load_sources(
    set: &Path,
    calib: Option<&Path>,
    progress: &dyn Progress,
) -> Result<Vec<Source>> {
    let dir = set.parent().unwrap_or(Path::new("."));
    let (frames, extra) = manifest::read_frames_with(set, &["set", "panorama"])?;
    if frames.is_empty() {
        return Err(Error::invalid(format!(
            "{}: the manifest has no rows",
            set.display()
        )));
    }
    let has_pano = extra.iter().all(|e| !e[1].is_empty());
    let unwrapper = match (has_pano, calib) {
        (true, Some(c)) => {
            return Err(Error::invalid(format!(
                "{}: the manifest's `panorama` column names panoramas already unwrapped, so the calibration {} would not be used: drop it, or give the frames or set manifest the panoramas were made from",
                set.display(),
                c.display()
            )));
        }
        (true, None) => None,
        (false, Some(c)) => {
            let u = FrameUnwrapper::new(Calibration::load(c)?, Filter::Area);
            // The map is built for the first frame's size, whichever thread reads a frame first.
            u.prepare(&manifest::resolve(&frames[0].file, dir))?;
            Some(Arc::new(u))
        }
        (false, None) => {
            return Err(Error::invalid(format!(
                "{}: no `panorama` column; unwrap the frames first (`coldforge unwrap`) or give the calibration to unwrap them with",
                set.display()
            )));
        }
    };
    progress.start("sources", frames.len() as u64);
    let sources = frames
        .par_iter()
        .zip(extra.par_iter())
        .map(|(f, e)| {
            let (path, image) = match &unwrapper {
                Some(u) => {
                    let path = manifest::resolve(&f.file, dir);
                    let image = SourceImage::Omni {
                        path: path.clone(),
                        unwrapper: u.clone(),
                    };
                    (path, image)
                }
                None => {
                    let path = dir.join(&e[1]);
                    (path.clone(), SourceImage::Panorama(path))
                }
            };
            if !path.is_file() {
                return Err(Error::image(
                    &path,
                    format!("source {} (row of {}): no such file", f.key, set.display()),
                ));
            }
            progress.advance(1);
            Ok(Source {
                frame: f.clone(),
                set: e[0].clone(),
                image,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    progress.finish();
    Ok(sources)
}
