//! The one place the CPU backend is chosen. Everything else uses [`Device`] values from here, so the
//! model code has no backend in it.
//!
//! Measured here (docs/performance.md, "train"): `flex` is the fastest CPU backend that builds
//! on this machine, 7–19× faster per step than `ndarray`; the default. `--features backend-ndarray`
//! selects ndarray instead, for comparison.

use burn::prelude::Device;

/// The backend's name, recorded in config.json and the benchmarks.
pub const NAME: &str = if cfg!(feature = "backend-ndarray") {
    "ndarray"
} else {
    "flex"
};

/// The device for inference (no autodiff).
pub fn inference() -> Device {
    #[cfg(feature = "backend-ndarray")]
    // Deprecated by burn in favour of flex; kept only to measure the difference.
    #[allow(deprecated)]
    {
        Device::ndarray()
    }
    #[cfg(not(feature = "backend-ndarray"))]
    {
        Device::flex()
    }
}

/// The device for training (autodiff on the inference backend).
pub fn training() -> Device {
    inference().autodiff()
}
