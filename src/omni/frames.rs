//! Unwrapping omni frames on the fly: one calibration and filter, the sampling map built once for the
//! first frame's size, and every later frame checked to have that size. `coldforge unwrap`, materialize's
//! sources and localization's in-memory sets all unwrap through this.

use super::calibration::Calibration;
use super::unwrap::{Filter, UnwrapMap, unwrap};
use crate::{Error, Result};
use image::RgbImage;
use std::path::Path;
use std::sync::OnceLock;

/// Unwraps frames of one camera with one calibration (already at the panorama size wanted).
pub struct FrameUnwrapper {
    calib: Calibration,
    filter: Filter,
    map: OnceLock<std::result::Result<UnwrapMap, crate::error::Reason>>,
}

impl FrameUnwrapper {
    /// Unwraps with `calib` (its panorama size) and `filter`.
    pub fn new(calib: Calibration, filter: Filter) -> FrameUnwrapper {
        FrameUnwrapper {
            calib,
            filter,
            map: OnceLock::new(),
        }
    }

    /// The calibration.
    pub fn calibration(&self) -> &Calibration {
        &self.calib
    }

    /// The frame size the map was built for, once it is.
    pub fn source_dimensions(&self) -> Option<(u32, u32)> {
        self.map
            .get()
            .and_then(|m| m.as_ref().ok())
            .map(UnwrapMap::source_dimensions)
    }

    /// The sampling map for frames of `width × height`: built by the first call, and every later call must
    /// give the same size (one camera per set).
    ///
    /// # Errors
    /// The calibration does not fit the first frame; a frame of another size than the first (`path` names
    /// the frame).
    pub fn map_for(&self, width: u32, height: u32, path: &Path) -> Result<&UnwrapMap> {
        let map = self.map.get_or_init(|| {
            UnwrapMap::new(&self.calib, width, height, self.filter)
                .map_err(|e| e.to_string().into())
        });
        let map = map.as_ref().map_err(|e| {
            Error::image(
                path,
                format!("the calibration does not fit this {width}×{height} image: {e}"),
            )
        })?;
        if map.source_dimensions() != (width, height) {
            let (w, h) = map.source_dimensions();
            return Err(Error::image(
                path,
                format!("{width}×{height}, but the first frame is {w}×{h}: one camera per set"),
            ));
        }
        Ok(map)
    }

    /// Builds the map for the size of the frame `first` (read from its header), so that the frames after it
    /// are checked against that one, whatever order they are read in.
    ///
    /// # Errors
    /// An unreadable image; as [`FrameUnwrapper::map_for`].
    pub fn prepare(&self, first: &Path) -> Result<&UnwrapMap> {
        let (w, h) = image::image_dimensions(first)
            .map_err(|e| Error::image(first, format!("cannot read: {e}")))?;
        self.map_for(w, h, first)
    }

    /// Unwraps a decoded frame (`path` names it in errors).
    ///
    /// # Errors
    /// As [`FrameUnwrapper::map_for`].
    pub fn unwrap(&self, omni: &RgbImage, path: &Path) -> Result<RgbImage> {
        let map = self.map_for(omni.width(), omni.height(), path)?;
        Ok(unwrap(omni, map))
    }

    /// Reads, decodes and unwraps a frame file.
    ///
    /// # Errors
    /// An unreadable or undecodable file, or as [`FrameUnwrapper::map_for`].
    pub fn open(&self, path: &Path) -> Result<RgbImage> {
        let omni = crate::image_io::open_rgb(path).map_err(|e| Error::image(path, e))?;
        self.unwrap(&omni, path)
    }
}
