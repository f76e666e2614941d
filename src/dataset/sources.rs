//! The source images of a dataset: decoded panoramas of a panorama manifest, or omni frames of a frames or
//! set manifest unwrapped on the fly with a calibration.

use super::Source;
use crate::manifest;
use crate::omni::{Calibration, Filter, FrameUnwrapper};
use crate::progress::Progress;
use crate::{Error, Result};
use rayon::prelude::*;
use std::path::Path;

/// Loads the sources of `set`: its `panorama` column's images, or (without one) its omni frames unwrapped
/// with the calibration file `calib` (area filter).
///
/// # Errors
/// An empty or bad manifest, omni frames without a calibration, an image that cannot be read, frames of
/// different sizes.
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
        (true, _) => None,
        (false, Some(c)) => {
            let u = FrameUnwrapper::new(Calibration::load(c)?, Filter::Area);
            // The map is built for the first frame's size, whichever thread reads a frame first.
            u.prepare(&manifest::resolve(&frames[0].file, dir))?;
            Some(u)
        }
        (false, None) => {
            return Err(Error::invalid(format!(
                "{}: no `panorama` column; unwrap the frames first (`coldforge unwrap`) or give --calib",
                set.display()
            )));
        }
    };
    progress.start("sources", frames.len() as u64);
    let sources = frames
        .par_iter()
        .zip(extra.par_iter())
        .map(|(f, e)| {
            let image = match &unwrapper {
                Some(u) => u.open(&manifest::resolve(&f.file, dir))?,
                None => {
                    let path = dir.join(&e[1]);
                    image::open(&path)
                        .map_err(|err| {
                            Error::image(
                                &path,
                                format!("cannot read source (key {}): {err}", f.key),
                            )
                        })?
                        .to_rgb8()
                }
            };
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
