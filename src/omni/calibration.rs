//! The calibration file: mirror centre and radii, panorama size and orientation, masks.
//! Field names are part of the format (`schemas/calibration.schema.json`).

use serde::{Deserialize, Serialize};

/// A rectangle in panorama pixels (e.g. where the robot's own body shows).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaskRect {
    /// First column.
    pub x: u32,
    /// First row.
    pub y: u32,
    /// Width in columns.
    pub w: u32,
    /// Height in rows.
    pub h: u32,
}

/// A mirror calibration: where the mirror is in the omni image and how to unwrap it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// Mirror centre x in source pixels (sub-pixel).
    pub cx: f64,
    /// Mirror centre y in source pixels.
    pub cy: f64,
    /// Inner radius (the camera's reflection), pixels: the panorama's last row.
    pub r_inner: f64,
    /// Outer radius (the mirror's rim), pixels: the panorama's row 0.
    pub r_outer: f64,
    /// Panorama height (rows).
    pub height: u32,
    /// Panorama width (columns).
    pub width: u32,
    /// Image angle of column 0, degrees; column j samples θ = θ0 − 360°·j/width.
    pub theta0_deg: f64,
    /// Rectangles of the panorama to mask (the robot's body).
    #[serde(default)]
    pub masks: Vec<MaskRect>,
}
