//! Omnidirectional images: the mirror calibration format (and, with `calibrate`/`unwrap`, its estimation
//! and the unwrapping into panoramas).

pub mod calibration;

pub use calibration::{Calibration, MaskRect};
