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
    /// How far `coldforge calibrate` trusted its estimate (0…1); absent in files written by hand.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confidence: Option<f64>,
}

impl Calibration {
    /// SHA-256 (hex) of what the unwrapped pixels depend on: every value but the confidence, and the
    /// masks only when they are painted. Two files with the same values give the same digest.
    pub fn digest(&self, masks_painted: bool) -> String {
        use sha2::Digest as _;
        let used = Calibration {
            confidence: None,
            masks: if masks_painted {
                self.masks.clone()
            } else {
                Vec::new()
            },
            ..self.clone()
        };
        let bytes = serde_json::to_vec(&used).expect("a calibration serializes");
        format!("{:x}", sha2::Sha256::digest(&bytes))
    }

    /// Reads a calibration file, or the `camera` of a `synth.json`.
    ///
    /// # Errors
    /// Unreadable file, bad JSON or a missing or unknown field (with line and column).
    pub fn load(path: &std::path::Path) -> crate::Result<Calibration> {
        let text = std::fs::read_to_string(path).map_err(|e| crate::Error::io(path, e))?;
        Calibration::parse(&text, path)
    }

    /// Parses calibration (or `synth.json`) text, naming `path` in its errors.
    ///
    /// # Errors
    /// As [`Calibration::load`].
    pub fn parse(text: &str, path: &std::path::Path) -> crate::Result<Calibration> {
        let bad = |e: serde_json::Error| {
            crate::Error::format(
                path,
                Some(e.line() as u64),
                format!("not a calibration: {e}"),
            )
        };
        let value: serde_json::Value = serde_json::from_str(text).map_err(bad)?;
        let camera = match value.get("format").and_then(|f| f.as_str()) {
            Some(f) if f.starts_with("coldforge-synth/") => {
                crate::formats::check(path, f, crate::formats::SYNTH)?;
                value.get("camera").cloned().unwrap_or_default()
            }
            _ => value,
        };
        serde_json::from_value(camera)
            .map_err(|e| crate::Error::format(path, None, format!("not a calibration: {e}")))
    }

    /// The same calibration for a `height × width` panorama: mask rectangles are scaled to cover at least
    /// what they covered.
    pub fn resized(&self, height: u32, width: u32) -> Calibration {
        let sx = f64::from(width) / f64::from(self.width.max(1));
        let sy = f64::from(height) / f64::from(self.height.max(1));
        let scale = |start: u32, len: u32, s: f64, limit: u32| {
            let a = (f64::from(start) * s).floor() as u32;
            let b = ((f64::from(start + len) * s).ceil() as u32).min(limit);
            (a.min(limit), b.saturating_sub(a.min(limit)))
        };
        let masks = self
            .masks
            .iter()
            .map(|m| {
                let (x, w) = scale(m.x, m.w, sx, width);
                let (y, h) = scale(m.y, m.h, sy, height);
                MaskRect { x, y, w, h }
            })
            .collect();
        Calibration {
            height,
            width,
            masks,
            ..self.clone()
        }
    }

    /// A warning when the file records a confidence below [`super::calibrate::MIN_CONFIDENCE`]: its
    /// panoramas may be cut wrong.
    pub fn low_confidence_warning(&self, path: &std::path::Path) -> Option<String> {
        let c = self.confidence?;
        (c < super::calibrate::MIN_CONFIDENCE).then(|| {
            format!(
                "{}: this calibration was accepted at confidence {c:.2} (below {:.2}); check its panoramas \
                 (a contact sheet of a few) before using them, or calibrate again with the values you know \
                 (⟨cx⟩ ⟨cy⟩ ⟨r_inner⟩ ⟨r_outer⟩)",
                path.display(),
                super::calibrate::MIN_CONFIDENCE
            )
        })
    }

    /// Writes the calibration as pretty JSON, atomically.
    ///
    /// # Errors
    /// Any write failure.
    pub fn save(&self, path: &std::path::Path) -> crate::Result<()> {
        let json = serde_json::to_vec_pretty(self).expect("a calibration serializes");
        crate::files::write_atomic(path, &json)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn load_names_the_missing_field() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("c.json");
        std::fs::write(
            &p,
            r#"{"cx": 1, "cy": 2, "r_inner": 3, "height": 128, "width": 512, "theta0_deg": 0}"#,
        )
        .unwrap();
        let e = Calibration::load(&p).unwrap_err().to_string();
        assert!(
            e.contains("c.json") && e.contains("missing field `r_outer`"),
            "{e}"
        );
        std::fs::write(&p, r#"{"cx": 1, "cy": 2, "r_inner": 3, "r_outer": 9, "height": 128, "width": 512, "theta0_deg": 0, "rmax": 1}"#).unwrap();
        assert!(
            Calibration::load(&p)
                .unwrap_err()
                .to_string()
                .contains("unknown field `rmax`")
        );
        let c = Calibration {
            cx: 1.5,
            cy: 2.0,
            r_inner: 3.0,
            r_outer: 9.0,
            height: 4,
            width: 8,
            theta0_deg: 0.0,
            masks: vec![MaskRect {
                x: 1,
                y: 0,
                w: 2,
                h: 4,
            }],
            confidence: Some(0.42),
        };
        c.save(&p).unwrap();
        assert_eq!(Calibration::load(&p).unwrap(), c);
        assert!(
            c.low_confidence_warning(&p)
                .unwrap()
                .contains("confidence 0.42")
        );
        let trusted = Calibration {
            confidence: Some(0.9),
            ..c.clone()
        };
        assert!(trusted.low_confidence_warning(&p).is_none());
        let half = c.resized(2, 4);
        assert_eq!(
            (half.height, half.width, half.masks[0]),
            (
                2,
                4,
                MaskRect {
                    x: 0,
                    y: 0,
                    w: 2,
                    h: 2
                }
            )
        );
    }
}
