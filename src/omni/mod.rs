//! Omnidirectional images: the mirror calibration format (`calibration`), its estimation (`calibrate`, from
//! the rims that `rims` finds and the circles that `circle` fits), the unwrapping into panoramas (`unwrap`: the sampling map), unwrapping frames on the fly (`frames`: the one
//! place frames are unwrapped outside `unwrap`) and many files at once (`batch`: `coldforge unwrap`);
//! `sequence` calibrates a sequence folder (`coldforge calibrate`).

pub mod batch;
pub mod calibrate;
pub mod calibration;
pub mod circle;
pub mod frames;
pub mod rims;
pub mod sequence;
pub mod unwrap;

pub use calibration::{Calibration, MaskRect};
pub use frames::FrameUnwrapper;
pub use unwrap::{Filter, UnwrapMap, unwrap, unwrap_into};
