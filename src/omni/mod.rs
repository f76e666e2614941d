//! Omnidirectional images: the mirror calibration format (and, with `calibrate`/`unwrap`, its estimation
//! and the unwrapping into panoramas).

pub mod calibrate;
pub mod calibration;
pub mod unwrap;

pub use calibration::{Calibration, MaskRect};
pub use unwrap::{Filter, UnwrapMap, unwrap, unwrap_into};
